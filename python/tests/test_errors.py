"""Bad input raises ValueError or TypeError naming the key; NaN actions go to the shield."""

import json

import numpy as np
import pytest

import sixdma
from sixdma import _core
from conftest import ROOT


def example(name):
    return json.loads((ROOT / "examples" / name).read_text())


def default_scenario_dict():
    import tomllib

    return tomllib.loads(_core.DEFAULT_SCENARIO_TOML)


def test_scenario_dict_round_trip():
    env = sixdma.gym_env(scenario=default_scenario_dict(), seed=3)
    ref = sixdma.gym_env(seed=3)
    np.testing.assert_array_equal(env.reset()[0], ref.reset()[0])


@pytest.mark.parametrize(
    "edit,exc,key",
    [
        (lambda d: d["radio"].update(wavelength_mm=1), ValueError, "wavelength_mm"),
        (lambda d: d["radio"].update(wavelength_m="long"), TypeError, "radio.wavelength_m"),
        (lambda d: d["uav"].update(speed_mps_max=-1.0), ValueError, "uav.speed_mps_max"),
        (lambda d: d["time"].update(slots=0), ValueError, "time.slots"),
        (lambda d: d["radio"].update(wavelength_m=float("nan")), ValueError, "radio.wavelength_m"),
        (lambda d: d.pop("radio"), ValueError, "radio"),
    ],
)
def test_bad_scenario_names_the_key(edit, exc, key):
    d = default_scenario_dict()
    edit(d)
    with pytest.raises(exc, match=key.replace(".", r"\.")):
        sixdma.parallel_env(scenario=d)


