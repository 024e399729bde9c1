//! The environment: determinism, rewards, the destination rule, schemes, and a random policy
//! that never gets a hard constraint broken.
use sixdma_core::Vec3;
use sixdma_core::blob::Scheme;
use sixdma_core::env::{Env, Layer2Action};
use sixdma_core::geometry::PlacedArray;
use sixdma_core::rng::SplitMix64;
use sixdma_core::scenario::*;

const SCHEMES: [Scheme; 5] = Scheme::ALL;

fn random_action(rng: &mut SplitMix64) -> Layer2Action {
    let mut a = Layer2Action { uav: [[0.0; ACT_UAV]; UAVS], beam: [0.0; ACT_BEAM] };
    a.uav.as_flattened_mut().iter_mut().for_each(|x| *x = rng.symmetric_f32() * 1.5);
    a.beam.iter_mut().for_each(|x| *x = rng.symmetric_f32());
    a
}

/// Plays a whole episode with a seeded random policy; returns (trace hash, env).
fn play(scheme: Scheme, env_seed: u64, policy_seed: u64) -> (u64, Env) {
    let mut env = Env::new(Scenario::paper_default(), scheme).unwrap();
    env.reset(env_seed);
    let mut rng = SplitMix64::new(policy_seed);
    while !env.done() {
        if env.sixdma_due() {
            let a: [f32; ACT_SIXDMA] = core::array::from_fn(|_| rng.symmetric_f32() * 1.5);
            env.act_sixdma(&a).unwrap();
        }
        let out = env.step(&random_action(&mut rng)).unwrap();
        assert_eq!(out.hard_violations, 0, "slot {}", out.slot);
    }
    (env.trace_hash(), env)
}

#[test]
fn default_scenario_is_valid_and_sized() {
    Scenario::paper_default().validate().unwrap();
    assert_eq!((OBS_UAV, OBS_BEAM, OBS_SIXDMA, ACT_BEAM), (10, 56, 15, 32));
}

#[test]
fn same_seed_same_trajectory_different_seed_differs() {
    let (a, ea) = play(Scheme::Proposed, 7, 99);
    let (b, eb) = play(Scheme::Proposed, 7, 99);
    assert_eq!(a, b);
    assert_eq!(ea.metrics(), eb.metrics());
    let (c, _) = play(Scheme::Proposed, 8, 99);
    assert_ne!(a, c, "another environment seed moves the start points");
    let (d, _) = play(Scheme::Proposed, 7, 100);
    assert_ne!(a, d, "other actions, other trajectory");
}

#[test]
fn random_policy_never_breaks_a_hard_constraint_and_uavs_arrive() {
    for scheme in SCHEMES {
        for seed in 0..6 {
            let (_, env) = play(scheme, seed, 1000 + seed);
            let m = env.metrics();
            assert_eq!(m.hard_violations(), 0, "{scheme:?} seed {seed}: {m:?}");
            assert_eq!(m.slots, 60);
            assert_eq!(m.destination_misses, 0, "{scheme:?} seed {seed}: destination rule");
        }
    }
}

#[test]
fn schemes_restrict_the_pose() {
    let s = Scenario::paper_default();
    for scheme in SCHEMES {
        let mut env = Env::new(s, scheme).unwrap();
        let mut rng = SplitMix64::new(5);
        let mut moved = false;
        let mut rotated = false;
        while !env.done() {
            if env.sixdma_due() {
                env.act_sixdma(&core::array::from_fn(|_| rng.symmetric_f32())).unwrap();
                let p = *env.pose();
                moved |= (p.center_m - s.rest_pose.center_m).norm() > 1e-3;
                rotated |= p.rotation_rad != s.rest_pose.rotation_rad;
                match scheme {
                    Scheme::Fpa => assert_eq!(p, s.rest_pose),
                    Scheme::RotationOnly => assert_eq!(p.center_m, s.rest_pose.center_m),
                    Scheme::CircularOnly => {
                        assert_eq!(p.rotation_rad, s.rest_pose.rotation_rad);
                        let tilt = ((p.center_m - s.limits.reach.pivot_m).normalize().dot(&s.limits.reach.axis)).acos();
                        assert!(tilt <= s.circle_tilt_rad + 1e-3);
                    }
                    _ => {}
                }
            }
            env.step(&random_action(&mut rng)).unwrap();
        }
        match scheme {
            Scheme::Proposed | Scheme::Td3 => assert!(moved && rotated, "{scheme:?}"),
            Scheme::RotationOnly => assert!(rotated && !moved),
            Scheme::CircularOnly => assert!(moved && !rotated),
            Scheme::Fpa => assert!(!moved && !rotated),
        }
    }
}

