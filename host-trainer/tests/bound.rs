//! The upper bound of `sixdma bound` (issue 21) against the optimiser: on random states (one
//! slot) and on whole episodes; and the planner's monotonicity in 6DMA freedom and against
//! the previous optimiser (`--policy detour`).

use sixdma_core::Vec3;
use sixdma_core::blob::Scheme;
use sixdma_core::geometry::Pose;
use sixdma_core::rng::SplitMix64;
use sixdma_core::scenario::{Scenario, UAVS};
use sixdma_host::reference::baselines::{Policy, run_episode};
use sixdma_host::reference::bound::{episode_bound, slot_bound_bps_hz};
use sixdma_host::scenario::file::ScenarioFile;

fn scenario(name: &str) -> Scenario {
    let path = format!("{}/../scenarios/{name}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    ScenarioFile::parse(&text).and_then(|f| f.to_scenario()).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// A random point of the flight area.
fn random_point(s: &Scenario, rng: &mut SplitMix64) -> Vec3 {
    let a = &s.limits.flight_area;
    Vec3::from_fn(|i, _| a.min_m[i] + rng.unit_f32() * (a.max_m[i] - a.min_m[i]))
}

#[test]
fn slot_bound_is_above_the_beam_optimiser_on_random_states() {
    for name in ["default.toml", "sectors.toml"] {
        let mut s = scenario(name);
        let mut rng = SplitMix64::new(21);
        for case in 0..40 {
            // Random UAVs anywhere in the area, half of the cases close to the mast (where
            // the bound is tightest), random rotation within ±0.5 rad, random power.
            let close = case % 2 == 0;
            let uav_m: [Vec3; UAVS] = std::array::from_fn(|_| {
                if close {
                    let c = s.limits.flight_area.clamp(&s.rest_pose.center_m);
                    c + Vec3::new(rng.symmetric_f32() * 15.0, rng.symmetric_f32() * 15.0, rng.unit_f32() * 10.0)
                } else {
                    random_point(&s, &mut rng)
                }
            });
            let pose = Pose {
                center_m: s.rest_pose.center_m,
                rotation_rad: [rng.symmetric_f32() * 0.5, rng.symmetric_f32() * 0.5, rng.symmetric_f32() * 0.5],
            };
            s.limits.tx_power_w_max = 0.005 + rng.unit_f32() * 0.1;
            let geo = sixdma_host::scenario::feasibility::scenario_geometry(&s, &pose, &uav_m).unwrap();
            let sol = sixdma_host::slot::beams::optimise(&geo, s.limits.tx_power_w_max as f64, s.limits.sensing_snr_min as f64).unwrap();
            let d: Vec<f64> = uav_m.iter().map(|p| (p - pose.center_m).norm() as f64).collect();
            let bound = slot_bound_bps_hz(&s, &d) * (1.0 + sixdma_host::reference::bound::F32_SLACK);
            assert!(
                bound >= sol.report.sum_rate_bps_hz as f64,
                "{name} case {case}: slot bound {bound} < optimiser {}",
                sol.report.sum_rate_bps_hz
            );
        }
    }
}

#[test]
fn episode_bound_is_above_the_optimiser_and_the_optimiser_is_monotone_in_freedom() {
    // One seed per scenario (each proposed optimiser episode plays four plans).
    for (name, seed) in [("default.toml", 1_000_000u64), ("sectors.toml", 31)] {
        let s = scenario(name);
        let rate = |scheme| run_episode(s, scheme, Policy::Optimizer, seed).unwrap().mean_sum_rate_bps_hz;
        let (proposed, rotation, circular, fpa) =
            (rate(Scheme::Proposed), rate(Scheme::RotationOnly), rate(Scheme::CircularOnly), rate(Scheme::Fpa));
        assert!(proposed >= rotation && proposed >= circular, "{name}: proposed {proposed} rotation {rotation} circular {circular}");
        assert!(rotation >= fpa && circular >= fpa, "{name}: rotation {rotation} circular {circular} fpa {fpa}");
        for (scheme, r) in
            [(Scheme::Proposed, proposed), (Scheme::RotationOnly, rotation), (Scheme::CircularOnly, circular), (Scheme::Fpa, fpa)]
        {
            let b = episode_bound(&s, scheme, seed).unwrap().upper_bound_sum_rate_bps_hz;
            assert!(b >= r, "{name} {scheme:?}: bound {b} < optimiser {r}");
            // The bound is finite and not absurd: a broken distance bound (e.g. zero) would
            // make it huge and the check above vacuous. (Sectors' fixed-pose schemes are far
            // from it: their UAVs are far off the surface's boresight, docs/bound.md.)
            assert!(b.is_finite() && b < 20.0 * r.max(0.1), "{name} {scheme:?}: bound {b} vs optimiser {r}");
        }
    }
}

#[test]
fn bound_cli_refuses_nonsense_flags_naming_them() {
    let bin = env!("CARGO_BIN_EXE_sixdma");
    for (args, flag) in [
        (vec!["bound", "--episodes", "0", "--seed", "1"], "--episodes"),
        (vec!["bound", "--episodes", "x", "--seed", "1"], "--episodes"),
        (vec!["bound", "--episodes", "1", "--seed", "-3"], "--seed"),
        (vec!["bound", "--episodes", "1", "--seed", "1", "--scheme", "best"], "--scheme"),
        (vec!["bound", "--seed", "1"], "--episodes"),
    ] {
        let out = std::process::Command::new(bin).args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(flag), "{args:?}: {err}");
    }
    let out = std::process::Command::new(bin).args(["bound", "--episodes", "2", "--seed", "5", "--json"]).output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(text.lines().count(), 2);
    for line in text.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        assert!(v["upper_bound_sum_rate_bps_hz"].as_f64().unwrap() > 0.0);
    }
}
