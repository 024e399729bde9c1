//! The encoder hedge (`slot::hedge_pose`): whatever the encoder reads against the last
//! command, the pose commanded is admissible from both, or (FALLBACK) the one of the two whose
//! plane keeps the points furthest in front, the last command (the positioner's setpoint
//! kept) on a tie.
use proptest::prelude::*;
use sixdma_core::blob::Scheme;
use sixdma_core::constraints::check_pose;
use sixdma_core::geometry::normal_of;
use sixdma_core::scenario::{ACT_SIXDMA, Scenario, UAVS};
use sixdma_core::shield::ShieldReport;
use sixdma_core::slot::{guarded_points, hedge_pose, shield_sixdma};
use sixdma_core::{Pose, Vec3};

/// A pose on the rod's reach, rotated by `r` (rad) from rest.
fn pose(s: &Scenario, r: [f32; 3], dir: [f32; 3]) -> Pose {
    let reach = &s.limits.reach;
    let centre = s.rest_pose.center_m + Vec3::new(dir[0], dir[1], dir[2]);
    Pose { center_m: reach.project(&centre), rotation_rad: r }
}

fn rot() -> impl Strategy<Value = [f32; 3]> {
    prop::array::uniform3(-0.12f32..0.12)
}
fn offset() -> impl Strategy<Value = [f32; 3]> {
    prop::array::uniform3(-1.0f32..1.0)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]
    #[test]
    fn the_hedged_pose_suits_both_or_keeps_the_setpoint(
        commanded in (rot(), offset()),
        encoder_off in prop_oneof![
            // Within the encoder tolerance and beyond: small, then up to the rotation step.
            (prop::array::uniform3(-0.002f32..0.002), prop::array::uniform3(-0.002f32..0.002)),
            (prop::array::uniform3(-0.15f32..0.15), prop::array::uniform3(-0.3f32..0.3)),
        ],
        action in prop::array::uniform6(-1.0f32..1.0),
        uav_shift in prop::array::uniform4((-60f32..60.0, -60f32..60.0)),
    ) {
        let s = Scenario::paper_default();
        let expected = pose(&s, commanded.0, commanded.1);
        let r = [0, 1, 2].map(|i| expected.rotation_rad[i] + encoder_off.0[i]);
        let encoder = pose(&s, r, [0, 1, 2].map(|i| expected.center_m[i] - s.rest_pose.center_m[i] + encoder_off.1[i]));
        let mut uav_m: [Vec3; UAVS] = s.uav_start_m;
        for (p, d) in uav_m.iter_mut().zip(uav_shift) {
            *p += Vec3::new(d.0, d.1, 0.0);
        }
        let action: [f32; ACT_SIXDMA] = action;
        let command = shield_sixdma(&s, Scheme::Proposed, &encoder, &uav_m, &action);
        let shielded = command.pose;
        let out = hedge_pose(&s, &encoder, &expected, &uav_m, command);
        prop_assert!(out.shield.has(ShieldReport::ENCODER_UNCONFIRMED));
        let points = guarded_points(&s, &uav_m);
        let normal = normal_of(out.pose.rotation_rad);
        let from = |start: &Pose| check_pose(start, &out.pose, &normal, &points, &s.limits).is_none();
        if from(&encoder) && from(&expected) {
            // Kept only when it passes; replaced poses are flagged.
            prop_assert_eq!(out.pose == shielded, !out.shield.has(ShieldReport::ENCODER_HEDGED));
        } else {
            // Neither suits both: the one whose plane keeps the points furthest in front, the
            // last command on a tie.
            let worst = |p: &Pose| {
                let n = normal_of(p.rotation_rad);
                points.iter().map(|q| sixdma_core::geometry::front_margin_m(&p.center_m, &n, q)).fold(f32::INFINITY, f32::min)
            };
            let want = if worst(&encoder) > worst(&expected) { encoder } else { expected };
            prop_assert_eq!(out.pose, want);
            prop_assert!(out.shield.has(ShieldReport::FALLBACK) && out.shield.has(ShieldReport::ENCODER_HEDGED));
        }
    }
}

/// Campaign seed 26, episode 324 (docs/campaigns.md): a slip and an encoder offset, with a UAV
/// the UAV shield left on the true plane. No candidate suits every hypothesis; the last
/// resort then has that UAV behind it, and so would any pose but the true one. The fallback
/// commands the candidate that keeps every point furthest in front: the true pose here.
#[test]
fn a_fallback_commands_the_candidate_that_keeps_the_points_furthest_in_front() {
    use sixdma_core::slot::hedge_pose_among;
    let s = Scenario::paper_default();
    let truth = pose(&s, [0.10, -0.05, 0.0], [0.3, -0.2, 0.0]);
    let command = pose(&s, [0.12, -0.03, 0.0], [0.5, -0.4, 0.0]);
    let reading = pose(&s, [0.02, 0.0, 0.0], [-0.5, 0.5, 0.0]);
    // A UAV exactly on the true plane where both other planes have it behind them; the
    // others far in front.
    let margin = |p: &Pose, q: &Vec3| sixdma_core::geometry::front_margin_m(&p.center_m, &normal_of(p.rotation_rad), q);
    let normal = normal_of(truth.rotation_rad);
    let e1 = Vec3::new(normal.z, 0.0, -normal.x).normalize();
    let e2 = normal.cross(&e1);
    let on_plane = (0..16)
        .map(|i| {
            let a = i as f32 * core::f32::consts::PI / 8.0;
            truth.center_m + (e1 * a.cos() + e2 * a.sin()) * 30.0
        })
        .find(|q| margin(&command, q) < -0.01 && margin(&reading, q) < -0.01)
        .expect("a point on the true plane behind both other planes");
    let mut uav_m = s.uav_start_m;
    uav_m[3] = on_plane;
    let points = guarded_points(&s, &uav_m);
    let worst = |p: &Pose| points.iter().map(|q| margin(p, q)).fold(f32::INFINITY, f32::min);
    assert!(worst(&truth).abs() < 1e-3, "{}", worst(&truth));
    assert!(worst(&command) < worst(&truth) && worst(&reading) < worst(&truth));
    // The shielded command from the reading, hedged over [reading, command, truth] with the
    // command as the last resort (index 1).
    let shielded = shield_sixdma(&s, Scheme::Proposed, &reading, &uav_m, &[0.0; ACT_SIXDMA]);
    let out = hedge_pose_among(&s, &[reading, command, truth], true, Some(1), &uav_m, &[], shielded);
    assert!(out.shield.has(ShieldReport::FALLBACK), "{:?}", out.shield);
    assert_eq!(out.pose, truth);
}