#[test]
fn beam_reward_is_eq_26b_and_uses_full_power() {
    let mut env = Env::new(Scenario::paper_default(), Scheme::Proposed).unwrap();
    let s = *env.scenario();
    env.act_sixdma(&[0.0; ACT_SIXDMA]).unwrap();
    let mut rng = SplitMix64::new(3);
    let out = env.step(&random_action(&mut rng)).unwrap();
    let m = out.metrics;
    assert!((m.tx_power_w - s.limits.tx_power_w_max).abs() < 1e-7, "full power: {}", m.tx_power_w);
    let shortfall = (s.limits.sensing_snr_min - m.sensing_snr_mean).max(0.0);
    let w = &s.rewards;
    let want = m.sum_rate_bps_hz - w.sensing_shortfall * shortfall + w.sensing_bonus * m.sensing_snr_mean;
    assert!((out.reward_beam - want).abs() < 1e-6, "r_beam {} against eq. (26b) {want}", out.reward_beam);
    assert!(out.reward_uav.iter().all(|r| *r == m.sum_rate_bps_hz));
    // A NaN beam action falls back to MRT, still at (just under) full power.
    let mut a = random_action(&mut rng);
    a.beam[0] = f32::NAN;
    let out = env.step(&a).unwrap();
    assert!(out.shield_beam.intervened());
    assert!(out.metrics.tx_power_w <= s.limits.tx_power_w_max && out.metrics.tx_power_w > 0.9 * s.limits.tx_power_w_max);
}

#[test]
fn collision_proposal_is_penalised_with_delta1() {
    let mut s = Scenario::paper_default();
    s.start_jitter_m = 0.0;
    s.uav_start_m[0] = Vec3::new(-20.0, 100.0, 250.0);
    s.uav_start_m[1] = Vec3::new(20.0, 100.0, 250.0);
    s.uav_end_m[0] = Vec3::new(-20.0, 100.0, 250.0);
    s.uav_end_m[1] = Vec3::new(20.0, 100.0, 250.0);
    let mut env = Env::new(s, Scheme::Fpa).unwrap();
    env.reset(0);
    let mut a = Layer2Action { uav: [[0.0; ACT_UAV]; UAVS], beam: [0.1; ACT_BEAM] };
    a.uav[0] = [1.0, 0.0, 0.0, 0.0]; // 4 m/s east → +20 m
    a.uav[1] = [-1.0, 0.0, 0.0, 0.0]; // 4 m/s west → −20 m: both at x = 0
    let out = env.step(&a).unwrap();
    assert_eq!(out.collision_proposed[..2], [true, true]);
    assert_eq!(out.reward_uav[0], -s.rewards.collision);
    assert_eq!(out.reward_uav[2], out.metrics.sum_rate_bps_hz);
    let p = env.uav_positions_m();
    assert!((p[0] - p[1]).norm() >= s.limits.uav_spacing_m_min, "the shield kept them apart");
    assert_eq!(out.hard_violations, 0);
}

#[test]
fn sixdma_reward_sums_its_window_and_penalises_blocking() {
    let mut env = Env::new(Scenario::paper_default(), Scheme::Proposed).unwrap();
    let s = *env.scenario();
    env.reset(1);
    let decision = env.act_sixdma(&[0.0; ACT_SIXDMA]).unwrap();
    assert!(!decision.blocking_proposed);
    let mut rates = 0.0;
    let mut reward = None;
    for k in 0..s.sixdma_period_slots {
        let out = env.step(&Layer2Action { uav: [[0.0; ACT_UAV]; UAVS], beam: [0.2; ACT_BEAM] }).unwrap();
        rates += out.metrics.sum_rate_bps_hz;
        if k + 1 < s.sixdma_period_slots {
            assert!(out.reward_sixdma.is_none());
        } else {
            reward = out.reward_sixdma;
        }
    }
    let reward = reward.expect("window closes after T_r slots");
    assert!(env.sixdma_due());
    // δ5 ≤ 1/M, so the reward is the window's rate sum plus at most 1/M.
    assert!(reward >= rates - 1e-5 && reward <= rates + 1.0 / UAVS as f32 + 1e-5, "{reward} vs {rates}");
    // Ask for a 10° tilt each axis: with UAVs 20–50 m above a plane 250 m away, the tilt puts
    // some behind, so the proposal is blocking and the shield shortens it.
    let decision = env.act_sixdma(&[1.0, 1.0, 0.0, 0.0, -1.0, 0.0]).unwrap();
    let array = PlacedArray::new(&decision.pose, &s.elements_local_m);
    for p in env.uav_positions_m().iter().chain(s.targets_m.iter()) {
        assert!(array.front_margin_m(p) >= 0.0);
    }
    if decision.blocking_proposed {
        let mut last = None;
        for _ in 0..s.sixdma_period_slots {
            last = env.step(&Layer2Action { uav: [[0.0; ACT_UAV]; UAVS], beam: [0.2; ACT_BEAM] }).unwrap().reward_sixdma.or(last);
        }
        let r = last.unwrap();
        assert!(r <= -s.rewards.blocking + 1.0 / UAVS as f32 + 1e-5, "blocking penalty: {r}");
    }
}

