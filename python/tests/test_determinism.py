"""A seed replays bit for bit, and the trace hash is the Rust environment's."""

import json
import struct

import numpy as np
import pytest

import sixdma
from conftest import DATA

MASK = (1 << 64) - 1


class SplitMix64:
    """The core's generator (core/src/rng.rs), bit for bit."""

    def __init__(self, seed):
        self.state = seed & MASK

    def next_u64(self):
        self.state = (self.state + 0x9E3779B97F4A7C15) & MASK
        z = self.state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
        return z ^ (z >> 31)

    def symmetric_f32(self):
        # 2·((next_u32 >> 8) / 2^24) − 1: exact in f32 and in f64 alike.
        k = (self.next_u64() >> 32) >> 8
        return 2.0 * (k / 16777216.0) - 1.0


def replay(scheme, seed, action_seed):
    """tests/tests/python_fixtures.rs's action sequence through sixdma.parallel_env."""
    env = sixdma.parallel_env(scheme=scheme, seed=seed)
    env.reset()
    rng = SplitMix64(action_seed)
    sums = dict.fromkeys(sixdma.AGENTS, 0.0)
    while env.agents:
        k = env.slot
        flat = np.array([rng.symmetric_f32() for _ in range(54)], dtype=np.float32)
        if k % 7 == 3:
            flat[4] = np.nan
        if k % 11 == 5:
            flat[16:48] = np.nan
        if k % 30 == 20:
            flat[48:54] = np.nan
        actions = {f"uav_{m}": flat[4 * m : 4 * m + 4] for m in range(4)}
        actions["beam"] = flat[16:48]
        actions["sixdma"] = flat[48:54]
        _, rewards, _, _, infos = env.step(actions)
        for a in sixdma.AGENTS:
            sums[a] += rewards[a]
    return env, [sums[a] for a in sixdma.AGENTS]


def test_splitmix_matches_the_core_sequence():
    # The first values of SplitMix64(0), as published (Steele et al.; java.util.SplittableRandom).
    r = SplitMix64(0)
    assert r.next_u64() == 0xE220A8397B1DCDAF
    assert r.next_u64() == 0x6E789E6AA1B965F4


CASES = json.loads((DATA / "rust_trace_hashes.json").read_text())["cases"]


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c['scheme']}-seed{c['seed']}")
def test_trace_hash_equals_rust(case):
    env, sums = replay(case["scheme"], case["seed"], case["action_seed"])
    assert env.trace_hash == int(case["trace_hash"])
    # Rewards are the core's f32 values, summed in f64 in the same order as the Rust test.
    assert [struct.unpack("<d", int(b, 16).to_bytes(8, "little"))[0] for b in case["reward_sums_f64_bits"]] == sums
    assert env.episode_metrics()["shield_interventions"] == case["shield_interventions"]


def test_same_seed_replays_bit_for_bit():
    def episode(seed):
        env = sixdma.gym_env(seed=seed)
        obs, _ = env.reset()
        rng = np.random.default_rng(42)
        frames, done = [obs], False
        while not done:
            obs, r, done, _, info = env.step(rng.uniform(-1, 1, 54).astype(np.float32))
            frames.append(obs)
            frames.append(np.float64([r, info["sum_rate_bps_hz"]]))
        return env.trace_hash, frames

    h1, f1 = episode(9)
    h2, f2 = episode(9)
    h3, _ = episode(10)
    assert h1 == h2 and h1 != h3
    for a, b in zip(f1, f2):
        assert a.tobytes() == b.tobytes()


def test_reset_seed_sequence():
    env = sixdma.parallel_env(seed=50)
    env.reset()
    assert env.seed == 50
    env.reset()
    assert env.seed == 51
    env.reset(seed=7)
    assert env.seed == 7
    env.reset()
    assert env.seed == 8
