"""Errors that name the problem, raised before any work starts: seeds outside 64 bits, floats
and out-of-range Python ints for integer arguments, graphs too large for memory, non-finite
actions and node features, SwarmEnv arguments outside the library's ranges, and swarms whose
reset or memory cannot be had (refused at construction, in well under a second)."""
import time

import numpy as np
import pytest

import cvgnn
from conftest import random_complex


def small_swarm(n=6):
    swarm = cvgnn.Swarm(cvgnn.SwarmConfig(num_agents=n))
    swarm.reset(1)
    return swarm


# ---- seeds ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", [-1, 2**64, -(2**70)])
def test_seeds_outside_64_bits_are_refused(seed):
    with pytest.raises(ValueError, match=r"seed must be in \[0, 2\*\*64\)"):
        small_swarm().reset(seed)
    env = cvgnn.SwarmEnv(num_agents=6, max_steps=2)
    with pytest.raises(ValueError, match=r"seed must be in \[0, 2\*\*64\)"):
        env.reset(seed=seed)


def test_the_largest_seed_is_accepted_and_a_float_seed_is_a_type_error():
    small_swarm().reset(2**64 - 1)
    cvgnn.SwarmEnv(num_agents=6).reset(seed=np.uint64(2**64 - 1))
    with pytest.raises(TypeError, match="seed must be an integer"):
        small_swarm().reset(1.5)
    with pytest.raises(TypeError, match="seed must be an integer"):
        cvgnn.SwarmEnv(num_agents=6).reset(seed=2.0)
    with pytest.raises(ValueError, match="seed"):
        cvgnn.rollout("nominal", cvgnn.SwarmConfig(num_agents=6), seed=-1, steps=1)


# ---- integer arguments ---------------------------------------------------------------------------

def test_a_float_for_an_integer_field_is_a_short_type_error():
    for make in (lambda: cvgnn.SwarmConfig(num_agents=1.5), lambda: cvgnn.SwarmEnv(num_agents=1.5)):
        with pytest.raises(TypeError) as e:
            make()
        assert "num_agents" in str(e.value) and "an integer" in str(e.value)
        assert "incompatible function arguments" not in str(e.value)
    config = cvgnn.SwarmConfig(num_agents=6)
    with pytest.raises(TypeError, match="max_reset_attempts must be an integer"):
        config.max_reset_attempts = "10"
    with pytest.raises(TypeError, match="num_agents must be an integer, got bool"):
        config.num_agents = True
    config.num_agents = np.int64(7)  # NumPy integers are integers
    assert config.num_agents == 7
    with pytest.raises(TypeError, match="dt must be a number"):
        config.dt = "fast"


@pytest.mark.parametrize("value", [2**64, 2**63, 10**9, 0, -1])
def test_python_ints_outside_the_range_name_the_argument_and_range(value):
    with pytest.raises(ValueError) as e:
        cvgnn.SwarmConfig(num_agents=value)
    assert "num_agents" in str(e.value) and "[1, 1000000]" in str(e.value), str(e.value)
    with pytest.raises(ValueError, match=r"num_agents .*\[1, 1000000\]"):
        cvgnn.SwarmEnv(num_agents=value)


def test_dagger_config_and_graph_integer_arguments_are_checked():
    with pytest.raises(TypeError, match="width must be an integer"):
        cvgnn.DaggerConfig(width=8.0)
    with pytest.raises(ValueError, match=r"episodes .*got 18446744073709551616"):
        cvgnn.DaggerConfig(episodes=2**64)
    with pytest.raises(ValueError, match=r"seed must be in \[0, 2\*\*64\)"):
        cvgnn.DaggerConfig(seed=-1)
    config = cvgnn.DaggerConfig()
    config.seed = 2**64 - 1
    assert config.seed == 2**64 - 1
    with pytest.raises(TypeError, match="num_nodes must be an integer"):
        cvgnn.Graph(2.0, [0], [1])
    with pytest.raises(ValueError, match="num_nodes"):
        cvgnn.Graph(2**64, [0], [1])


# ---- graphs too large ----------------------------------------------------------------------------

def test_a_graph_too_large_for_memory_is_refused_before_allocating():
    start = time.time()
    with pytest.raises(cvgnn.Error) as e:
        cvgnn.Graph(2**62, [0], [1])
    message = str(e.value)
    assert "num_nodes 4611686018427387904" in message and "too large" in message, message
    assert "bytes" in message and "_M_default_append" not in message
    assert time.time() - start < 1.0


# ---- non-finite actions --------------------------------------------------------------------------

def test_a_non_finite_acceleration_is_reported_as_it_is():
    swarm = small_swarm()
    u = np.zeros(6, np.complex128)
    u[2] = complex(np.inf, 0.0)
    with pytest.raises(cvgnn.Error) as e:
        swarm.step(u)
    message = str(e.value)
    assert "agent 2" in message and "inf" in message and "must be finite" in message, message
    assert "nan" not in message