#[test]
fn destination_rule_takes_over_near_the_deadline() {
    let mut env = Env::new(Scenario::paper_default(), Scheme::Fpa).unwrap();
    let s = *env.scenario();
    env.reset(0);
    // Early on the action decides: flying west.
    let v = env.uav_velocity_from_action(0, &[-1.0, 0.0, 0.0, 1.0]);
    assert!(v.x < -7.9);
    // Hover until the rule must take over; then the UAV heads to its end point.
    let hover = Layer2Action { uav: [[0.0; ACT_UAV]; UAVS], beam: [0.1; ACT_BEAM] };
    let mut took_over_at = None;
    while !env.done() {
        let p = env.uav_positions_m()[0];
        let v = env.uav_velocity_from_action(0, &[-1.0, 0.0, 0.0, 1.0]);
        let to_end = s.uav_end_m[0] - p;
        if took_over_at.is_none() && v.norm() > 0.0 && v.normalize().dot(&to_end.normalize()) > 0.999 {
            took_over_at = Some(env.slot());
        }
        env.step(&hover).unwrap();
    }
    let k = took_over_at.expect("rule engaged");
    assert!(k > 0 && k < s.slots - 1, "engaged at slot {k}");
    assert_eq!(env.metrics().destination_misses, 0);
}

#[test]
fn bad_scenarios_are_rejected_by_key() {
    let mut s = Scenario::paper_default();
    s.limits.tx_power_w_max = -1.0;
    assert_eq!(s.validate().unwrap_err().key, "radio.tx_power_mw_max");
    let mut s = Scenario::paper_default();
    s.sixdma_period_slots = 61;
    assert_eq!(s.validate().unwrap_err().key, "time.sixdma_period_slots");
    let mut s = Scenario::paper_default();
    s.targets_m[1] = Vec3::new(0.0, 0.0, 150.0);
    assert_eq!(s.validate().unwrap_err().key, "targets.positions_m");
    let mut s = Scenario::paper_default();
    s.uav_end_m[0] = Vec3::new(0.0, 0.0, 500.0);
    assert!(s.validate().is_err());
}

/// A commanded pose that breaks a pose constraint (here: a rotation step beyond θ_max, which
/// only a faulty controller could command) is counted under that constraint, not another.
#[test]
fn commanded_pose_violation_is_counted_under_its_own_kind() {
    use sixdma_core::constraints::ConstraintKind;
    use sixdma_core::env::SixDmaCommand;
    use sixdma_core::shield::ShieldReport;
    let mut env = Env::new(Scenario::paper_default(), Scheme::Proposed).unwrap();
    env.reset(3);
    let mut pose = *env.pose();
    pose.rotation_rad[0] += 2.0 * env.scenario().limits.rotation.step_rad_max;
    let command = SixDmaCommand { pose, blocking_proposed: false, shield: ShieldReport::default(), hold: false };
    env.act_sixdma_commanded(&command).unwrap();
    let v = env.metrics().violations;
    assert_eq!(v[ConstraintKind::Rotation as usize], 1, "{v:?}");
    assert_eq!(v[ConstraintKind::Reach as usize], 0, "{v:?}");
    assert_eq!(env.metrics().hard_violations(), 1);
}

/// A hold keeps the plant's pose whatever pose the command carries (the actuator contract:
/// the positioner stops where it is), and the move of nothing breaks no pose constraint.
#[test]
fn a_hold_keeps_the_pose() {
    use sixdma_core::env::SixDmaCommand;
    use sixdma_core::shield::ShieldReport;
    let mut env = Env::new(Scenario::paper_default(), Scheme::Proposed).unwrap();
    env.reset(3);
    let before = *env.pose();
    let mut elsewhere = before;
    elsewhere.rotation_rad[0] += 2.0 * env.scenario().limits.rotation.step_rad_max;
    let command = SixDmaCommand { pose: elsewhere, blocking_proposed: false, shield: ShieldReport::default(), hold: true };
    env.act_sixdma_commanded(&command).unwrap();
    assert_eq!(*env.pose(), before);
    assert_eq!(env.metrics().hard_violations(), 0);
}

#[test]
fn scheme_names_round_trip() {
    for s in Scheme::ALL {
        assert_eq!(Scheme::parse(s.name()), Some(s));
    }
    assert_eq!(Scheme::parse("Proposed"), None);
}
