"""SwarmParallelEnv follows PettingZoo's ParallelEnv contract (without pettingzoo): dicts keyed
by agent name, values inside the declared spaces, agents emptied when the episode ends; it is
the Gymnasium-shaped SwarmEnv seen one agent at a time, step for step."""
import numpy as np
import pytest

import cvgnn


def test_a_random_policy_runs_to_truncation_under_the_parallel_contract():
    env = cvgnn.SwarmParallelEnv(num_agents=8, max_steps=12)
    assert cvgnn.SwarmParallelEnv is cvgnn.env.SwarmParallelEnv
    assert env.possible_agents == ["agent_%d" % i for i in range(8)]
    assert env.agents == [] and env.num_agents == 0 and env.max_num_agents == 8
    assert "rgb_array" in env.metadata["render_modes"]
    observations, infos = env.reset(seed=4)
    assert env.agents == env.possible_agents and env.num_agents == 8
    assert set(observations) == set(infos) == set(env.agents)
    rng = np.random.default_rng(0)
    steps = 0
    while env.agents:
        for name, obs in observations.items():
            space = env.observation_space(name)
            assert obs.shape == space.shape == (6,) and obs.dtype == space.dtype == np.float64
            assert space.contains(obs)
        actions = {name: env.action_space(name).sample(rng) for name in env.agents}
        assert all(env.action_space(n).contains(a) and a.shape == (2,) for n, a in actions.items())
        live = list(env.agents)
        observations, rewards, terminations, truncations, infos = env.step(actions)
        steps += 1
        for d in (observations, rewards, terminations, truncations, infos):
            assert set(d) == set(live)
        assert len(set(rewards.values())) == 1  # the shared team reward
        assert all(isinstance(r, float) and r <= 0.0 for r in rewards.values())
        assert not any(terminations.values())
        assert all(t == (steps == 12) for t in truncations.values())
    assert steps == 12 and env.agents == [] and env.num_agents == 0
    with pytest.raises(RuntimeError, match="ended after 12 steps"):
        env.step({})
    state = env.state()
    assert state.shape == env.state_space.shape == (40,) and state.dtype == np.float64
    image = env.render()
    assert image.dtype == np.uint8 and image.ndim == 3
    env.close()
    env.reset(seed=5)  # a new episode brings the agents back
    assert env.agents == env.possible_agents


def test_the_nominal_controller_reproduces_the_gymnasium_env_exactly():
    single = cvgnn.SwarmEnv(num_agents=10, max_steps=25)
    multi = cvgnn.SwarmParallelEnv(num_agents=10, max_steps=25)
    obs, _ = single.reset(seed=9)
    observations, _ = multi.reset(seed=9)
    for step in range(25):
        rows = np.stack([observations["agent_%d" % i] for i in range(10)])
        np.testing.assert_array_equal(rows, obs["features_real"])
        np.testing.assert_array_equal(multi.state()[:10], single.swarm.positions.real)
        obs, reward, _, truncated, _ = single.step(single.nominal_action())
        observations, rewards, _, truncations, _ = multi.step(multi.nominal_actions())
        assert all(r == reward for r in rewards.values())
        assert all(t == truncated for t in truncations.values())
    np.testing.assert_array_equal(multi.swarm.positions, single.swarm.positions)
    np.testing.assert_array_equal(multi.swarm.velocities, single.swarm.velocities)
    np.testing.assert_array_equal(multi.swarm.thetas, single.swarm.thetas)
    assert multi.agents == []


def test_bad_action_dicts_raise_naming_the_agent():
    env = cvgnn.SwarmParallelEnv(num_agents=6, max_steps=5)
    with pytest.raises(RuntimeError, match="not reset"):
        env.step({})
    env.reset(seed=1)
    good = {name: np.zeros(2) for name in env.agents}
    missing = dict(good)
    del missing["agent_3"]
    with pytest.raises(KeyError, match="agent_3"):
        env.step(missing)
    with pytest.raises(ValueError, match="unknown agents .*'robot_9'"):
        env.step(dict(good, robot_9=np.zeros(2)))
    with pytest.raises(ValueError, match="agent_2 must be 2 real numbers"):
        env.step(dict(good, agent_2=np.zeros(3)))
    with pytest.raises(ValueError, match="agent_2 must be 2 real numbers"):
        env.step(dict(good, agent_2=np.array([1j, 0])))
    with pytest.raises(ValueError, match=r"agent_4 is \[ *inf +0\.\]; actions must be finite"):
        env.step(dict(good, agent_4=np.array([np.inf, 0.0])))
    with pytest.raises(TypeError, match="dict"):
        env.step([np.zeros(2)] * 6)
    with pytest.raises(KeyError, match="unknown agent"):
        env.observation_space("agent_6")
    assert env.swarm.steps_taken == 0  # no refused step moved the swarm
    env.step(good)
    assert env.swarm.steps_taken == 1


def test_the_parallel_env_checks_its_arguments_like_swarm_env():
    with pytest.raises(ValueError, match="max_steps"):
        cvgnn.SwarmParallelEnv(num_agents=6, max_steps=0)
    with pytest.raises(TypeError, match="num_agents must be an integer"):
        cvgnn.SwarmParallelEnv(num_agents=6.0)
    with pytest.raises(ValueError, match=r"seed must be in \[0, 2\*\*64\)"):
        cvgnn.SwarmParallelEnv(num_agents=6).reset(seed=-1)
