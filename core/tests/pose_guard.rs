//! The site controller's pose sensing guard (`slot::guard_pose_sensing`, issue 22): a 6DMA
//! command whose pose cannot reach Γ_min plus the margin at P_max holds the current pose, unless
//! the current one is known to reach less; holding never leaves a point behind the surface.
#![cfg(feature = "uav-stations")]
mod common;

use common::{blob_set, load};
use sixdma_core::C32;
use sixdma_core::blob::Scheme;
use sixdma_core::controller::{ControllerState, NoHooks};
use sixdma_core::env::Env;
use sixdma_core::geometry::{Pose, Vec3};
use sixdma_core::rng::SplitMix64;
use sixdma_core::scenario::*;
use sixdma_core::shield::{ShieldReport, largest_eigenvalue_3, sensing_capability, sensing_only_beams};
use sixdma_core::sim::run_slot;
use sixdma_core::slot::{POSE_SENSING_MARGIN_DB, SixDmaCommand, guard_pose_sensing, pose_sensing_capability};

fn c(re: f32, im: f32) -> C32 {
    C32::new(re, im)
}

/// λ_max of a Hermitian matrix by 2 000 power-iteration steps in f64.
fn power_iteration(a: &[[C32; 3]; 3]) -> f64 {
    let mut v = [(1.0f64, 0.3f64), (0.2, -0.5), (0.7, 0.1)];
    let mut lambda = 0.0;
    for _ in 0..2000 {
        let mut w = [(0.0f64, 0.0f64); 3];
        for (r, wr) in w.iter_mut().enumerate() {
            for (k, vk) in v.iter().enumerate() {
                let (ar, ai) = (a[r][k].re as f64, a[r][k].im as f64);
                wr.0 += ar * vk.0 - ai * vk.1;
                wr.1 += ar * vk.1 + ai * vk.0;
            }
        }
        let n = w.iter().map(|x| x.0 * x.0 + x.1 * x.1).sum::<f64>().sqrt();
        let vn = v.iter().map(|x| x.0 * x.0 + x.1 * x.1).sum::<f64>().sqrt();
        lambda = n / vn;
        v = w.map(|x| (x.0 / n, x.1 / n));
    }
    lambda
}

#[test]
fn the_closed_form_eigenvalue_is_the_largest_one() {
    let z = c(0.0, 0.0);
    // Diagonal: the largest entry.
    let d = [[c(3.0, 0.0), z, z], [z, c(1.0, 0.0), z], [z, z, c(2.0, 0.0)]];
    assert!((largest_eigenvalue_3(&d) - 3.0).abs() < 1e-5);
    // A multiple of the identity.
    let i = [[c(2.0, 0.0), z, z], [z, c(2.0, 0.0), z], [z, z, c(2.0, 0.0)]];
    assert_eq!(largest_eigenvalue_3(&i), 2.0);
    // Random Gram matrices H·Hᴴ (3 rows of 4): against a long power iteration.
    let mut rng = SplitMix64::new(5);
    for _ in 0..200 {
        let h: [[C32; 4]; 3] = core::array::from_fn(|_| core::array::from_fn(|_| c(rng.symmetric_f32(), rng.symmetric_f32())));
        let g: [[C32; 3]; 3] = core::array::from_fn(|i| core::array::from_fn(|k| (0..4).fold(z, |acc, n| acc + h[i][n] * h[k][n].conj())));
        let want = power_iteration(&g);
        let got = largest_eigenvalue_3(&g) as f64;
        assert!((got - want).abs() <= 1e-4 * want, "{got} vs {want}");
    }
}

