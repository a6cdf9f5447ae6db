"""SwarmEnv: the planar flocking swarm with the Gymnasium API shape, without gymnasium; and
SwarmParallelEnv: the same swarm with PettingZoo's ParallelEnv API shape (one agent per robot).

One environment is one swarm of N agents; observations and actions are arrays over the agents
(the environment is vectorised over agents, not over swarms). Everything an agent sees is in its
own body frame: the observation holds the local features F1, F2, F3 (SPEC.md section 5) and the
communication graph with the frame-to-frame rotations; an action is each agent's acceleration in
its own frame. The reward is minus the velocity variance after the step (the paper's cost is the
sum of variances over an episode, so an episode's return is minus its cost).
"""

import operator

import numpy as np

from . import _cvgnn


def _integer(value, what):
    """value as a Python int (ints and NumPy integers; not bool, float or str): TypeError naming
    `what` otherwise."""
    if isinstance(value, (bool, np.bool_)):
        raise TypeError("%s must be an integer, got bool %r" % (what, value))
    try:
        return operator.index(value)
    except TypeError:
        raise TypeError("%s must be an integer, got %s %r" % (what, type(value).__name__, value)) from None


def _int_in(value, what, lo, hi):
    v = _integer(value, what)
    if not lo <= v <= hi:
        raise ValueError("%s must be in [%d, %d], got %d" % (what, lo, hi, v))
    return v


def _seed(value, what):
    v = _integer(value, what)
    if not 0 <= v < 2**64:
        raise ValueError("%s must be in [0, 2**64), got %d" % (what, v))
    return v


class Box:
    """A box-shaped space descriptor (gymnasium.spaces.Box's fields, no gymnasium needed); None in
    the shape stands for a variable extent (the number of edges)."""

    def __init__(self, low, high, shape, dtype):
        self.low, self.high = low, high
        self.shape = tuple(shape)
        self.dtype = np.dtype(dtype)

    def sample(self, rng=None):
        if None in self.shape:
            raise ValueError("cannot sample a space of variable size %s" % (self.shape,))
        rng = np.random.default_rng(rng)
        lo = max(self.low, -1.0) if np.isinf(self.low) else self.low
        hi = min(self.high, 1.0) if np.isinf(self.high) else self.high
        draw = rng.uniform(lo, hi, size=self.shape)
        if self.dtype.kind == "c":
            draw = draw + 1j * rng.uniform(lo, hi, size=self.shape)
        return draw.astype(self.dtype)

    def contains(self, x):
        x = np.asarray(x)
        if x.dtype != self.dtype or len(x.shape) != len(self.shape):
            return False
        if any(want is not None and got != want for got, want in zip(x.shape, self.shape)):
            return False
        parts = [x.real, x.imag] if self.dtype.kind == "c" else [x]
        return all(bool(np.all((p >= self.low) & (p <= self.high))) for p in parts)

    def __repr__(self):
        return "Box(%s, %s, %s, %s)" % (self.low, self.high, self.shape, self.dtype)


class EdgeSpace:
    """Descriptor of a variable-size edge list on num_nodes nodes (the communication graph)."""

    def __init__(self, num_nodes):
        self.num_nodes = num_nodes
        self.dtype = np.dtype(np.int64)

    def contains(self, edges):
        edges = np.asarray(edges)
        return (edges.ndim == 2 and edges.shape[0] == 2 and edges.dtype.kind in "iu"
                and bool(np.all((edges >= 0) & (edges < self.num_nodes))))

    def __repr__(self):
        return "EdgeSpace(num_nodes=%d)" % self.num_nodes


