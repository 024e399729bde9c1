"""The PettingZoo and Gymnasium API checks, spaces and infos."""

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test, parallel_seed_test

import sixdma
from sixdma import _core

SCHEMES = ["proposed", "td3", "rotation-only", "circular-only", "fpa"]


def test_parallel_api():
    parallel_api_test(sixdma.parallel_env(), num_cycles=200)


def test_parallel_seed():
    parallel_seed_test(lambda: sixdma.parallel_env(seed=3))


def test_gymnasium_check_env():
    check_env(sixdma.gym_env(), skip_render_check=True)


def test_agents_and_spaces():
    env = sixdma.parallel_env()
    assert env.possible_agents == ["uav_0", "uav_1", "uav_2", "uav_3", "beam", "sixdma"]
    widths = {"uav_0": (10, 4), "beam": (56, 32), "sixdma": (15, 6)}
    for agent, (obs_w, act_w) in widths.items():
        assert env.observation_space(agent).shape == (obs_w,)
        a = env.action_space(agent)
        assert a.shape == (act_w,) and a.dtype == np.float32
        assert (a.low == -1).all() and (a.high == 1).all()
    g = sixdma.gym_env()
    assert g.observation_space.shape == (_core.OBS_TOTAL,) == (111,)
    assert g.action_space.shape == (_core.ACT_TOTAL,) == (54,)
    # The positional bounds are exact: the flight area (x, y: ±250 m, z: 220–300 m) centred on
    # (0, 0, 260) and divided by 250; p_BS and the end points are constants; t ∈ [0, 1].
    uav = env.observation_space("uav_0")
    np.testing.assert_array_equal(uav.low[:3], np.float32([-1, -1, -40 / 250]))
    np.testing.assert_array_equal(uav.high[:3], np.float32([1, 1, 40 / 250]))
    np.testing.assert_array_equal(uav.low[3:6], uav.high[3:6])
    assert uav.low[9] == 0 and uav.high[9] == 1


@pytest.mark.parametrize("scheme", SCHEMES)
def test_observations_stay_in_bounds(scheme):
    env = sixdma.gym_env(scheme=scheme, seed=11)
    rng = np.random.default_rng(0)
    for _ in range(3):
        obs, _ = env.reset()
        assert env.observation_space.contains(obs)
        done = False
        while not done:
            obs, r, done, trunc, info = env.step(rng.uniform(-1, 1, 54).astype(np.float32))
            assert env.observation_space.contains(obs), np.flatnonzero(
                (obs < env.observation_space.low) | (obs > env.observation_space.high)
            )
            assert info["hard_violations"] == 0 and not trunc


def test_infos_and_sixdma_period():
    env = sixdma.parallel_env()
    obs, infos = env.reset(seed=5)
    assert infos["sixdma"]["sixdma_due"] and env.sixdma_due
    period, paid, acted = env.sixdma_period_slots, [], []
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}
        obs, rewards, term, trunc, infos = env.step(actions)
        info = infos["beam"]
        for key in ("sum_rate_bps_hz", "sensing_snr_mean", "violations", "hard_violations", "shield_interventions"):
            assert key in info
        assert set(sixdma.violations_by_name(info)) == set(_core.CONSTRAINT_NAMES)
        assert list(rewards.values()) == info["rewards"].tolist()
        if info["sixdma_acted"]:
            acted.append(info["slot"])
        if info["sixdma_reward_paid"]:
            paid.append(info["slot"])
        else:
            assert rewards["sixdma"] == 0.0
    slots = env.slots
    assert acted == list(range(0, slots, period))
    assert paid == [k for k in range(slots) if (k + 1) % period == 0 or k + 1 == slots]
    assert term["sixdma"] and not trunc["sixdma"] and env.agents == []
    assert "trace_hash" in infos["sixdma"] and infos["sixdma"]["episode"]["slots"] == slots


