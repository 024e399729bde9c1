//! Teacher labels for the structured beam head (`sixdma_core::beam_head`): the head
//! parameters whose beams, after the controller's beam shield and sensing guard, give the
//! highest sum rate on the slot's true channels. A deterministic pattern search, started from
//! the power shares of the optimiser's beams and from a grid of λ levels.

use sixdma_core::C32;
use sixdma_core::beam_head::{HEAD_PARAMS, POWER_SHARE_SPAN, structured_beam_action};
use sixdma_core::channel::slot_metrics;
use sixdma_core::env::Env;
use sixdma_core::scenario::{ACT_BEAM, ANTENNAS, OBS_BEAM, TARGETS, UAVS};
use sixdma_core::shield::{guard_sensing, shield_beams};

/// Labels stay inside the actor's tanh range (as the other labels do).
const BOUND: f32 = 0.99;
/// First step of the search, halved [`HALVINGS`] times.
const STEP0: f32 = 0.5;
const HALVINGS: u32 = 6;
/// λ levels of the starting grid (all UAVs alike).
const LAMBDA_GRID: [f32; 5] = [-0.99, -0.5, 0.0, 0.5, 0.99];

/// What the controller obtains from head parameters `params` in the environment's current slot:
/// (sum rate, mean sensing SNR ≥ Γ_min). `hu`, `ht` are the slot's true channels.
pub fn head_outcome(
    env: &Env,
    obs_beam: &[f32; OBS_BEAM],
    hu: &[[C32; ANTENNAS]; UAVS],
    ht: &[[C32; ANTENNAS]; TARGETS],
    params: &[f32; HEAD_PARAMS],
) -> (f32, bool) {
    let s = env.scenario();
    let proposed = env.beams_from_action(&structured_beam_action(params, obs_beam));
    let (beams, _) = shield_beams(&s.limits, &proposed, hu);
    let (beams, _) = guard_sensing(&beams, ht, s.radio.noise_sense_w, s.limits.sensing_snr_min);
    let m = slot_metrics(hu, ht, &beams, &s.radio);
    (m.sum_rate_bps_hz, m.sensing_snr_mean >= s.limits.sensing_snr_min)
}

/// The objective the search maximises: the sum rate, with any slot that misses Γ_min ranked
/// below every slot that meets it.
fn score(outcome: (f32, bool)) -> f32 {
    let (rate, met) = outcome;
    let rate = if rate.is_finite() { rate } else { -1e9 };
    if met { rate } else { rate - 1e6 }
}

/// A student's own parameters are the search's start when they score within this share of
/// the best grid start: the label is then the best point near what the actor already outputs
/// (a local improvement, as in expert iteration), not an arbitrary one of several equally good
/// optima, so neighbouring states get consistent labels.
const STUDENT_START_SLACK: f32 = 0.05;

/// Head parameters for the environment's current slot. `teacher_beam` is the optimiser's beam
/// action for it: its power split seeds the search (which UAVs it serves). `student` is the
/// student actor's own output on this state, when a student acts.
pub fn head_label(
    env: &Env,
    obs_beam: &[f32; OBS_BEAM],
    teacher_beam: &[f32; ACT_BEAM],
    student: Option<&[f32; HEAD_PARAMS]>,
) -> [f32; HEAD_PARAMS] {
    let (hu, ht) = env.channels();
    let eval = |p: &[f32; HEAD_PARAMS]| score(head_outcome(env, obs_beam, &hu, &ht, p));
    // Shares of the teacher's beams: a_k = 1 + ln(p_k / p_max) / κ, so the strongest is at 1.
    let power: [f32; UAVS] = core::array::from_fn(|k| teacher_beam[2 * ANTENNAS * k..2 * ANTENNAS * (k + 1)].iter().map(|x| x * x).sum());
    let p_max = power.iter().fold(0.0f32, |a, b| a.max(*b));
    let teacher_share: [f32; UAVS] = core::array::from_fn(|k| {
        if p_max > 0.0 && power[k] > 0.0 { (1.0 + (power[k] / p_max).ln() / POWER_SHARE_SPAN).clamp(-BOUND, BOUND) } else { -BOUND }
    });
    let mut best = ([0.0f32; HEAD_PARAMS], f32::NEG_INFINITY);
    for shares in [teacher_share, [0.0; UAVS]] {
        for level in LAMBDA_GRID {
            let mut p = [level; HEAD_PARAMS];
            p[..UAVS].copy_from_slice(&shares);
            let v = eval(&p);
            if v > best.1 {
                best = (p, v);
            }
        }
    }
    if let Some(p) = student {
        let p = p.map(|x| if x.is_finite() { x.clamp(-BOUND, BOUND) } else { 0.0 });
        let v = eval(&p);
        if v >= best.1 - STUDENT_START_SLACK * best.1.abs() {
            best = (p, v);
        }
    }
    let (mut x, mut fx) = best;
    let mut step = STEP0;
    for _ in 0..=HALVINGS {
        let mut improved = true;
        while improved {
            improved = false;
            for i in 0..HEAD_PARAMS {
                for dir in [1.0f32, -1.0] {
                    let mut y = x;
                    y[i] = (y[i] + dir * step).clamp(-BOUND, BOUND);
                    if y[i] == x[i] {
                        continue;
                    }
                    let fy = eval(&y);
                    if fy > fx {
                        (x, fx) = (y, fy);
                        improved = true;
                        break;
                    }
                }
            }
        }
        step *= 0.5;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::layout::joint_obs;
    use crate::reference::baselines::{BaselinePolicy, Policy};
    use sixdma_core::blob::Scheme;
    use sixdma_core::scenario::Scenario;

    /// On the optimiser's own states the searched head reaches most of the optimiser's beams,
    /// meets Γ_min, and beats the best starting point of its grid.
    #[test]
    fn searched_head_is_close_to_the_optimiser_on_its_states() {
        let mut env = Env::new(Scenario::paper_default(), Scheme::Proposed).unwrap();
        env.reset(2_000_000);
        let mut teacher = BaselinePolicy::new(Policy::Optimizer);
        let (mut opt_rate, mut head_rate, mut grid_rate, mut slots) = (0.0f32, 0.0f32, 0.0f32, 0);
        while !env.done() && slots < 40 {
            if env.sixdma_due() {
                let a = teacher.sixdma_action(&env).unwrap();
                env.act_sixdma(&a).unwrap();
            }
            let a = teacher.layer2_action(&env).unwrap();
            let obs = joint_obs(&env, sixdma_core::scenario::UavLayout::Plain);
            let obs_beam = crate::learn::layout::beam_observation(&obs);
            let (hu, ht) = env.channels();
            let label = head_label(&env, &obs_beam, &a.beam, None);
            let (r, met) = head_outcome(&env, &obs_beam, &hu, &ht, &label);
            assert!(met, "slot {slots}: the guarded head misses Γ_min");
            assert!(label.iter().all(|x| x.abs() <= BOUND));
            head_rate += r;
            grid_rate += head_outcome(&env, &obs_beam, &hu, &ht, &[0.0; HEAD_PARAMS]).0;
            let out = env.step(&a).unwrap();
            opt_rate += out.metrics.sum_rate_bps_hz;
            slots += 1;
        }
        eprintln!("optimiser {opt_rate:.3}, searched head {head_rate:.3}, neutral head {grid_rate:.3} over {slots} slots");
        assert!(head_rate > 0.9 * opt_rate, "head {head_rate} vs optimiser {opt_rate}");
        assert!(head_rate > grid_rate);
    }
}
