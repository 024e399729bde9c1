"""sixdma.channel / sixdma.beams agree with `sixdma channel` / `sixdma beams` on examples/."""

import json
import os
import subprocess

import numpy as np
import pytest

import sixdma
from conftest import DATA, ROOT


def example(name):
    return json.loads((ROOT / "examples" / name).read_text())


def assert_same_report(ours, cli):
    """Same keys; every number equal to the CLI's f32 exactly."""
    cli = {k: v for k, v in cli.items() if k != "solve_ms"}
    assert set(ours) - {"solve_ms"} == set(cli)
    for key, value in cli.items():
        mine = ours[key]
        if isinstance(value, list):
            assert isinstance(mine, np.ndarray) and mine.dtype == np.float32, key
            np.testing.assert_array_equal(mine, np.asarray(value, dtype=np.float32), err_msg=key)
        elif isinstance(value, bool) or value is None:
            assert mine is value, key
        else:
            assert isinstance(mine, float) and mine == float(np.float32(value)), key


def cli(*args, stdin):
    """The `sixdma` binary when SIXDMA_BIN names it (CI does after cargo xtask ci)."""
    exe = os.environ.get("SIXDMA_BIN")
    if not exe or not os.path.exists(exe):
        pytest.skip("SIXDMA_BIN not set: the pinned fixtures are compared instead")
    out = subprocess.run([exe, *args, "--input", "-"], input=stdin, capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def test_channel_matches_the_cli_fixture():
    ours = sixdma.channel(example("state.json"))
    assert_same_report(ours, json.loads((DATA / "channel-state.json").read_text()))
    assert ours["rate_bps_hz"].shape == (4,) and ours["antenna_positions"].shape == (4, 3)
    assert ours["sum_rate_bps_hz"] == pytest.approx(float(ours["rate_bps_hz"].sum()), rel=1e-6)


def test_beams_matches_the_cli_fixture():
    ours = sixdma.beams(example("beams-state.json"))
    assert_same_report(ours, json.loads((DATA / "beams-beams-state.json").read_text()))
    assert ours["beamforming"].shape == (4, 4, 2) and ours["feasible"] is True
    assert ours["solve_ms"] >= 0
    # The optimised beams fed back into the channel calculator give the same metrics.
    state = example("beams-state.json")
    state["beamforming"] = ours["beamforming"]
    again = sixdma.channel(state)
    assert again["sum_rate_bps_hz"] == ours["sum_rate_bps_hz"]


def test_channel_accepts_numpy():
    state = example("state.json")
    state["uavs"] = np.asarray(state["uavs"])
    state["surface"]["center"] = np.float64(state["surface"]["center"])
    assert sixdma.channel(state)["sum_rate_bps_hz"] == sixdma.channel(example("state.json"))["sum_rate_bps_hz"]


@pytest.mark.parametrize("command,name", [("channel", "state.json"), ("beams", "beams-state.json")])
def test_live_cli(command, name):
    text = (ROOT / "examples" / name).read_text()
    out = cli(command, stdin=text)
    assert_same_report(getattr(sixdma, command)(json.loads(text)), out)
