"""PettingZoo and Gymnasium environments over the core's MDP (``sixdma._core.CoreEnv``).

One ``step`` is one slot. Every agent's observation and action is a slice of the flat layouts
the Rust side exports (``_core.OBSERVATION_LAYOUT`` / ``ACTION_LAYOUT``); the per-slot record
(``_core.RECORD_LAYOUT``) carries the core's rewards and metrics. See python/README.md for how
the 6DMA agent's T_r-slot period maps onto the parallel API.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector.utils import batch_space
from pettingzoo import ParallelEnv

from . import _core

AGENTS = tuple(name for name, _, _ in _core.ACTION_LAYOUT)
_ACT = {name: (at, at + w) for name, at, w in _core.ACTION_LAYOUT}
_OBS = {name: (at, at + w) for name, at, w in _core.OBSERVATION_LAYOUT}
_REC = {name: (at, at + w) for name, at, w in _core.RECORD_LAYOUT}
ACT_TOTAL = _core.ACT_TOTAL
OBS_TOTAL = _core.OBS_TOTAL
RECORD_LEN = _core.RECORD_LEN
CONSTRAINT_NAMES = tuple(_core.CONSTRAINT_NAMES)
REWARDS = ("sum", "beam", "sum_rate")
_U64 = 1 << 64


def _rec(name):
    a, b = _REC[name]
    return a if b == a + 1 else slice(a, b)


# Record columns of the six agents' rewards, in AGENTS order.
_REWARD_COLS = list(range(*_REC["reward_uav"])) + [_REC["reward_beam"][0], _REC["reward_sixdma"][0]]
_R = {k: _rec(k) for k in _REC}


def scenario_source(scenario):
    """(kind, text) for the Rust side: None → the shipped scenarios/default.toml; "paper" → the
    core's ``Scenario::paper_default``; a path (str or os.PathLike) → that TOML file; a dict →
    the TOML's tables as a mapping (same keys as scenarios/default.toml)."""
    if scenario is None or (isinstance(scenario, str) and scenario == "default"):
        return "default", ""
    if isinstance(scenario, str) and scenario == "paper":
        return "paper", ""
    if isinstance(scenario, (str, os.PathLike)):
        path = os.fspath(scenario)
        try:
            with open(path, encoding="utf-8") as f:
                return "toml", f.read()
        except OSError as e:
            raise ValueError(f"`scenario`: cannot read {path}: {e}") from None
    if isinstance(scenario, Mapping):
        return "json", to_json(scenario, "scenario")
    raise TypeError(
        f"`scenario` must be None, \"paper\", a path to a TOML file or a dict (got {type(scenario).__name__})"
    )