#[test]
fn the_capability_is_the_sensing_snr_no_beams_exceed() {
    let s = Scenario::paper_default();
    let mut env = Env::new(s, Scheme::Proposed).unwrap();
    env.reset(1);
    let (_, ht) = env.channels();
    let p = s.limits.tx_power_w_max;
    let noise = s.radio.noise_sense_w;
    let cap = sensing_capability(&ht, p, noise);
    let snr = |beams: &[[C32; ANTENNAS]; UAVS]| {
        ht.iter().map(|h| beams.iter().map(|w| sixdma_core::channel::amplitude(h, w).norm_sqr()).sum::<f32>() / noise).sum::<f32>()
            / TARGETS as f32
    };
    // All power along the sensing direction reaches it.
    let best: [[C32; ANTENNAS]; UAVS] = sensing_only_beams(&ht, p);
    assert!((snr(&best) - cap).abs() <= 1e-3 * cap, "{} vs {cap}", snr(&best));
    // No beams of the same power exceed it.
    let mut rng = SplitMix64::new(9);
    for _ in 0..500 {
        let mut w: [[C32; ANTENNAS]; UAVS] =
            core::array::from_fn(|_| core::array::from_fn(|_| c(rng.symmetric_f32(), rng.symmetric_f32())));
        let total: f32 = w.iter().flatten().map(|x| x.norm_sqr()).sum();
        w.iter_mut().flatten().for_each(|x| *x *= (p / total).sqrt());
        assert!(snr(&w) <= cap * (1.0 + 1e-4), "{} > {cap}", snr(&w));
    }
    // Nothing to sense: infinite; nonsense power: 0.
    let none: [[C32; ANTENNAS]; 0] = [];
    assert_eq!(sensing_capability(&none, p, noise), f32::INFINITY);
    assert_eq!(sensing_capability(&ht, f32::NAN, noise), 0.0);
}

/// Of the rest pose and poses rotated by up to the step limit, the ones of least and most
/// sensing capability, with the rest pose's.
fn extreme_poses(s: &Scenario) -> (Pose, Pose) {
    let step = s.limits.rotation.step_rad_max;
    let mut poses = vec![s.rest_pose];
    for a in [-1.0f32, 1.0] {
        for b in [-1.0f32, 0.0, 1.0] {
            for g in [-1.0f32, 0.0, 1.0] {
                let rotation_rad = [
                    s.rest_pose.rotation_rad[0] + a * step,
                    s.rest_pose.rotation_rad[1] + b * step,
                    s.rest_pose.rotation_rad[2] + g * step,
                ];
                poses.push(Pose { rotation_rad, ..s.rest_pose });
            }
        }
    }
    let cap = |p: &Pose| pose_sensing_capability(s, p);
    let low = *poses.iter().min_by(|x, y| cap(x).total_cmp(&cap(y))).unwrap();
    let high = *poses.iter().max_by(|x, y| cap(x).total_cmp(&cap(y))).unwrap();
    (low, high)
}

/// The paper's scenario with Γ_min set so that the floor (Γ_min plus the margin) lies half-way
/// (geometrically) between the capabilities of `low` and `high`.
fn with_floor_between(s: &Scenario, low: &Pose, high: &Pose) -> Scenario {
    let (a, b) = (pose_sensing_capability(s, low), pose_sensing_capability(s, high));
    let floor = (a * b).sqrt();
    let margin = 10f32.powf(0.1 * POSE_SENSING_MARGIN_DB);
    let limits = sixdma_core::constraints::Limits { sensing_snr_min: floor / margin, ..s.limits };
    Scenario { limits, ..*s }
}

#[test]
fn a_pose_that_cannot_reach_the_floor_is_refused_unless_the_current_reaches_less() {
    let s0 = Scenario::paper_default();
    let (low, high) = extreme_poses(&s0);
    assert!(pose_sensing_capability(&s0, &low) < 0.9 * pose_sensing_capability(&s0, &high), "the poses must differ to test anything");
    let s = with_floor_between(&s0, &low, &high);
    // UAVs above the mast, in front of every pose tried.
    let uav_m = s.hover_layout_m.expect("the shipped site has a layout").map(|p| Vec3::from(p) + Vec3::new(0.0, 0.0, 30.0));
    let cmd = |pose: Pose| SixDmaCommand { pose, blocking_proposed: false, shield: ShieldReport::default(), hold: false };
    let (cap_low, cap_high) = (pose_sensing_capability(&s, &low), pose_sensing_capability(&s, &high));
    // From the better pose to the worse one: held and flagged, known or not.
    for known in [None, Some(cap_high)] {
        let (out, cap) = guard_pose_sensing(&s, &high, known, &uav_m, &[], cmd(low));
        assert_eq!((out.pose, cap), (high, Some(cap_high)), "known {known:?}");
        assert!(out.shield.has(ShieldReport::SENSING_GUARDED));
    }
    // A current pose known to reach even less: the command stands (flagged: it fell short).
    let (out, cap) = guard_pose_sensing(&s, &high, Some(0.5 * cap_low), &uav_m, &[], cmd(low));
    assert_eq!((out.pose, cap), (low, Some(cap_low)));
    assert!(out.shield.has(ShieldReport::SENSING_GUARDED));
    // A pose above the floor passes untouched, with its capability.
    let (out, cap) = guard_pose_sensing(&s, &low, None, &uav_m, &[], cmd(high));
    assert_eq!(out, cmd(high));
    assert_eq!(cap, Some(cap_high));
    // A current pose that cannot meet Γ_min either: holding it buys no slot of sensing, so the
    // command stands (flagged).
    let out_of_reach = Scenario { limits: sixdma_core::constraints::Limits { sensing_snr_min: 2.0 * cap_high, ..s.limits }, ..s };
    let (out, cap) = guard_pose_sensing(&out_of_reach, &high, None, &uav_m, &[], cmd(low));
    assert_eq!((out.pose, cap), (low, Some(cap_low)));
    assert!(out.shield.has(ShieldReport::SENSING_GUARDED));
    // A point behind the current pose's plane: holding it would block, so the command stands.
    let behind = Vec3::from(s.rest_pose.center_m) - sixdma_core::geometry::normal_of(high.rotation_rad) * 1.0;
    let (out, _) = guard_pose_sensing(&s, &high, None, &uav_m, &[behind], cmd(low));
    assert_eq!(out.pose, low);
}

