"""The swarm from Python: Swarm, controllers, observations, metrics and the SwarmEnv."""
import numpy as np
import pytest

import cvgnn


def test_swarm_reset_is_determined_by_the_seed(small_config):
    a, b = cvgnn.Swarm(small_config), cvgnn.Swarm(small_config)
    a.reset(7)
    b.reset(7)
    np.testing.assert_array_equal(a.positions, b.positions)
    b.reset(8)
    assert not np.array_equal(a.positions, b.positions)
    assert a.positions.dtype == np.complex128 and a.positions.shape == (12,)
    assert a.num_agents == 12 and a.steps_taken == 0


def test_swarm_step_is_a_zero_order_hold(small_config):
    s = cvgnn.Swarm(small_config)
    s.reset(3)
    p, v = s.positions, s.velocities
    u = np.full(12, 1.0 + 2.0j)
    s.step(u)
    dt = small_config.dt
    np.testing.assert_allclose(s.positions, p + v * dt + u * dt * dt / 2, rtol=1e-14)
    np.testing.assert_allclose(s.velocities, v + u * dt, rtol=1e-14)
    with pytest.raises(cvgnn.Error, match="finite"):
        s.step(np.full(12, np.nan + 0j))
    with pytest.raises(ValueError, match=r"shape \(12,\)"):
        s.step(np.zeros(3, np.complex128))


def test_nominal_controller_local_actions_are_the_global_ones_in_agent_frames(small_config):
    s = cvgnn.Swarm(small_config)
    s.reset(1)
    for mode in ["centralized", "decentralized"]:
        a = cvgnn.NominalController(small_config, mode)(s)
        np.testing.assert_allclose(a["local"], np.exp(-1j * s.thetas) * a["global"], rtol=1e-12, atol=1e-12)
        assert np.all(np.abs(a["global"]) <= small_config.u_max * (1 + 1e-12))
    with pytest.raises(ValueError, match="mode"):
        cvgnn.NominalController(small_config, "sideways")