@pytest.mark.parametrize("bad", [complex(np.inf, 0.0), complex(0.0, -np.inf), complex(np.nan, 1.0)])
def test_a_non_finite_env_action_names_the_agent_and_value(bad):
    env = cvgnn.SwarmEnv(num_agents=6, max_steps=5)
    env.reset(seed=1)
    action = np.zeros(6, np.complex128)
    action[3] = bad
    with pytest.raises(ValueError) as e:
        env.step(action)
    message = str(e.value)
    assert "agent 3" in message and "must be finite" in message, message
    assert ("inf" in message) == np.isinf(bad), message
    real = np.zeros((6, 2))
    real[4, 1] = bad.real if not np.isfinite(bad.imag) else bad.imag
    real[4, 1] = np.inf
    with pytest.raises(ValueError, match=r"agent 4 .*inf.*must be finite"):
        env.step(real)
    assert env.swarm.steps_taken == 0  # nothing moved


# ---- non-finite node features --------------------------------------------------------------------

FORWARDS = [
    ("InvariantGNN", lambda: cvgnn.InvariantGNN(8, 2), np.complex64, 3),
    ("InvariantGNN64", lambda: cvgnn.InvariantGNN64(8, 2), np.complex128, 3),
    ("BaselineGNN", lambda: cvgnn.BaselineGNN(8, 2), np.float32, 6),
    ("ComplexSAGEConv", lambda: cvgnn.ComplexSAGEConv(3, 4, seed=1), np.complex64, 3),
    ("ComplexGCNConv", lambda: cvgnn.ComplexGCNConv("3x1", "2x1", seed=1), np.complex64, 3),
    ("NormGate", lambda: cvgnn.NormGate("3x1"), np.complex64, 3),
    ("Sequential", lambda: cvgnn.Sequential([cvgnn.ComplexGCNConv("3x1", "2x1", seed=1),
                                             cvgnn.NormGate("2x1")]), np.complex64, 3),
]


@pytest.mark.parametrize("name,make,dtype,channels", FORWARDS, ids=[f[0] for f in FORWARDS])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_node_features_are_refused_at_forward(rng, name, make, dtype, channels, bad):
    graph = cvgnn.random_graph(7, seed=3)
    model = make()
    x = random_complex(rng, (7, channels)) if np.dtype(dtype).kind == "c" else rng.standard_normal((7, channels))
    x = x.astype(dtype)
    model(x, graph)  # finite features run
    x[4, channels - 1] = bad
    for call in (lambda: model(x, graph), lambda: model.forward(cvgnn.Variable(x), graph)):
        with pytest.raises(cvgnn.Error) as e:
            call()
        message = str(e.value)
        assert "row 4" in message and "column %d" % (channels - 1) in message, message
        assert ("nan" if np.isnan(bad) else "inf") in message and "finite" in message, message
    if isinstance(model, (cvgnn.GraphModel, cvgnn.GraphModel64)):  # the per-agent runtime too
        with pytest.raises(cvgnn.Error, match="row 4"):
            cvgnn.run_agents(model, x, graph)


# ---- SwarmEnv's ranges, at construction ----------------------------------------------------------

def test_swarm_env_arguments_are_checked_at_construction():
    for bad in (0, -1, 10**7 + 1):
        with pytest.raises(ValueError, match=r"max_steps must be in \[1, 10000000\]"):
            cvgnn.SwarmEnv(num_agents=6, max_steps=bad)
    with pytest.raises(TypeError, match="max_steps must be an integer"):
        cvgnn.SwarmEnv(num_agents=6, max_steps=2.5)
    cvgnn.SwarmEnv(num_agents=6, max_steps=1)
    # SwarmConfig::validate's rules, at construction rather than at the first reset:
    with pytest.raises(cvgnn.Error, match="reset_min_degree"):
        cvgnn.SwarmEnv(num_agents=2)
    with pytest.raises(cvgnn.Error, match="dt"):
        cvgnn.SwarmConfig(num_agents=6, dt=-0.1)
    with pytest.raises(cvgnn.Error, match="comm_radius"):
        cvgnn.SwarmEnv(num_agents=6, comm_radius=float("nan"))
    with pytest.raises(ValueError, match="render_size"):
        cvgnn.SwarmEnv(num_agents=6, render_size=(0, 480))


# ---- swarms too large for their reset or for memory ----------------------------------------------

def test_a_hopeless_whole_configuration_reset_is_refused_at_once():
    start = time.time()
    with pytest.raises(cvgnn.Error) as e:
        cvgnn.SwarmEnv(num_agents=10**6)
    message = str(e.value)
    assert "whole-configuration" in message and "1000000 agents" in message, message
    assert "choose_reset_for_size" in message, message
    config = cvgnn.SwarmConfig(num_agents=5000)  # a valid config, until a swarm needs its reset
    with pytest.raises(cvgnn.Error, match="whole-configuration"):
        cvgnn.Swarm(config)
    assert time.time() - start < 1.0