def test_sixdma_action_is_read_only_when_due():
    """A different 6DMA action on a slot where it is not due changes nothing."""
    def run(off_due_value):
        env = sixdma.parallel_env(seed=2)
        env.reset()
        while env.agents:
            due = env.sixdma_due
            actions = {a: np.full(env.action_space(a).shape, 0.3, np.float32) for a in env.agents}
            if not due:
                actions["sixdma"] = np.full(6, off_due_value, np.float32)
            env.step(actions)
        return env.trace_hash

    assert run(-1.0) == run(1.0)
    env = sixdma.parallel_env()
    env.reset()
    env.step({a: env.action_space(a).sample() for a in env.agents})
    # Not due at slot 1: the 6DMA action may be left out.
    env.step({a: env.action_space(a).sample() for a in env.agents if a != "sixdma"})


@pytest.mark.parametrize("reward", ["sum", "beam", "sum_rate"])
def test_gym_reward_kinds(reward):
    env = sixdma.gym_env(reward=reward)
    env.reset(seed=1)
    obs, r, *_, info = env.step(np.zeros(54, np.float32) + 0.2)
    expected = {
        "sum": sum(info["rewards"].tolist()),
        "beam": info["rewards"][4],
        "sum_rate": info["sum_rate_bps_hz"],
    }[reward]
    assert r == expected


def test_vector_env_matches_single_envs():
    n = 3
    venv = sixdma.vector_env(num_envs=n, seed=100)
    obs, info = venv.reset()
    assert obs.shape == (n, 111) and list(info["seed"]) == [100, 101, 102]
    singles = [sixdma.gym_env(seed=100 + i) for i in range(n)]
    single_obs = [e.reset()[0] for e in singles]
    np.testing.assert_array_equal(obs, np.stack(single_obs))
    rng = np.random.default_rng(1)
    slots = singles[0].slots
    for k in range(slots):
        a = rng.uniform(-1, 1, (n, 54)).astype(np.float32)
        obs, rew, term, trunc, infos = venv.step(a)
        for i, e in enumerate(singles):
            o, r, d, _, _ = e.step(a[i])
            np.testing.assert_array_equal(obs[i], o)
            assert rew[i] == r and term[i] == d
    assert term.all()
    assert venv.trace_hashes() == [e.trace_hash for e in singles]
    # Next-step autoreset: the following step resets with seeds 103, 104, 105.
    obs, rew, term, trunc, infos = venv.step(np.zeros((n, 54), np.float32))
    assert (rew == 0).all() and not term.any()
    np.testing.assert_array_equal(obs[0], sixdma.gym_env(seed=103).reset()[0])


def test_every_scheme_and_the_paper_scenario():
    for scheme in SCHEMES + ["rotation_only"]:
        env = sixdma.parallel_env(scheme=scheme)
        env.reset()
        env.step({a: env.action_space(a).sample() for a in env.agents})
    env = sixdma.gym_env(scenario="paper")
    env.reset()
    assert env.slots == 60


def test_site_draws_pass_the_api_checks():
    parallel_api_test(sixdma.parallel_env(draws=True), num_cycles=120)
    check_env(sixdma.gym_env(draws=True), skip_render_check=True)


def test_site_draws_replay_by_seed_and_are_the_cli_instances():
    import os
    import subprocess
    import tomllib

    env = sixdma.parallel_env(draws=True)
    env.reset(seed=5)
    a = env.plant_state()
    env.reset(seed=6)
    b = env.plant_state()
    env.reset(seed=5)
    assert env.plant_state() == a
    assert a["targets_m"] != b["targets_m"] and a["uav_end_m"] != b["uav_end_m"]
    # Without draws the shipped default plays its nominal instance.
    fixed = sixdma.parallel_env()
    fixed.reset(seed=5)
    assert np.allclose(fixed.plant_state()["targets_m"], [[12.0, 8.0, 215.0], [-10.0, 12.0, 218.0], [4.0, -14.0, 212.0]])
    # The vector environment's sub-environments play their own seeds' draws.
    vec = sixdma.vector_env(num_envs=2, seed=5, draws=True)
    vec.reset()
    exe = os.environ.get("SIXDMA_BIN")
    if exe:
        text = subprocess.run([exe, "scenario", "draw", "--seed", "5"], check=True, capture_output=True, text=True).stdout
        inst = tomllib.loads(text)
        assert np.allclose(a["targets_m"], inst["targets"]["positions_m"], rtol=0, atol=1e-4)
        assert np.allclose(a["uav_end_m"], inst["uav"]["end_m"], rtol=0, atol=1e-4)