class SwarmEnv:
    """The swarm as an environment: reset(seed=...) -> (obs, info), step(action) ->
    (obs, reward, terminated, truncated, info), render() -> (H, W, 3) uint8.

    config: a cvgnn.SwarmConfig, or keyword arguments for one (num_agents=20, comm_radius=1.0...).
    max_steps: the episode length (truncated becomes True after that many steps; default 200,
    the paper's 2 s), an integer in [1, MAX_STEPS]. Every argument is checked here: the config
    by SwarmConfig.validate, and a swarm whose reset cannot succeed or that would not fit in
    memory is refused (cvgnn.Error) before anything is allocated. Observations are dicts of
    NumPy arrays:
      features [N, 3] complex128 (F1, F2, F3 in each agent's frame), features_real [N, 6],
      edges [2, E] int64 (row 0 = senders j, row 1 = receivers i), rot [E] complex128
      (exp(i(theta_j - theta_i))), phi [E] float64.
    An action is [N, 2] float (each agent's acceleration in its own frame) or [N] complex; its norm
    is clipped to u_max, as the rollout does for every actor. There is no terminal state:
    terminated is always False.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, config=None, max_steps=200, render_size=(480, 480), **config_fields):
        if config is None:
            config = _cvgnn.SwarmConfig(**config_fields)
        elif config_fields:
            raise TypeError("pass either a SwarmConfig or its fields, not both")
        if not isinstance(config, _cvgnn.SwarmConfig):
            raise TypeError("config must be a cvgnn.SwarmConfig, got %s" % type(config).__name__)
        config.validate()
        self.config = config
        self.max_steps = _int_in(max_steps, "SwarmEnv: max_steps", 1, _cvgnn.MAX_STEPS)
        self.render_mode = "rgb_array"
        size = tuple(render_size)
        if len(size) != 2:
            raise ValueError("SwarmEnv: render_size must be (width, height), got %r" % (render_size,))
        self.render_size = tuple(_int_in(v, "SwarmEnv: render_size", 1, 16384) for v in size)
        self.swarm = _cvgnn.Swarm(config)  # refuses an infeasible reset or memory, at once
        n = config.num_agents
        self.num_agents = n
        self.action_space = Box(-config.u_max, config.u_max, (n, 2), np.float64)
        self.observation_space = {
            "features": Box(-np.inf, np.inf, (n, 3), np.complex128),
            "features_real": Box(-np.inf, np.inf, (n, 6), np.float64),
            "edges": EdgeSpace(n),
            "rot": Box(-1.0, 1.0, (None,), np.complex128),
            "phi": Box(-np.pi, np.pi, (None,), np.float64),
        }
        self._controllers = {}
        self.observation = None  # the cvgnn.Observation of the current state
        self._rng = np.random.default_rng()

    # ---- the Gymnasium API -------------------------------------------------------------------

    def reset(self, seed=None, options=None):
        """Starts an episode drawn from `seed` alone (random when None)."""
        if seed is None:
            seed = int(self._rng.integers(0, 2**63))
        seed = _seed(seed, "SwarmEnv.reset: seed")
        self.swarm.reset(seed)
        self.observation = _cvgnn.observe(self.swarm, self.config)
        info = {"seed": int(seed), "reset_attempts": self.swarm.reset_attempts,
                "velocity_variance": _cvgnn.velocity_variance(self.swarm.velocities)}
        return self._obs(), info

    def step(self, action):
        if self.observation is None:
            raise RuntimeError("call reset() before step()")
        local = self._local_actions(action)
        u = _cvgnn.clip_norm(_cvgnn.to_global_frame(local, self.swarm.thetas), self.config.u_max)
        self.swarm.step(u)
        self.observation = _cvgnn.observe(self.swarm, self.config)
        variance = _cvgnn.velocity_variance(self.swarm.velocities)
        info = {"velocity_variance": variance, "step": self.swarm.steps_taken,
                "near_collisions": self.observation.near_collisions,
                "saturated": int(np.count_nonzero(np.abs(local) > self.config.u_max))}
        truncated = self.swarm.steps_taken >= self.max_steps
        return self._obs(), -variance, False, truncated, info

    def render(self):
        """The swarm as an RGB image: agents, communication edges, velocities and body-frame axes.
        Drawn on a matplotlib Agg canvas (no window)."""
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import LineCollection
        from matplotlib.figure import Figure

        width, height = self.render_size
        fig = Figure(figsize=(width / 100.0, height / 100.0), dpi=100)
        canvas = FigureCanvasAgg(fig)
        ax = fig.add_axes([0, 0, 1, 1])
        p = self.swarm.positions
        v = self.swarm.velocities
        if self.observation is not None and len(self.observation.src):
            src, dst = self.observation.src, self.observation.dst
            segments = np.stack([np.stack([p[src].real, p[src].imag], 1),
                                 np.stack([p[dst].real, p[dst].imag], 1)], 1)
            ax.add_collection(LineCollection(segments, colors="0.8", linewidths=0.5))
        heading = np.exp(1j * self.swarm.thetas) * 0.15
        ax.quiver(p.real, p.imag, heading.real, heading.imag, color="tab:red", angles="xy",
                  scale_units="xy", scale=1, width=0.004)
        ax.quiver(p.real, p.imag, v.real, v.imag, color="tab:blue", angles="xy", scale_units="xy",
                  scale=4, width=0.003)
        ax.scatter(p.real, p.imag, s=12, c="black", zorder=3)
        if len(p):
            span = max(float(np.ptp(p.real)), float(np.ptp(p.imag)), 1.0) / 2 + 0.5
            cx, cy = float(np.mean(p.real)), float(np.mean(p.imag))
        else:
            span, cx, cy = 1.0, 0.0, 0.0
        ax.set_xlim(cx - span, cx + span)
        ax.set_ylim(cy - span, cy + span)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.text(0.02, 0.97, "step %d" % self.swarm.steps_taken, transform=ax.transAxes, va="top")
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()

    def close(self):
        pass

    # ---- the controllers ---------------------------------------------------------------------

    def nominal_action(self, mode="centralized"):
        """The nominal controller's action as [N, 2] local accelerations; mode "centralized" (the
        expert, every other agent) or "decentralized" (communication neighbours only)."""
        if mode not in self._controllers:
            self._controllers[mode] = _cvgnn.NominalController(self.config, mode)
        return _pairs(self._controllers[mode](self.swarm)["local"])

    def decentralized_action(self):
        return self.nominal_action("decentralized")

    def policy_action(self, policy):
        """The action of a cvgnn.GnnPolicy (or any callable(observation) -> local actions)."""
        if self.observation is None:
            raise RuntimeError("call reset() first")
        return self._local_pairs(policy(self.observation))

    def graph(self):
        """The current communication graph as a cvgnn.Graph (with rotations and angles)."""
        return self.observation.graph()

    # ---- helpers -----------------------------------------------------------------------------

    def _obs(self):
        o = self.observation
        return {"features": o.features, "features_real": o.features_real,
                "edges": np.stack([o.src, o.dst]), "rot": o.rot, "phi": o.phi}

    def _local_actions(self, action):
        a = np.asarray(action)
        n = self.num_agents
        if np.iscomplexobj(a):
            if a.shape != (n,):
                raise ValueError("a complex action must have shape (%d,), got %s" % (n, a.shape))
            z = np.ascontiguousarray(a, dtype=np.complex128)
        else:
            if a.shape != (n, 2):
                raise ValueError("an action must have shape (%d, 2) (or (%d,) complex), got %s" % (n, n, a.shape))
            if a.dtype.kind not in "fi":
                raise TypeError("action dtype must be float, got %s" % a.dtype)
            a = a.astype(np.float64)
            z = np.empty(n, np.complex128)  # x + 1j * y would turn y = inf into nan + inf j
            z.real, z.imag = a[:, 0], a[:, 1]
        # Checked before any arithmetic: rotating and clipping inf gives NaN, which would hide
        # the value the caller passed.
        bad = ~np.isfinite(z)
        if bad.any():
            i = int(np.argmax(bad))
            value = z[i] if np.iscomplexobj(a) else a[i]
            raise ValueError("SwarmEnv: the action of agent %d is %s; actions must be finite" % (i, value))
        return z

    def _local_pairs(self, a):
        return _pairs(self._local_actions(a))


def _pairs(z):
    z = np.asarray(z)
    return np.stack([z.real, z.imag], axis=1)


class SwarmParallelEnv:
    """The swarm as a multi-agent environment with PettingZoo's ParallelEnv API shape (no
    pettingzoo needed): one agent per robot, named "agent_0" ... "agent_{N-1}".

    reset(seed=None, options=None) -> (observations, infos) and step(actions) -> (observations,
    rewards, terminations, truncations, infos), every one a dict keyed by agent name. The
    arguments are SwarmEnv's (a SwarmConfig or its fields, max_steps, render_size), checked the
    same way at construction.

    Observation of an agent: its own local features in its own body frame, [Re F1, Im F1, Re F2,
    Im F2, Re F3, Im F3] as float64 (6,) (SwarmEnv's features_real row: F1..F3 are already sums
    over its communication neighbours, SPEC.md section 5). Action: its acceleration in its own
    body frame, float (2,), clipped by norm to u_max (SwarmEnv's convention). Reward: the shared
    team reward, minus the velocity variance after the step, the same for every agent (an
    episode's return is minus the paper's cost). No agent terminates; all are truncated after
    max_steps, and `agents` is then empty until the next reset. The communication graph (for a
    GNN policy) is `graph()`; the global state is `state()`.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20, "name": "cvgnn_swarm_v0",
                "is_parallelizable": True}

    def __init__(self, config=None, max_steps=200, render_size=(480, 480), **config_fields):
        self.swarm_env = SwarmEnv(config, max_steps=max_steps, render_size=render_size,
                                  **config_fields)
        self.config = self.swarm_env.config
        self.max_steps = self.swarm_env.max_steps
        self.render_mode = "rgb_array"
        n = self.swarm_env.num_agents
        self.possible_agents = ["agent_%d" % i for i in range(n)]
        self._index = {name: i for i, name in enumerate(self.possible_agents)}
        self.agents = []
        self._observation_space = Box(-np.inf, np.inf, (6,), np.float64)
        self._action_space = Box(-self.config.u_max, self.config.u_max, (2,), np.float64)
        # Positions, velocities (x and y each) and frame angles of every agent.
        self.state_space = Box(-np.inf, np.inf, (5 * n,), np.float64)

    # ---- the ParallelEnv API -----------------------------------------------------------------

    @property
    def num_agents(self):
        return len(self.agents)

    @property
    def max_num_agents(self):
        return len(self.possible_agents)

    @property
    def swarm(self):
        return self.swarm_env.swarm

    def observation_space(self, agent):
        self._agent_index(agent)
        return self._observation_space

    def action_space(self, agent):
        self._agent_index(agent)
        return self._action_space

    def reset(self, seed=None, options=None):
        obs, info = self.swarm_env.reset(seed=seed, options=options)
        self.agents = list(self.possible_agents)
        return self._per_agent(obs), {name: dict(info) for name in self.agents}

    def step(self, actions):
        if not self.agents:
            ended = self.swarm_env.observation is not None
            raise RuntimeError("SwarmParallelEnv.step: no live agents (%s); call reset()"
                               % ("the episode ended after %d steps" % self.max_steps if ended
                                  else "not reset yet"))
        obs, reward, terminated, truncated, info = self.swarm_env.step(self._joint_action(actions))
        names = self.agents
        observations = self._per_agent(obs)
        rewards = {name: reward for name in names}
        terminations = {name: terminated for name in names}
        truncations = {name: truncated for name in names}
        infos = {name: dict(info) for name in names}
        if terminated or truncated:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def render(self):
        return self.swarm_env.render()

    def close(self):
        self.swarm_env.close()

    def state(self):
        """The global state (what no agent sees): [Re p, Im p, Re v, Im v, theta], (5N,)."""
        s = self.swarm_env.swarm
        p, v = s.positions, s.velocities
        return np.concatenate([p.real, p.imag, v.real, v.imag, s.thetas])

    # ---- extras ------------------------------------------------------------------------------

    def nominal_actions(self, mode="centralized"):
        """The nominal controller's actions as {agent: (2,) local acceleration}."""
        a = self.swarm_env.nominal_action(mode)
        return {name: a[i] for i, name in enumerate(self.possible_agents)}

    def graph(self):
        """The current communication graph (a cvgnn.Graph with rotations and angles)."""
        return self.swarm_env.graph()

    # ---- helpers -----------------------------------------------------------------------------

    def _agent_index(self, agent):
        try:
            return self._index[agent]
        except (KeyError, TypeError):
            raise KeyError("unknown agent %r (agents are agent_0 .. agent_%d)"
                           % (agent, len(self.possible_agents) - 1)) from None

    def _per_agent(self, obs):
        rows = np.array(obs["features_real"])  # one copy, so later steps cannot change it
        return {name: rows[i] for i, name in enumerate(self.possible_agents)}

    def _joint_action(self, actions):
        if not isinstance(actions, dict):
            raise TypeError("actions must be a dict {agent name: (2,) action}, got %s"
                            % type(actions).__name__)
        unknown = [k for k in actions if k not in self._index]
        if unknown:
            raise ValueError("actions names unknown agents %s (agents are agent_0 .. agent_%d)"
                             % (unknown[:5], len(self.possible_agents) - 1))
        missing = [name for name in self.agents if name not in actions]
        if missing:
            raise KeyError("actions has no entry for %s (every live agent needs one)"
                           % ", ".join(missing[:5] + (["..."] if len(missing) > 5 else [])))
        joint = np.empty((len(self.possible_agents), 2), np.float64)
        for name, a in actions.items():
            a = np.asarray(a)
            if a.shape != (2,) or a.dtype.kind not in "fi":
                raise ValueError("the action of %s must be 2 real numbers (shape (2,)), got "
                                 "dtype %s and shape %s" % (name, a.dtype, a.shape))
            if not np.all(np.isfinite(a)):
                raise ValueError("the action of %s is %s; actions must be finite" % (name, a))
            joint[self._index[name]] = a
        return joint