def test_a_crowded_per_agent_reset_is_refused_at_once():
    start = time.time()
    config = cvgnn.SwarmConfig(num_agents=10**5, reset_rejection=cvgnn.ResetRejection.per_agent,
                               reset_disk_radius=5.0)
    with pytest.raises(cvgnn.Error) as e:
        cvgnn.Swarm(config)
    assert "per-agent" in str(e.value) and "jamming" in str(e.value), str(e.value)
    assert time.time() - start < 1.0


def test_a_swarm_beyond_memory_is_refused_at_construction():
    config = cvgnn.SwarmConfig(num_agents=10**6, reset_rejection=cvgnn.ResetRejection.per_agent,
                               reset_min_degree=0, reset_min_distance=0.0, comm_radius=1e5)
    start = time.time()
    for make in (lambda: cvgnn.Swarm(config), lambda: cvgnn.SwarmEnv(config),
                 lambda: cvgnn.rollout("nominal", config, steps=1)):
        with pytest.raises(cvgnn.Error) as e:
            make()
        message = str(e.value)
        assert "1000000 agents" in message and "memory" in message, message
    assert time.time() - start < 1.0


def test_the_size_rule_makes_a_large_swarm_feasible():
    config = cvgnn.SwarmConfig(num_agents=2000)
    with pytest.raises(cvgnn.Error, match="whole-configuration"):
        cvgnn.SwarmEnv(config)
    config.choose_reset_for_size()
    assert config.reset_rejection == cvgnn.ResetRejection.per_agent
    env = cvgnn.SwarmEnv(config, max_steps=1)
    start = time.time()
    obs, info = env.reset(seed=0)
    assert obs["features"].shape == (2000, 3) and time.time() - start < 5.0


@pytest.mark.parametrize("make, message", [
    (lambda: cvgnn.InvariantGNN(1.5, 2), "InvariantGNN: width must be an integer"),
    (lambda: cvgnn.InvariantGNN64(8, 2 ** 70), "InvariantGNN: layers must be in"),
    (lambda: cvgnn.BaselineGNN(8, 0), "BaselineGNN: layers must be in"),
    (lambda: cvgnn.BaselineGNN(8, 2, in_features=-3), "BaselineGNN: in_features must be in"),
    (lambda: cvgnn.ComplexSAGEConv(True, 2), "ComplexSAGEConv: in_channels must be an integer"),
    (lambda: cvgnn.PhaseAmplitudeTanh64(2 ** 64), "PhaseAmplitudeTanh: channels must be in"),
    (lambda: cvgnn.InvariantGNN(8, 2, seed=-1), "seed must be in"),
])
def test_model_constructor_arguments_name_the_problem(make, message):
    with pytest.raises((TypeError, ValueError), match=message):
        make()


@pytest.mark.parametrize("call, message", [
    (lambda: cvgnn.evaluate("nominal", cvgnn.SwarmConfig(num_agents=12), episodes=1.5), "evaluate: episodes must be an integer"),
    (lambda: cvgnn.evaluate("nominal", cvgnn.SwarmConfig(num_agents=12), episodes=1, steps=-1), "evaluate: steps must be in"),
    (lambda: cvgnn.evaluate("nominal", cvgnn.SwarmConfig(num_agents=12), episodes=1, threads=2 ** 70), "evaluate: threads must be in"),
    (lambda: cvgnn.rollout("nominal", cvgnn.SwarmConfig(num_agents=12), steps=2.0), "rollout: steps must be an integer"),
    (lambda: cvgnn.test_seeds(-1, 3), "first_seed must be in"),
    (lambda: cvgnn.test_seeds(0, True), "episodes must be an integer"),
    (lambda: cvgnn.run_sweep("sweep_out", episodes=1, seeds=0), "run_sweep: seeds must be in"),
    (lambda: cvgnn.DaggerTrainer(cvgnn.DaggerConfig(episodes=0)).train_episodes(-2), "train_episodes: episodes must be in"),
])
def test_evaluation_and_training_arguments_name_the_problem(call, message, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises((TypeError, ValueError), match=message):
        call()


@pytest.mark.parametrize("call, message", [
    (lambda: cvgnn.clip_norm(np.array([np.inf + 0j, 1j]), 1.0), r"clip_norm: u: entry 0 is \(inf\+0j\)"),
    (lambda: cvgnn.clip_norm(np.array([1j]), float("nan")), "u_max must be a finite number"),
    (lambda: cvgnn.to_global_frame(np.array([1 + 0j, 1j]), np.array([0.0, np.nan])), "thetas: entry 1 is nan"),
    (lambda: cvgnn.to_agent_frames(np.array([complex(0, np.inf)]), np.array([0.0])), "vectors: entry 0"),
    (lambda: cvgnn.velocity_variance(np.array([1 + 0j, complex(np.nan, 0)])), "velocities: entry 1"),
])
def test_frame_and_metric_helpers_refuse_non_finite_values(call, message):
    with pytest.raises(ValueError, match=message):
        call()
