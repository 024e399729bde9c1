"""sixdma.Controller runs exported blobs through the core's controller, as the firmware does."""

import numpy as np
import pytest

import sixdma
from conftest import ROOT


@pytest.fixture(scope="module")
def golden_dirs(tmp_path_factory):
    """The golden traces' weights: the firmware simulation's random set, seed 42."""
    base = tmp_path_factory.mktemp("weights")
    sixdma.write_random_weights(base / "f32", 42, storage="f32")
    sixdma.write_random_weights(base / "fixed", 42, storage="q16")
    return base


@pytest.mark.parametrize("mode", ["f32", "fixed"])
def test_trace_is_the_golden_trace(golden_dirs, mode):
    ctrl = sixdma.Controller.load(golden_dirs / mode, mode=mode)
    assert ctrl.scheme == "proposed" and ctrl.mode == mode and len(ctrl.blob_crcs) == 6
    golden = (ROOT / "firmware-sim" / "golden" / f"seed42_random_{mode}.trace").read_text()
    assert ctrl.trace(seed=42, scenario="paper") == golden


def test_step_drives_the_python_env(golden_dirs):
    ctrl = sixdma.Controller.load(golden_dirs / "f32")
    [row] = ctrl.evaluate(episodes=1, seed=5)
    env = sixdma.parallel_env(seed=5)
    env.reset()
    total, guarded = 0.0, 0
    while env.agents:
        _, rewards, _, _, infos = ctrl.step(env)
        total += infos["beam"]["sum_rate_bps_hz"]
        guarded += infos["beam"]["sensing_guarded"]
    assert env.trace_hash == row["trace_hash"]
    assert row["hard_violations"] == 0 and row["controller_hard_violations"] == 0
    assert guarded == row["sensing_guarded_slots"]
    assert env.episode_metrics()["sum_rate_total"] == row["sum_rate_total"]
    g = sixdma.gym_env(seed=5)
    g.reset()
    done = False
    while not done:
        *_, done, _, info = ctrl.step(g)
    assert g.trace_hash == row["trace_hash"]


def test_act_shapes(golden_dirs):
    ctrl = sixdma.Controller.load(golden_dirs / "f32")
    env = sixdma.parallel_env()
    obs, _ = env.reset()
    actions = ctrl.act(obs)
    assert {a: v.shape for a, v in actions.items()} == {a: env.action_space(a).shape for a in env.agents}
    g = sixdma.gym_env()
    flat = ctrl.act(g.reset()[0])
    assert flat.shape == (54,) and np.isfinite(flat).all()
    np.testing.assert_array_equal(flat[16:48], actions["beam"])