def _plain(value, path):
    """A JSON-able copy of ``value``; NumPy arrays and scalars become lists and numbers.
    Non-finite numbers and unsupported types raise, naming the key."""
    if isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise TypeError(f"`{path}` has a non-string key {k!r}")
            out[k] = _plain(v, f"{path}.{k}" if path else k)
        return out
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return [_plain(v, f"{path}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        if not math.isfinite(value):
            raise ValueError(f"`{path}` must be a finite number (got {value})")
        return float(value)
    if value is None or isinstance(value, str):
        return value
    raise TypeError(f"`{path}` has an unsupported type {type(value).__name__}")


def to_json(value, what):
    if not isinstance(value, Mapping):
        raise TypeError(f"`{what}` must be a dict (got {type(value).__name__})")
    return json.dumps(_plain(value, ""))


def check_seed(seed, what="seed"):
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"`{what}` must be an integer (got {type(seed).__name__})")
    seed = int(seed)
    if not 0 <= seed < _U64:
        raise ValueError(f"`{what}` must lie in [0, 2**64) (got {seed})")
    return seed


def check_scheme(scheme):
    if not isinstance(scheme, str):
        raise TypeError(f"`scheme` must be a string (got {type(scheme).__name__})")
    return scheme


def check_draws(draws):
    if not isinstance(draws, bool):
        raise TypeError(f"`draws` must be True or False (got {type(draws).__name__})")
    return draws


def check_reward(reward):
    if reward not in REWARDS:
        raise ValueError(f"`reward` must be one of {', '.join(map(repr, REWARDS))} (got {reward!r})")
    return reward


def _action(value, key, width):
    """``value`` as a float32 vector of ``width``; NaN passes through to the shield."""
    try:
        a = np.asarray(value, dtype=np.float32)
    except (TypeError, ValueError):
        raise TypeError(f"action `{key}` must be numbers (got {type(value).__name__})") from None
    if a.size != width:
        raise ValueError(f"action `{key}` has {a.size} values (shape {a.shape}), expected {width}")
    return a.reshape(width)


_I = {k: a for k, (a, b) in _REC.items()}
_S = {k: slice(a, b) for k, (a, b) in _REC.items()}
_N_AGENTS = len(AGENTS)
# The UAV agents lead AGENTS (uav_0 … uav_{M-1}), then beam and sixdma.
_UAVS = _N_AGENTS - 2
assert all(a == f"uav_{m}" for m, a in enumerate(AGENTS[:_UAVS]))
assert _REWARD_COLS == list(range(_N_AGENTS)), "the six rewards lead the record"


def _make_slot_info():
    i = {k: a for k, a in _I.items()}
    slot, rate, mean_i, power, hard = i["slot"], i["sum_rate_bps_hz"], i["sensing_snr_mean"], i["tx_power_w"], i["hard_violations"]
    shield, s_uav, s_beam, s_six = i["shield_interventions"], i["shield_uav"], i["shield_beam"], i["shield_sixdma"]
    guarded, acted, blocking = i["sensing_guarded"], i["sixdma_acted"], i["blocking_proposed"]
    paid, due = i["sixdma_reward_paid"], i["sixdma_due"]
    rates, sinr, snr = _S["rate_bps_hz"], _S["sinr"], _S["sensing_snr"]
    viol, coll, rew = _S["violations"], _S["collision_proposed"], slice(0, _N_AGENTS)
    log10, inf = math.log10, math.inf

    def slot_info(rec):
        """The per-slot metrics of one record (the ``infos`` of PettingZoo and Gymnasium).
        Arrays are views of the step's own record (a fresh float64 array every step):
        ``violations`` counts this slot's violations per constraint (``sixdma.CONSTRAINT_NAMES``
        order), ``rewards`` every agent's reward (``sixdma.AGENTS`` order)."""
        r = rec.tolist()
        mean = r[mean_i]
        return {
            "slot": int(r[slot]),
            "sum_rate_bps_hz": r[rate],
            "rate_bps_hz": rec[rates],
            "sinr": rec[sinr],
            "sensing_snr": rec[snr],
            "sensing_snr_mean": mean,
            "sensing_snr_mean_db": 10.0 * log10(mean) if mean > 0 else -inf,
            "tx_power_w": r[power],
            "hard_violations": int(r[hard]),
            "violations": rec[viol],
            "shield_interventions": int(r[shield]),
            "shield_uav": int(r[s_uav]),
            "shield_beam": int(r[s_beam]),
            "shield_sixdma": int(r[s_six]),
            "sensing_guarded": r[guarded] != 0,
            "sixdma_acted": r[acted] != 0,
            "blocking_proposed": r[blocking] != 0,
            "collision_proposed": rec[coll],
            "sixdma_reward_paid": r[paid] != 0,
            "sixdma_due": r[due] != 0,
            "rewards": rec[rew],
        }

    return slot_info


slot_info = _make_slot_info()


def violations_by_name(info):
    """``info["violations"]`` as a dict keyed by constraint name."""
    return {k: int(v) for k, v in zip(CONSTRAINT_NAMES, info["violations"])}


_REWARD_INDEX = {"sum": 0, "beam": 1, "sum_rate": 2}


def scalar_reward(rec, reward):
    """The centralised reward of one record (or of a batch, last axis)."""
    if reward == "sum":
        return rec[..., _REWARD_COLS].sum(axis=-1)
    if reward == "beam":
        return rec[..., _R["reward_beam"]]
    return rec[..., _R["sum_rate_bps_hz"]]


class _Core:
    """What the three environments share: the Rust environment, its bounds and the seed rule
    (the first reset without a seed uses the constructor's seed, each later one the previous
    seed + 1; ``reset(seed=s)`` restarts the sequence at ``s``)."""

    def _init_core(self, scenario, scheme, seed, draws):
        kind, text = scenario_source(scenario)
        self._core = _core.CoreEnv(kind, text, check_scheme(scheme), check_draws(draws))
        self._next_seed = check_seed(seed)
        lo, hi = self._core.observation_bounds()
        self._obs_low = np.asarray(lo, dtype=np.float32)
        self._obs_high = np.asarray(hi, dtype=np.float32)

    def _reset_core(self, seed):
        s = self._next_seed if seed is None else check_seed(seed)
        self._next_seed = (s + 1) % _U64
        obs = np.empty(OBS_TOTAL, dtype=np.float32)
        self._core.reset(s, obs)
        return obs

    @property
    def trace_hash(self) -> int:
        """FNV-1a 64 of the episode so far (``Env::trace_hash``): equal to the Rust
        environment's for the same scenario, scheme, seed and actions."""
        return self._core.trace_hash

    @property
    def seed(self) -> int:
        """The seed of the current episode."""
        return self._core.seed

    @property
    def slot(self) -> int:
        return self._core.slot

    @property
    def sixdma_due(self) -> bool:
        """Whether the 6DMA agent's action is read at the next step."""
        return self._core.sixdma_due

    @property
    def slots(self) -> int:
        return self._core.slots

    @property
    def sixdma_period_slots(self) -> int:
        return self._core.sixdma_period_slots

    def episode_metrics(self) -> dict:
        """The core's per-episode totals (``Env::metrics``)."""
        return self._core.episode_metrics()

    def plant_state(self) -> dict:
        """UAV positions, surface pose, end points and targets."""
        return self._core.state()


class SixdmaParallelEnv(_Core, ParallelEnv):
    """PettingZoo ``ParallelEnv``: agents ``uav_0 … uav_3``, ``beam``, ``sixdma``; one step is
    one slot. The ``sixdma`` action is read only on slots where the 6DMA agent is due
    (``infos[...]["sixdma_due"]`` of the previous step, or ``env.sixdma_due``); its reward is
    0 except on the step that closes its T_r-slot window, which pays the core's r_6DMA."""

    metadata = {"name": "sixdma_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(self, scenario=None, scheme="proposed", seed=0, draws=False):
        self._init_core(scenario, scheme, seed, draws)
        self.possible_agents = list(AGENTS)
        self.agents = []
        self.render_mode = None
        self.observation_spaces = {
            a: spaces.Box(self._obs_low[i:j], self._obs_high[i:j], dtype=np.float32) for a, (i, j) in _OBS.items()
        }
        self.action_spaces = {a: spaces.Box(-1.0, 1.0, shape=(j - i,), dtype=np.float32) for a, (i, j) in _ACT.items()}
        self._flat = np.zeros(ACT_TOTAL, dtype=np.float32)

    def observation_space(self, agent):
        return self.observation_spaces[agent]

    def action_space(self, agent):
        return self.action_spaces[agent]

    def _split(self, obs):
        return {a: obs[i:j] for a, (i, j) in _OBS.items()}

    def _live(self):
        """The agents of the next slot: the UAVs in the system (issue 23), the beam and 6DMA agents."""
        bits = self._core.active_bits
        return [a for m, a in enumerate(AGENTS) if m >= _UAVS or bits & (1 << m)]

    def reset(self, seed=None, options=None):
        obs = self._reset_core(seed)
        self.agents = self._live()
        info = {"seed": self._core.seed, "sixdma_due": self._core.sixdma_due}
        split = self._split(obs)
        return {a: split[a] for a in self.agents}, {a: info for a in self.agents}

    def _flat_actions(self, actions):
        if not isinstance(actions, Mapping):
            raise TypeError(f"`actions` must be a dict keyed by agent (got {type(actions).__name__})")
        due = self._core.sixdma_due
        for key in actions:
            if key not in _ACT:
                raise ValueError(f"`actions` has an unknown agent `{key}` (agents: {', '.join(AGENTS)})")
        flat = self._flat
        for name, (i, j) in _ACT.items():
            if name not in actions:
                # The 6DMA agent off its slots, and UAVs not in the system, need no action.
                if (name == "sixdma" and not due) or name not in self.agents:
                    flat[i:j] = 0.0
                    continue
                raise ValueError(f"`actions` is missing agent `{name}`")
            flat[i:j] = _action(actions[name], name, j - i)
        return flat

    def _finish(self, obs, rec, done):
        info = slot_info(rec)
        rewards = dict(zip(AGENTS, info["rewards"].tolist()))
        acted = self.agents
        self.agents = [] if done else self._live()
        if done:
            info["trace_hash"] = self._core.trace_hash
            info["episode"] = self._core.episode_metrics()
        # A UAV that leaves is terminated; one that joins appears with reward 0 (issue 23).
        keys = acted + [a for a in self.agents if a not in acted]
        split = self._split(obs)
        return (
            {a: split[a] for a in keys},
            {a: rewards[a] if a in acted else 0.0 for a in keys},
            {a: done or a not in self.agents for a in keys},
            {a: False for a in keys},
            {a: info for a in keys},
        )

    def step(self, actions):
        if not self.agents:
            raise ValueError("step() without a running episode: call reset()")
        flat = self._flat_actions(actions)
        obs = np.empty(OBS_TOTAL, dtype=np.float32)
        rec = np.empty(RECORD_LEN, dtype=np.float64)
        done, _ = self._core.step(flat, obs, rec)
        return self._finish(obs, rec, done)

    def render(self):
        return None

    def close(self):
        pass


class SixdmaGymEnv(_Core, gymnasium.Env):
    """Gymnasium single-agent wrapper: one centralised controller. The observation is every
    agent's observation concatenated (uav_0 … uav_3, beam, sixdma: 111 floats), the action
    every agent's action concatenated in the same order (54 floats in [-1, 1]; the sixdma part
    is read only on slots where it is due). ``reward``: ``"sum"`` (default) the sum of the six
    agents' core rewards of the slot, ``"beam"`` the core's r_beam, ``"sum_rate"`` R_total.
    ``info`` is the per-slot metrics (``info["rewards"]``: every agent's reward, AGENTS order)."""

    metadata = {"render_modes": []}

    def __init__(self, scenario=None, scheme="proposed", seed=0, reward="sum", draws=False):
        self._init_core(scenario, scheme, seed, draws)
        self.reward_kind = check_reward(reward)
        self._reward_index = _REWARD_INDEX[reward]
        self.observation_space = spaces.Box(self._obs_low, self._obs_high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(ACT_TOTAL,), dtype=np.float32)
        self.render_mode = None
        self._running = False

    def reset(self, *, seed=None, options=None):
        super().reset(seed=None if seed is None else check_seed(seed))
        obs = self._reset_core(seed)
        self._running = True
        return obs, {"seed": self._core.seed, "sixdma_due": self._core.sixdma_due}

    def step(self, action):
        if not self._running:
            raise ValueError("step() without a running episode: call reset()")
        a = _action(action, "action", ACT_TOTAL)
        obs = np.empty(OBS_TOTAL, dtype=np.float32)
        rec = np.empty(RECORD_LEN, dtype=np.float64)
        done, reward = self._core.step(a, obs, rec, self._reward_index)
        return self._finish(obs, rec, done, reward)

    def _finish(self, obs, rec, done, reward=None):
        info = slot_info(rec)
        if done:
            self._running = False
            info["trace_hash"] = self._core.trace_hash
            info["episode"] = self._core.episode_metrics()
        if reward is None:
            reward = float(scalar_reward(rec, self.reward_kind))
        return obs, reward, done, False, info


_AUTORESET = getattr(getattr(gymnasium.vector, "AutoresetMode", None), "NEXT_STEP", None)


class SixdmaVectorEnv(gymnasium.vector.VectorEnv):
    """``num_envs`` environments stepped by one call into Rust (Gymnasium ``VectorEnv``,
    next-step autoreset: the step after an episode ends returns its reset observation with
    reward 0, and that sub-environment's action is ignored). Sub-environment ``i`` plays its
    ``e``-th episode with seed ``seed + i + e·num_envs``. Observations, actions and ``reward``
    are the Gymnasium wrapper's; ``infos`` holds per-slot arrays."""

    metadata = {"render_modes": [], "autoreset_mode": _AUTORESET}

    def __init__(self, num_envs=8, scenario=None, scheme="proposed", seed=0, reward="sum", draws=False):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"`num_envs` must be a positive integer (got {num_envs!r})")
        kind, text = scenario_source(scenario)
        self.num_envs = int(num_envs)
        self._core = _core.CoreVecEnv(self.num_envs, kind, text, check_scheme(scheme), check_draws(draws))
        self._seed = check_seed(seed)
        self.reward_kind = check_reward(reward)
        self._reward_index = _REWARD_INDEX[reward]
        lo, hi = self._core.observation_bounds()
        self.single_observation_space = spaces.Box(np.asarray(lo, np.float32), np.asarray(hi, np.float32), dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(ACT_TOTAL,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        self._started = False

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self._seed = check_seed(seed)
        obs = np.empty((self.num_envs, OBS_TOTAL), dtype=np.float32)
        self._core.reset(self._seed, obs)
        self._started = True
        return obs, {"seed": np.asarray(self._core.seeds(), dtype=np.uint64)}

    def step(self, actions):
        if not self._started:
            raise ValueError("step() before reset()")
        try:
            a = np.ascontiguousarray(actions, dtype=np.float32)
        except (TypeError, ValueError):
            raise TypeError(f"`actions` must be numbers (got {type(actions).__name__})") from None
        if a.shape != (self.num_envs, ACT_TOTAL):
            raise ValueError(f"`actions` has shape {a.shape}, expected {(self.num_envs, ACT_TOTAL)}")
        obs = np.empty((self.num_envs, OBS_TOTAL), dtype=np.float32)
        rec = np.empty((self.num_envs, RECORD_LEN), dtype=np.float64)
        rewards = np.empty(self.num_envs, dtype=np.float64)
        self._core.step(a, obs, rec, rewards, self._reward_index)
        terminated = rec[:, _R["done"]] != 0
        infos = {
            "sum_rate_bps_hz": rec[:, _R["sum_rate_bps_hz"]],
            "sensing_snr_mean": rec[:, _R["sensing_snr_mean"]],
            "hard_violations": rec[:, _R["hard_violations"]].astype(np.int64),
            "shield_interventions": rec[:, _R["shield_interventions"]].astype(np.int64),
            "rewards": rec[:, _REWARD_COLS],
            "slot": rec[:, _R["slot"]].astype(np.int64),
        }
        return obs, rewards, terminated, np.zeros(self.num_envs, dtype=bool), infos

    def trace_hashes(self):
        """Each sub-environment's ``Env::trace_hash`` (the episode just finished, until reset)."""
        return self._core.trace_hashes()


def parallel_env(scenario=None, scheme="proposed", seed=0, draws=False):
    """The paper's MDP as a PettingZoo ``ParallelEnv`` (see :class:`SixdmaParallelEnv`).
    ``draws=True``: ``scenario`` is a site (its ``[distribution]`` table, docs/site.md) and
    each ``reset(seed=s)`` plays the instance ``sixdma scenario draw --seed s`` prints."""
    return SixdmaParallelEnv(scenario=scenario, scheme=scheme, seed=seed, draws=draws)


def gym_env(scenario=None, scheme="proposed", seed=0, reward="sum", draws=False):
    """The MDP for one centralised controller, as a Gymnasium ``Env`` (:class:`SixdmaGymEnv`);
    ``draws`` as for :func:`parallel_env`."""
    return SixdmaGymEnv(scenario=scenario, scheme=scheme, seed=seed, reward=reward, draws=draws)


def vector_env(num_envs=8, scenario=None, scheme="proposed", seed=0, reward="sum", draws=False):
    """``num_envs`` Gymnasium wrappers stepped in one call (:class:`SixdmaVectorEnv`); with
    ``draws=True`` every sub-environment's episode plays the draw of its own seed."""
    return SixdmaVectorEnv(num_envs=num_envs, scenario=scenario, scheme=scheme, seed=seed, reward=reward, draws=draws)
