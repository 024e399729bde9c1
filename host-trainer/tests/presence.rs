//! UAVs that join and leave, on the host (issue 23): the traffic file, the windows' errors,
//! the optimiser and the bound on the active set, and the training draws.
use std::process::Command;

use sixdma_core::blob::Scheme;
use sixdma_core::presence::ActiveUavs;
use sixdma_core::scenario::{Scenario, UAVS};
use sixdma_host::reference::baselines::{Policy, run_episode};
use sixdma_host::scenario::file::{DEFAULT_TOML, ScenarioFile};

fn shipped(name: &str) -> Scenario {
    let text = std::fs::read_to_string(format!("{}/../scenarios/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap();
    ScenarioFile::parse(&text).unwrap().to_scenario().unwrap()
}

fn traffic_file() -> Scenario {
    shipped("traffic.toml")
}

#[test]
fn the_delivery_file_is_the_traffic_file_with_every_uav_released_on_arrival() {
    let delivery = shipped("delivery.toml");
    assert_eq!(delivery.uav_released_on_arrival, (1 << UAVS) - 1);
    assert_eq!(Scenario { uav_released_on_arrival: 0, ..delivery }, traffic_file());
    // A list of the wrong length is refused, naming the key.
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/delivery.toml")).unwrap();
    let bad = text.replace("released_on_arrival = [true, true, true, true]", "released_on_arrival = [true, true]");
    assert_ne!(bad, text);
    let err = ScenarioFile::parse(&bad).and_then(|f| f.to_scenario()).unwrap_err();
    assert!(err.contains("uav.released_on_arrival"), "{err}");
}

#[test]
fn the_traffic_file_is_the_default_with_the_traffic_windows() {
    let traffic = traffic_file();
    let default = ScenarioFile::default_file().to_scenario().unwrap();
    assert_eq!(traffic.uav_window_slots, default.traffic_windows());
    assert_eq!(Scenario { uav_window_slots: default.uav_window_slots, ..traffic }, default);
    let counts: Vec<usize> = (0..traffic.slots).map(|k| traffic.active_at(k).count()).collect();
    for k in 1..=UAVS {
        assert!(counts.contains(&k), "{k} UAVs at some slot: {counts:?}");
    }
}

#[test]
fn a_window_too_short_for_its_mission_is_refused_naming_the_uav() {
    let text = DEFAULT_TOML.replace("start_jitter_m = 10.0 ", "window_slots = [[0, 60], [0, 60], [0, 8], [0, 60]]\nstart_jitter_m = 10.0 ");
    assert_ne!(text, DEFAULT_TOML);
    let err = ScenarioFile::parse(&text).and_then(|f| f.to_scenario()).unwrap_err();
    assert!(err.contains("uav.window_slots") && err.contains("UAV 2"), "{err}");
    let dir = std::env::temp_dir().join(format!("sixdma-presence-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("short.toml");
    std::fs::write(&file, &text).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_sixdma")).args(["scenario", "check", "--value-episodes", "0"]).arg(&file).output().unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("UAV 2"));
    // --active-uavs beyond M is a usage error.
    let out =
        Command::new(env!("CARGO_BIN_EXE_sixdma")).args(["eval"]).arg(dir.join("no-run")).args(["--active-uavs", "5"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_optimiser_serves_the_active_set_under_its_bound() {
    let s = Scenario::paper_default();
    for (scenario, name) in [
        (s.with_active_uavs(1), "K=1"),
        (s.with_active_uavs(3), "K=3"),
        (traffic_file(), "traffic"),
        (shipped("delivery.toml"), "delivery"),
    ] {
        let opt = run_episode(scenario, Scheme::Proposed, Policy::Optimizer, 1_000_000).unwrap();
        assert_eq!((opt.hard_violations, opt.destination_misses, opt.sensing_shortfall_slots), (0, 0, 0), "{name}: {opt:?}");
        let bound = sixdma_host::reference::bound::episode_bound(&scenario, Scheme::Proposed, 1_000_000).unwrap();
        assert!(
            opt.mean_sum_rate_bps_hz <= bound.upper_bound_sum_rate_bps_hz,
            "{name}: optimiser {} above its bound {}",
            opt.mean_sum_rate_bps_hz,
            bound.upper_bound_sum_rate_bps_hz
        );
        assert!(opt.mean_sum_rate_bps_hz > 0.8 * bound.upper_bound_sum_rate_bps_hz, "{name}: {opt:?} {bound:?}");
    }
    // Nobody to serve: no rate, the sensing beam alone meets Γ_min.
    let none = run_episode(s.with_active_uavs(0), Scheme::Proposed, Policy::Optimizer, 1_000_000).unwrap();
    assert_eq!((none.mean_sum_rate_bps_hz, none.sensing_shortfall_slots, none.hard_violations), (0.0, 0, 0));
}

#[test]
fn training_draws_cover_every_count_and_are_seeded() {
    let s = Scenario::paper_default();
    let mut seen = [false; UAVS + 1];
    let mut windowed = 0;
    for seed in 0..200u64 {
        let d = sixdma_host::reference::presence::draw_windows(&s, seed);
        assert_eq!(d, sixdma_host::reference::presence::draw_windows(&s, seed), "seeded");
        d.validate().unwrap();
        let counts: Vec<usize> = (0..s.slots).map(|k| d.active_at(k).count()).collect();
        counts.iter().for_each(|&c| seen[c] = true);
        if d.active_at(0) != d.active_at(s.slots / 2) {
            windowed += 1;
        }
    }
    assert_eq!(seen[1..], [true; UAVS], "every count from 1 to M");
    assert!(windowed > 50, "{windowed} of 200 draws with joins or leaves");
    // A scenario that has its own windows keeps them.
    let t = traffic_file();
    assert_eq!(sixdma_host::reference::presence::draw_windows(&t, 3), t);
    assert_eq!(ActiveUavs::first(UAVS), ActiveUavs::ALL);
}
