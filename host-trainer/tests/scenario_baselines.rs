//! Scenario files, the feasibility report and the non-learning baselines.
use std::process::Command;

use sixdma_core::blob::Scheme;
use sixdma_core::scenario::Scenario;
use sixdma_host::reference::baselines::{Policy, run_episode};
use sixdma_host::scenario::file::{DEFAULT_TOML, ScenarioFile};

#[test]
fn shipped_default_file_is_the_paper_default() {
    let from_file = ScenarioFile::default_file().to_scenario().unwrap();
    let paper = Scenario::paper_default();
    // Same values, up to the f64 → f32 rounding of unit conversions.
    assert_eq!(from_file.slots, paper.slots);
    assert_eq!(from_file.sixdma_period_slots, paper.sixdma_period_slots);
    assert_eq!(from_file.uav_start_m, paper.uav_start_m);
    assert_eq!(from_file.targets_m, paper.targets_m);
    assert_eq!(from_file.rest_pose, paper.rest_pose);
    assert!((from_file.limits.tx_power_w_max - paper.limits.tx_power_w_max).abs() < 1e-9);
    assert!((from_file.limits.sensing_snr_min - paper.limits.sensing_snr_min).abs() < 1e-6);
    assert!((from_file.radio.noise_comm_w - paper.radio.noise_comm_w).abs() < 1e-15);
    assert_eq!(from_file.limits.reach, paper.limits.reach);
}

fn rejects(edit: impl Fn(&str) -> String, needle: &str) {
    let text = edit(DEFAULT_TOML);
    let err = ScenarioFile::parse(&text).and_then(|f| f.to_scenario()).unwrap_err();
    assert!(err.contains(needle), "error {err:?} should name {needle:?}");
}

#[test]
fn bad_scenarios_name_the_key() {
    rejects(|t| t.replace("tx_power_mw_max = 40.0", "tx_power_mw_max = -40.0"), "radio.tx_power_mw_max");
    rejects(|t| t.replace("sixdma_period_slots = 10", "sixdma_period_slots = 61"), "time.sixdma_period_slots");
    rejects(|t| t.replace("speed_mps_max = 8.0", "speed_mps_max = 8.0\nspeed_kmh = 3"), "speed_kmh");
    rejects(|t| t.replace("[4.0, -14.0, 212.0]]", "[4.0, -14.0, 150.0]]"), "targets.positions_m");
    rejects(|t| t.replace("[4.0, -14.0, 212.0]]", "[4.0, -14.0, 212.0], [1.0, 1.0, 230.0]]"), "targets.positions_m");
    rejects(|t| t.replace("wavelength_m = 0.125", "wavelength_m = \"blue\""), "wavelength_m");
    rejects(|t| t.replace("element_pattern = \"isotropic\"", "element_pattern = \"dipole\""), "element_pattern");
}

#[test]
fn scenario_check_reports_feasible_and_binding() {
    let out = Command::new(env!("CARGO_BIN_EXE_sixdma")).args(["scenario", "check", "--json"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["feasible"], true);
    assert_eq!(v["binding"], true);
    assert!(v["mean_snr_db_max"].as_f64().unwrap() > 1.0);
    assert!(v["mean_snr_db_comm_only_min"].as_f64().unwrap() < 1.0);
    assert_eq!(v["targets"].as_array().unwrap().len(), 3);
    // The 6DMA value: the optimiser under each scheme, fpa first and 1 × itself.
    let value = &v["sixdma_value"];
    assert_eq!(value["episodes"], 4);
    let ratios = value["ratio_to_fpa"].as_array().unwrap();
    assert_eq!(ratios.len(), 4);
    assert_eq!(ratios[0][0], "fpa");
    assert!((ratios[0][1].as_f64().unwrap() - 1.0).abs() < 1e-6);
    assert!(ratios.iter().all(|r| r[1].as_f64().unwrap() > 0.5), "{ratios:?}");
    assert!(["rotation", "position", "neither"].contains(&value["gain_from"].as_str().unwrap()));
    // Moving the targets 4x farther makes Γ_min unreachable, and the report says so (the
    // nominal instance alone: the site's target zone would refuse these targets).
    let nominal = DEFAULT_TOML.split("[distribution]").next().unwrap();
    let far = nominal.replace(
        "positions_m = [[12.0, 8.0, 215.0], [-10.0, 12.0, 218.0], [4.0, -14.0, 212.0]]",
        "positions_m = [[48.0, 32.0, 260.0], [-40.0, 48.0, 272.0], [16.0, -56.0, 248.0]]",
    );
    let path = std::env::temp_dir().join(format!("sixdma-far-{}.toml", std::process::id()));
    std::fs::write(&path, far).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_sixdma")).args(["scenario", "check", "--value-episodes", "0"]).arg(&path).output().unwrap();
    std::fs::remove_file(&path).ok();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("INFEASIBLE"), "{text}");
}