def test_bad_scenario_types_and_files(tmp_path):
    with pytest.raises(TypeError, match="scenario"):
        sixdma.parallel_env(scenario=42)
    with pytest.raises(ValueError, match="cannot read"):
        sixdma.parallel_env(scenario=tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text(_core.DEFAULT_SCENARIO_TOML.replace("[rewards]", "[rewards]\nbonus = 1"))
    with pytest.raises(ValueError, match="bonus"):
        sixdma.gym_env(scenario=bad)


def test_bad_scheme_seed_reward():
    with pytest.raises(ValueError, match="scheme"):
        sixdma.parallel_env(scheme="sixdma")
    with pytest.raises(TypeError, match="scheme"):
        sixdma.parallel_env(scheme=1)
    with pytest.raises(ValueError, match="seed"):
        sixdma.parallel_env(seed=-1)
    with pytest.raises(TypeError, match="seed"):
        sixdma.gym_env(seed=1.5)
    with pytest.raises(ValueError, match="seed"):
        sixdma.gym_env().reset(seed=2**64)
    with pytest.raises(ValueError, match="reward"):
        sixdma.gym_env(reward="rate")
    with pytest.raises(ValueError, match="num_envs"):
        sixdma.vector_env(num_envs=0)


def test_bad_actions_name_the_agent():
    env = sixdma.parallel_env()
    env.reset()
    good = {a: env.action_space(a).sample() for a in env.agents}
    with pytest.raises(ValueError, match="beam"):
        env.step({**good, "beam": np.zeros(3)})
    with pytest.raises(ValueError, match="uav_2"):
        env.step({k: v for k, v in good.items() if k != "uav_2"})
    with pytest.raises(ValueError, match="sixdma"):  # due at slot 0
        env.step({k: v for k, v in good.items() if k != "sixdma"})
    with pytest.raises(ValueError, match="uav_9"):
        env.step({**good, "uav_9": np.zeros(4)})
    with pytest.raises(TypeError, match="uav_0"):
        env.step({**good, "uav_0": "fast"})
    with pytest.raises(TypeError, match="actions"):
        env.step([1, 2, 3])
    g = sixdma.gym_env()
    with pytest.raises(ValueError, match="step"):
        g.step(np.zeros(54))
    g.reset()
    with pytest.raises(ValueError, match="action"):
        g.step(np.zeros(53))
    v = sixdma.vector_env(num_envs=2)
    v.reset()
    with pytest.raises(ValueError, match="actions"):
        v.step(np.zeros((3, 54)))


def test_step_after_the_end():
    env = sixdma.parallel_env()
    env.reset()
    while env.agents:
        env.step({a: env.action_space(a).sample() for a in env.agents})
    with pytest.raises(ValueError, match="reset"):
        env.step({a: np.zeros(env.action_space(a).shape) for a in env.possible_agents})


def test_nan_actions_go_to_the_shield():
    env = sixdma.parallel_env()
    env.reset(seed=4)
    nan = {a: np.full(env.action_space(a).shape, np.nan, np.float32) for a in env.agents}
    _, rewards, _, _, infos = env.step(nan)
    info = infos["beam"]
    NON_FINITE, FALLBACK = 1 << 0, 1 << 9
    assert info["shield_beam"] & NON_FINITE and info["shield_beam"] & FALLBACK
    assert info["shield_uav"] & NON_FINITE
    assert info["shield_sixdma"] & NON_FINITE
    # One for the layer-2 slot, one for the 6DMA decision (Env::metrics counts both).
    assert info["hard_violations"] == 0 and info["shield_interventions"] == 2
    assert all(np.isfinite(list(rewards.values())))
    g = sixdma.gym_env()
    g.reset()
    obs, r, *_ = g.step(np.full(54, np.inf, np.float32))
    assert np.isfinite(r) and g.observation_space.contains(obs)


@pytest.mark.parametrize(
    "edit,exc,key",
    [
        (lambda s: s.pop("wavelength_m"), ValueError, "wavelength_m"),
        (lambda s: s["surface"].update(center=[0, 0]), ValueError, "surface.center"),
        (lambda s: s["surface"].update(center="up"), TypeError, "surface.center"),
        (lambda s: s["uavs"][1].__setitem__(2, float("nan")), ValueError, r"uavs\[1\]\[2\]"),
        (lambda s: s.update(colour="red"), ValueError, "colour"),
        (lambda s: s["beamforming"].pop(), ValueError, "beamforming"),
        (lambda s: s["uavs"].__setitem__(0, [0.0, 0.0, 200.0]), ValueError, r"uavs\[0\]"),
        (lambda s: s["uavs"].__setitem__(0, object()), TypeError, r"uavs\[0\]"),
    ],
)
def test_bad_state_names_the_key(edit, exc, key):
    s = example("state.json")
    edit(s)
    with pytest.raises(exc, match=key):
        sixdma.channel(s)


def test_bad_beams_state():
    s = example("state.json")  # no p_max_w
    with pytest.raises(ValueError, match="p_max_w"):
        sixdma.beams(s)
    s = example("beams-state.json")
    s["gamma_min_db"] = "high"
    with pytest.raises(TypeError, match="gamma_min_db"):
        sixdma.beams(s)
    with pytest.raises(TypeError, match="state"):
        sixdma.channel("examples/state.json")


def test_bad_controller(tmp_path):
    with pytest.raises(ValueError, match="weights_dir"):
        sixdma.Controller.load(tmp_path / "none")
    with pytest.raises(TypeError, match="weights_dir"):
        sixdma.Controller.load(3)
    sixdma.write_random_weights(tmp_path / "w", 1)
    with pytest.raises(ValueError, match="mode"):
        sixdma.Controller.load(tmp_path / "w", mode="f16")
    (tmp_path / "w" / "beam.blob").write_bytes(b"\0" * 64)
    with pytest.raises(ValueError, match="beam"):
        sixdma.Controller.load(tmp_path / "w")
    ctrl_dir = tmp_path / "fpa"
    sixdma.write_random_weights(ctrl_dir, 1, scheme="fpa")
    ctrl = sixdma.Controller.load(ctrl_dir)
    env = sixdma.parallel_env()
    env.reset()
    with pytest.raises(ValueError, match="scheme"):
        ctrl.step(env)