def test_observation_features_are_in_agent_frames(small_config):
    s = cvgnn.Swarm(small_config)
    s.reset(2)
    obs = cvgnn.observe(s, small_config)
    src, dst = cvgnn.radius_graph(s.positions, small_config.comm_radius)
    np.testing.assert_array_equal(obs.src, src)
    np.testing.assert_array_equal(obs.dst, dst)
    theta, v, p = s.thetas, s.velocities, s.positions
    np.testing.assert_allclose(obs.rot, np.exp(1j * (theta[src] - theta[dst])), atol=1e-12)
    # F1 = sum_j (v_i^(i) - rot_ij v_j^(j)) = exp(-i theta_i) sum_j (v_i - v_j).
    f1 = np.zeros(12, np.complex128)
    np.add.at(f1, dst, np.exp(-1j * theta[dst]) * (v[dst] - v[src]))
    np.testing.assert_allclose(obs.features[:, 0], f1, rtol=1e-10, atol=1e-12)
    t = np.exp(-1j * theta[dst]) * (p[dst] - p[src])
    f3 = np.zeros(12, np.complex128)
    np.add.at(f3, dst, t / np.abs(t) ** 2)
    np.testing.assert_allclose(obs.features[:, 2], f3, rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(obs.features_real[:, 0::2], obs.features.real)
    g = obs.graph()
    assert g.num_nodes == 12 and g.has_rotations and g.has_angles
    assert not obs.features.flags.writeable


def test_metrics(rng):
    v = rng.standard_normal(50) + 1j * rng.standard_normal(50)
    assert cvgnn.velocity_variance(v) == pytest.approx(np.mean(np.abs(v - v.mean()) ** 2), rel=1e-12)
    p = rng.uniform(0, 5, 40) + 1j * rng.uniform(0, 5, 40)
    d = np.abs(p[:, None] - p[None, :]) + np.diag(np.full(40, np.inf))
    assert cvgnn.min_pairwise_distance(p) == pytest.approx(d.min(), rel=1e-12)
    assert cvgnn.connected_components(4, [0, 2], [1, 3]) == 2
    assert cvgnn.episode_cost([1.0, 2.5]) == pytest.approx(3.5)


def test_env_api_shape(small_config):
    env = cvgnn.SwarmEnv(small_config, max_steps=5)
    obs, info = env.reset(seed=11)
    assert set(obs) == {"features", "features_real", "edges", "rot", "phi"}
    assert obs["features"].shape == (12, 3) and obs["features"].dtype == np.complex128
    assert env.observation_space["features"].contains(obs["features"])
    assert env.observation_space["edges"].contains(obs["edges"])
    assert env.observation_space["rot"].contains(obs["rot"])
    assert info["seed"] == 11
    assert env.action_space.shape == (12, 2)
    action = env.action_space.sample(0)
    assert env.action_space.contains(action)
    truncated = False
    steps = 0
    while not truncated:
        obs, reward, terminated, truncated, info = env.step(env.nominal_action())
        steps += 1
        assert reward == pytest.approx(-info["velocity_variance"])
        assert terminated is False
    assert steps == 5 and info["step"] == 5
    with pytest.raises(ValueError, match=r"shape \(12, 2\)"):
        env.step(np.zeros((3, 2)))


def test_env_with_the_nominal_controller_reproduces_the_library_rollout(small_config):
    env = cvgnn.SwarmEnv(small_config, max_steps=30)
    env.reset(seed=4)
    rewards = []
    for _ in range(30):
        _, reward, _, _, _ = env.step(env.nominal_action("centralized"))
        rewards.append(-reward)
    result = cvgnn.rollout("nominal", small_config, seed=4, steps=30)
    np.testing.assert_allclose(rewards, result["velocity_variance"], rtol=1e-9)
    assert result["cost"] == pytest.approx(sum(rewards), rel=1e-9)


def test_env_with_a_gnn_policy_reproduces_the_library_rollout(small_config, tmp_path):
    model = cvgnn.InvariantGNN(8, 2, seed=3)
    policy = cvgnn.GnnPolicy(model, action_scale=10.0)
    env = cvgnn.SwarmEnv(small_config, max_steps=20)
    env.reset(seed=5)
    variances = [env.step(env.policy_action(policy))[4]["velocity_variance"] for _ in range(20)]
    result = cvgnn.rollout(policy, small_config, seed=5, steps=20)
    np.testing.assert_allclose(variances, result["velocity_variance"], rtol=1e-9)


def test_env_render_returns_an_rgb_image(small_config):
    env = cvgnn.SwarmEnv(small_config, render_size=(160, 120))
    env.reset(seed=1)
    img = env.render()
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    assert img.min() < 100 and img.max() > 200  # agents drawn on a light background


def test_rollout_trajectory(small_config):
    r = cvgnn.rollout("decentralized", small_config, seed=2, steps=6, record_trajectory=True)
    t = r["trajectory"]
    assert t["positions"].shape == (7, 12) and t["actions"].shape == (6, 12)
    np.testing.assert_allclose(r["velocity_variance"][-1], cvgnn.velocity_variance(t["velocities"][-1]), rtol=1e-12)


def test_oracle_controllers_and_component_floor():
    env = cvgnn.SwarmConfig(num_agents=30)
    nominal = cvgnn.evaluate("nominal", env=env, episodes=3, steps=30)
    oracles = [cvgnn.evaluate(f"oracle:{hops}", env=env, episodes=3, steps=30) for hops in (1, 3)]
    assert [o["name"] for o in oracles] == ["oracle:1", "oracle:3"]
    # More hops see more of the swarm: closer to the centralized law.
    assert nominal["final_variance_mean"] < oracles[1]["final_variance_mean"] < oracles[0]["final_variance_mean"]
    assert nominal["component_floor_mean"] == oracles[0]["component_floor_mean"] >= 0
    assert nominal["components_at_reset_mean"] >= 1
    swarm = cvgnn.Swarm(env)
    swarm.reset(5)
    controller = cvgnn.NominalController(env, "oracle:2")
    assert controller.mode == "oracle:2"
    assert controller(swarm)["local"].shape == (30,)
    for bad in ("oracle:0", "oracle:x", "central"):
        with pytest.raises(ValueError, match="oracle"):
            cvgnn.NominalController(env, bad)