#[test]
fn baselines_are_safe_deterministic_and_ordered() {
    let s = Scenario::paper_default();
    let h = run_episode(s, Scheme::Proposed, Policy::Heuristic, 3).unwrap();
    let h2 = run_episode(s, Scheme::Proposed, Policy::Heuristic, 3).unwrap();
    assert_eq!(h.trace_hash, h2.trace_hash, "a seed replays the episode");
    let o = run_episode(s, Scheme::Proposed, Policy::Optimizer, 3).unwrap();
    for r in [&h, &o] {
        assert_eq!(r.hard_violations, 0);
        assert_eq!(r.destination_misses, 0);
        assert!(r.min_sensing_snr_db >= 1.0 - 1e-3, "{r:?}");
    }
    assert!(o.mean_sum_rate_bps_hz > h.mean_sum_rate_bps_hz, "{o:?} vs {h:?}");
    let fpa = run_episode(s, Scheme::Fpa, Policy::Heuristic, 3).unwrap();
    assert_eq!(fpa.hard_violations, 0);
}

/// The second shipped scenario is where the pose pays: at the optimiser the proposed scheme
/// beats the fixed antenna by ≥ 1.3× (issue 13), and Γ_min stays feasible.
#[test]
fn the_sectors_scenario_pays_for_the_6dma() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/sectors.toml")).unwrap();
    let scenario = sixdma_host::scenario::file::ScenarioFile::parse(&text).unwrap().to_scenario().unwrap();
    let report = sixdma_host::scenario::feasibility::check(&scenario).unwrap();
    assert!(report.feasible);
    let v = sixdma_host::evaluate::value::sixdma_value(&scenario, 2, 1_000_000).unwrap();
    let proposed = v.ratio_to_fpa.iter().find(|(n, _)| n == "proposed").unwrap().1;
    assert!(proposed >= 1.3, "proposed/fpa {proposed}");
    assert_eq!(v.gain_from, "rotation");
}

/// The value map: a point that is no valid scenario is empty (NaN), not an error; the others
/// are the optimiser's proposed / fpa.
#[test]
fn the_value_map_skips_invalid_points() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/sectors.toml")).unwrap();
    let file = sixdma_host::scenario::file::ScenarioFile::parse(&text).unwrap();
    // Tilted 40° west, the east missions are behind the surface.
    let points = sixdma_host::evaluate::value::value_map(&file, &[-40.0, 0.0], &[1.0], 1, 1_000_000).unwrap();
    assert_eq!(points.len(), 2);
    assert!(points[0].value.is_nan());
    assert!(points[1].value >= 1.3, "{:?}", points[1]);
    assert!((points[1].value - points[1].proposed_bps_hz / points[1].fpa_bps_hz).abs() < 1e-6);
}

/// Where full sensing misses Γ_min (10 mW on the nominal instance), the heuristic's beams are
/// one stream along the sensing direction: the full blend's sensing SNR at a higher sum rate.
#[test]
fn the_heuristic_serves_one_uav_when_gamma_min_is_out_of_reach() {
    use sixdma_host::reference::baselines::heuristic_beams;
    use sixdma_host::scenario::feasibility::scenario_geometry;
    use sixdma_host::slot::state::evaluate;
    let mut s = Scenario::paper_default();
    s.limits.tx_power_w_max = 0.010;
    let geo = scenario_geometry(&s, &s.rest_pose, &s.uav_start_m).unwrap();
    let w = heuristic_beams(&geo, s.limits.tx_power_w_max, s.limits.sensing_snr_min).unwrap();
    let n = geo.antennas();
    let served = w.chunks_exact(n).filter(|b| b.iter().any(|c| c.norm_sqr() > 0.0)).count();
    assert_eq!(served, 1, "one stream");
    let r = evaluate(&geo, &w).unwrap();
    let snr = r.sensing_snr.iter().sum::<f32>() / r.sensing_snr.len() as f32;
    assert!(snr < s.limits.sensing_snr_min, "the point must be out of reach to test this");
    // The full blend at the same power: every MRT beam turned onto the sensing direction.
    let mut blend = w.clone();
    let u = sixdma_host::slot::beams::sensing_direction(&geo);
    let mrt = sixdma_host::scenario::feasibility::mrt(&geo, s.limits.tx_power_w_max);
    for (b, m) in blend.chunks_exact_mut(n).zip(mrt.chunks_exact(n)) {
        let norm = m.iter().map(|c| c.norm_sqr()).sum::<f32>().sqrt();
        for (x, d) in b.iter_mut().zip(u.iter()) {
            *x = sixdma_core::C32::new(d.re as f32, d.im as f32) * norm;
        }
    }
    let rb = evaluate(&geo, &blend).unwrap();
    let snr_blend = rb.sensing_snr.iter().sum::<f32>() / rb.sensing_snr.len() as f32;
    assert!((snr - snr_blend).abs() <= 1e-3 * snr_blend, "sensing {snr_blend} → {snr}");
    assert!(r.sum_rate_bps_hz > rb.sum_rate_bps_hz, "rate {} → {}", rb.sum_rate_bps_hz, r.sum_rate_bps_hz);
}