/// The poses a site controller with random layout-4 blobs commands in each of `seeds`' episodes
/// (every 6DMA decision's pose, in order, with its report and the UAV positions it decided
/// on), and the records' hard violations.
fn decided_poses(s: &Scenario, seeds: core::ops::Range<u64>) -> Vec<Vec<(Pose, ShieldReport, [Vec3; UAVS])>> {
    let (uav, beam, six) = blob_set(UavLayout::Station);
    let ctrl = load(&uav, &beam, &six).unwrap();
    seeds
        .map(|seed| {
            let mut env = Env::new(*s, Scheme::Proposed).unwrap();
            env.reset(seed);
            let mut state = ControllerState::at_rest(s);
            let mut poses = Vec::new();
            while !env.done() {
                let rec = run_slot(&ctrl, &mut state, &mut env, &mut NoHooks).unwrap();
                assert_eq!(rec.hard_violations(), 0, "seed {seed} slot {}", rec.slot);
                if let Some(d) = &rec.sixdma {
                    poses.push((d.command.pose, d.command.shield, rec.positions_m));
                }
            }
            poses
        })
        .collect()
}

#[test]
fn a_site_controller_never_moves_to_a_pose_short_of_the_floor_it_could_hold() {
    // Where random layout-4 blobs take the surface with the guard idle (a floor no pose misses)...
    let s0 = Scenario::paper_default();
    let margin = 10f32.powf(0.1 * POSE_SENSING_MARGIN_DB);
    let idle = Scenario { limits: sixdma_core::constraints::Limits { sensing_snr_min: 1e-9, ..s0.limits }, ..s0 };
    let free = decided_poses(&idle, 0..4);
    let mut caps: Vec<f32> = free.iter().flatten().map(|(p, _, _)| pose_sensing_capability(&s0, p)).collect();
    caps.sort_by(f32::total_cmp);
    // ... then with the floor at the median of those poses' capabilities.
    let floor = caps[caps.len() / 2];
    let s = Scenario { limits: sixdma_core::constraints::Limits { sensing_snr_min: floor / margin, ..s0.limits }, ..s0 };
    let (mut held, mut moved) = (0, 0);
    for (seed, episode) in decided_poses(&s, 0..4).iter().enumerate() {
        let mut pose = s.rest_pose;
        for (new, report, uav_m) in episode {
            if *new != pose {
                moved += 1;
                let cap = pose_sensing_capability(&s, new);
                // Below the floor only from a pose that reaches even less, misses Γ_min itself,
                // or would block a UAV, a target or an end point if it were held.
                let from = pose_sensing_capability(&s, &pose);
                let holdable = sixdma_core::shield::clear_of_points(&pose, &sixdma_core::slot::guarded_points(&s, uav_m));
                assert!(
                    cap >= floor * (1.0 - 1e-6) || cap >= from || from < s.limits.sensing_snr_min || !holdable,
                    "seed {seed}: {cap} < {floor}"
                );
            } else if report.has(ShieldReport::SENSING_GUARDED) {
                held += 1;
            }
            pose = *new;
        }
    }
    assert!(held > 0 && moved > 0, "the episodes must both hold and move to test the guard: held {held}, moved {moved}");
}
