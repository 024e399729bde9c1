"""The calculators (``sixdma channel`` / ``sixdma beams``) and the flashed controller."""

from __future__ import annotations

import json
import os

import numpy as np

from . import _core
from ._env import (
    ACT_TOTAL,
    OBS_TOTAL,
    RECORD_LEN,
    SixdmaGymEnv,
    SixdmaParallelEnv,
    _ACT,
    _OBS,
    _action,
    check_seed,
    scenario_source,
    to_json,
)


def _f32(x):
    return float(np.float32(x))


def _report(text):
    """The CLI's JSON report as a dict: numbers as Python floats (the f32 values the core
    computed, exactly), lists of numbers as float32 NumPy arrays, booleans and null as such."""
    out = {}
    for key, value in json.loads(text).items():
        if isinstance(value, list):
            out[key] = np.asarray(value, dtype=np.float32)
        elif isinstance(value, bool) or value is None:
            out[key] = value
        elif key == "solve_ms":
            out[key] = float(value)
        else:
            out[key] = _f32(value)
    return out


def channel(state) -> dict:
    """``sixdma channel``: ``state`` is the CLI's JSON document as a dict (examples/state.json);
    returns its report (same keys): SINR, rates, sum rate, sensing SNRs, power, geometry checks."""
    return _report(_core.channel_json(to_json(state, "state")))


def beams(state) -> dict:
    """``sixdma beams``: the per-slot beam optimiser on ``state`` (examples/beams-state.json,
    with ``p_max_w`` and ``gamma_min_db``); returns the CLI's report: the metrics of the
    optimised beams, ``beamforming`` (M × N × [re, im], √W), ``feasible``, ``solve_ms``."""
    return _report(_core.beams_json(to_json(state, "state")))


class Controller:
    """Exported weight blobs (``sixdma export``: ``weights/`` or ``weights-q16/``) run through
    the core's controller, exactly as the firmware runs them. ``mode``: ``"f32"`` or
    ``"fixed"`` (Q16.16 inside)."""

    def __init__(self, core):
        self._core = core

    @classmethod
    def load(cls, weights_dir, mode="f32"):
        if not isinstance(weights_dir, (str, os.PathLike)):
            raise TypeError(f"`weights_dir` must be a path (got {type(weights_dir).__name__})")
        if not isinstance(mode, str):
            raise TypeError(f"`mode` must be a string (got {type(mode).__name__})")
        return cls(_core.CoreController(os.fspath(weights_dir), mode))

    @property
    def scheme(self) -> str:
        return self._core.scheme

    @property
    def mode(self) -> str:
        return self._core.mode

    @property
    def beam_head(self) -> str:
        return self._core.beam_head

    @property
    def blob_crcs(self) -> list:
        return self._core.blob_crcs

    def act(self, observations):
        """The actors' proposals (before the shield) for a dict of per-agent observations
        (PettingZoo's) or a flat 111-float observation (the Gymnasium wrapper's); returns the
        same form. A structured beam head's output is already turned into beams."""
        flat_in = not isinstance(observations, dict)
        if flat_in:
            obs = _action(observations, "observations", OBS_TOTAL)
        else:
            obs = np.empty(OBS_TOTAL, dtype=np.float32)
            for name, (i, j) in _OBS.items():
                if name not in observations:
                    raise ValueError(f"`observations` is missing agent `{name}`")
                obs[i:j] = _action(observations[name], name, j - i)
        out = np.empty(ACT_TOTAL, dtype=np.float32)
        self._core.act(np.ascontiguousarray(obs), out)
        return out if flat_in else {name: out[i:j].copy() for name, (i, j) in _ACT.items()}

    def step(self, env):
        """Plays the next slot of ``env`` (a ``parallel_env`` or ``gym_env``) with this
        controller (``controller::run_slot``: observe, infer, shield, sensing guard, apply) and
        returns what ``env.step`` returns."""
        if not isinstance(env, (SixdmaParallelEnv, SixdmaGymEnv)):
            raise TypeError(f"`env` must be a sixdma parallel_env or gym_env (got {type(env).__name__})")
        if isinstance(env, SixdmaParallelEnv) and not env.agents or isinstance(env, SixdmaGymEnv) and not env._running:
            raise ValueError("step() without a running episode: call reset()")
        obs = np.empty(OBS_TOTAL, dtype=np.float32)
        rec = np.empty(RECORD_LEN, dtype=np.float64)
        done = self._core.run_slot(env._core, obs, rec)
        return env._finish(obs, rec, done)

    def evaluate(self, episodes=1, seed=1_000_000, scenario=None) -> list:
        """Whole episodes (seeds ``seed``, ``seed + 1``, …; ``sixdma eval``'s default start):
        per episode the core's metrics, the controller's audit and the trace hash."""
        if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 0:
            raise ValueError(f"`episodes` must be a non-negative integer (got {episodes!r})")
        kind, text = scenario_source(scenario)
        return self._core.evaluate(kind, text, int(episodes), check_seed(seed))

    def trace(self, seed=42, scenario="paper") -> str:
        """The bit-exact text trace of one episode (firmware-sim/README.md). With the defaults
        and the golden weights it is firmware-sim/golden/seed42_random_<mode>.trace."""
        kind, text = scenario_source(scenario)
        return self._core.trace(kind, text, check_seed(seed))


def write_random_weights(weights_dir, seed, storage="f32", scheme="proposed"):
    """Writes the firmware simulation's seeded random weight set to ``weights_dir`` (seed 42 is
    the golden traces' set)."""
    _core.write_random_weights(os.fspath(weights_dir), check_seed(seed), storage, scheme)
