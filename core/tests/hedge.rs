//! The encoder hedge (`slot::hedge_pose`): whatever the encoder reads against the last
//! command, the pose commanded is admissible from both, or it is the last command itself
//! (the positioner's setpoint) with FALLBACK and a hold: the positioner stays where it is.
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
            // (The hedge also tests each move's half-way pose, which this check does not: a
            // hold here is its last resort for that.)
            prop_assert!(!out.hold || (out.pose == expected && out.shield.has(ShieldReport::FALLBACK)));
        } else {
            prop_assert_eq!(out.pose, expected);
            prop_assert!(out.shield.has(ShieldReport::FALLBACK) && out.shield.has(ShieldReport::ENCODER_HEDGED));
            prop_assert!(out.hold, "the last resort is a hold");
        }
    }
}