def test_draws_need_a_site():
    with pytest.raises(ValueError, match="distribution"):
        sixdma.parallel_env(scenario="paper", draws=True)
    with pytest.raises(TypeError, match="draws"):
        sixdma.gym_env(draws="yes")
    # A site given as a dict is validated like a TOML file: the key is named.
    import tomllib

    site = tomllib.loads(_core.DEFAULT_SCENARIO_TOML)
    site["distribution"]["missions"]["length_m"] = [450.0, 250.0]
    with pytest.raises(ValueError, match="distribution.missions.length_m"):
        sixdma.parallel_env(scenario=site)


def test_traffic_agents_join_and_leave_within_the_parallel_api():
    # scenarios/traffic.toml (issue 23): uav_0 throughout, uav_1 joins at slot 5, uav_2 is in
    # the system in slots 10–49, uav_3 in 15–54.
    import warnings

    from conftest import ROOT

    traffic = ROOT / "scenarios" / "traffic.toml"
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message=".*(Live agent|dead last turn|revived).*")
        parallel_api_test(sixdma.parallel_env(scenario=traffic), num_cycles=200)
        # And where a UAV also leaves once it arrives (released on arrival).
        parallel_api_test(sixdma.parallel_env(scenario=ROOT / "scenarios" / "delivery.toml"), num_cycles=200)
    env = sixdma.parallel_env(scenario=traffic)
    obs, infos = env.reset(seed=4)
    assert env.agents == ["uav_0", "beam", "sixdma"] and set(obs) == set(env.agents)
    joined, left = {}, {}
    while env.agents:
        slot = env.slot
        before = list(env.agents)
        actions = {a: env.action_space(a).sample() for a in before}
        obs, rewards, terminated, truncated, infos = env.step(actions)
        for a in env.agents:
            if a not in before:
                joined[a] = slot + 1
                assert rewards[a] == 0.0 and not terminated[a] and a in obs
        for a in before:
            if terminated[a] and env.agents:
                left[a] = slot + 1
    assert joined == {"uav_1": 5, "uav_2": 10, "uav_3": 15}
    assert left == {"uav_2": 50, "uav_3": 55}
    metrics = env.episode_metrics()
    assert (metrics["destination_misses"], metrics["hard_violations"]) == (0, 0), metrics


def test_a_uav_released_on_arrival_leaves_the_agents_after_it_arrives():
    # scenarios/delivery.toml: the traffic windows, and every UAV is released when it arrives.
    # uav_0 flies straight home (o_m = p_m, p_BS, p_end, t in units of the area's 250 m
    # half-extent; 40 m a slot at v_max) and leaves `agents` the slot after it arrives; the
    # others hover until the destination rule flies them home.
    from conftest import ROOT

    env = sixdma.parallel_env(scenario=ROOT / "scenarios" / "delivery.toml")
    obs, _ = env.reset(seed=4)
    left = None
    while env.agents:
        before = list(env.agents)
        actions = {a: np.zeros(env.action_space(a).shape, np.float32) for a in before}
        for a in before:
            if a.startswith("uav_"):
                actions[a][3] = -1.0
        if "uav_0" in before:
            to_end_m = (obs["uav_0"][6:9] - obs["uav_0"][0:3]) * 250.0
            actions["uav_0"][:3] = to_end_m / max(float(np.linalg.norm(to_end_m)), 1e-6)
            actions["uav_0"][3] = 2.0 * min(1.0, float(np.linalg.norm(to_end_m)) / 40.0) - 1.0
        slot = env.slot
        obs, rewards, terminated, truncated, infos = env.step(actions)
        if "uav_0" in before and "uav_0" not in env.agents and left is None:
            left = slot + 1
            assert terminated["uav_0"]
    # 400 m at 40 m a slot: home in about ten slots, gone from the next; without the release
    # it would stay to the end (slot 60).
    assert left is not None and left <= 12, left
    metrics = env.episode_metrics()
    assert (metrics["destination_misses"], metrics["hard_violations"]) == (0, 0), metrics
