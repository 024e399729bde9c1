//! Where the surface may be when the encoder is unexplained ([`pose_hypotheses`]), pruned by
//! the points the shield kept in front.

use crate::geometry::{Pose, Vec3};
use crate::scenario::*;

use super::input::*;
use super::state::*;
use super::telemetry::Resolved;

/// Where the surface may be, first entry first: what [`pose_hypotheses`] returns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseHypotheses {
    poses: [Pose; POSE_HYPOTHESES],
    n: usize,
    /// Whether the first entry is the encoder's reading (else the reading was ruled out).
    pub first_is_reading: bool,
    /// Where the last command is among them, if it is.
    pub command_index: Option<usize>,
}

impl PoseHypotheses {
    /// The reading alone: the encoder trusted.
    fn reading_alone(reading: &Pose) -> Self {
        Self { poses: [*reading; POSE_HYPOTHESES], n: 1, first_is_reading: true, command_index: None }
    }
    /// The poses, at least one.
    pub fn poses(&self) -> &[Pose] {
        &self.poses[..self.n]
    }
}

/// Where the surface may be when the encoder reads `reading`. With the last command `c`, given
/// when the surface was at one of the starts `b` (the state's `pose_starts`):
/// - the reading is `c` (within the tolerance, and not the same bits: `c` too), or there is no
///   command yet: the reading alone; but after a hedged decision that commanded one of its
///   hypotheses other than the command before, the reading, `c` and the starts (a stuck
///   positioner under an encoder off by as much again reads exactly `c`);
/// - one trusted start `b`, and the reading is `b` (a stuck positioner) or half-way from `b`
///   to `c` (a slip, as [`crate::shield::half_way_pose`]): the encoder explains the miss and is
///   trusted alone (an offset that lands exactly there is not a fault anyone models);
/// - else the encoder is unexplained. It may be off while the positioner followed (`c`), or
///   off while it stuck (at a start) or slipped (half-way from one): the reading, `c`, the
///   starts and the half-way poses, each once. After a hedged decision the starts are its
///   hypotheses, so a positioner that sticks after an offset is covered too.
///
/// Of those, a pose with a point of `known_m` behind its plane is ruled out: the shield has
/// kept every point in front of the true pose, so it is not the truth (unless that rules out
/// all, when none is). The caller passes the points it knows: the targets, the end points and
/// the UAVs whose fixes are not disputed.
///
/// A command must be admissible from every hypothesis and the UAVs stay in front of every
/// one (F3 and F5, docs/campaigns.md).
#[inline(never)]
pub fn pose_hypotheses(s: &Scenario, state: &ControllerState, reading: &Pose, known_m: &[Vec3]) -> PoseHypotheses {
    let h = PoseHypotheses::reading_alone(reading);
    let Some(c) = state.pose_commanded else {
        return h;
    };
    let starts = &state.pose_starts[..(state.pose_starts_n as usize).min(POSE_STARTS)];
    let agrees = !poses_differ(&c, reading);
    // After a hedged decision that commanded (or barely moved from) one of its hypotheses other
    // than the command before, agreement proves nothing: a positioner stuck elsewhere reads the
    // same under an encoder off by as much again. Else agreement to the bit is the truth.
    let inconclusive = agrees && state.pose_command_kept_hypothesis;
    if agrees && !inconclusive && c == *reading {
        return h;
    }
    let half = |b: &Pose| crate::shield::half_way_pose(&s.limits.reach, b, &c);
    if !agrees
        && let [b] = starts
        && (!poses_differ(b, reading) || !poses_differ(&half(b), reading))
    {
        return h;
    }
    // Each once, to the bit: poses within the tolerance of each other are still distinct planes.
    let mut all = [*reading; POSE_HYPOTHESES];
    let (mut n, mut command_at) = (1, None);
    let mut push = |p: Pose, is_command: bool| {
        if n < POSE_HYPOTHESES && all[..n].iter().all(|q| *q != p) {
            if is_command {
                command_at = Some(n);
            }
            all[n] = p;
            n += 1;
        }
    };
    push(c, true);
    if !agrees || inconclusive {
        starts.iter().for_each(|b| push(*b, false));
    }
    if !agrees {
        starts.iter().for_each(|b| push(half(b), false));
    }
    prune(h, &all[..n], command_at, known_m)
}

/// The poses of `all` (the reading first, the last command at `command_at`) that keep every
/// point of `known_m` in front; all of them if none does.
#[inline(never)]
fn prune(mut h: PoseHypotheses, all: &[Pose], command_at: Option<usize>, known_m: &[Vec3]) -> PoseHypotheses {
    // Ruled out only by a point clearly behind (beyond the pose clearance): the true plane has
    // every point at a margin ≥ 0 up to rounding, and ruling the truth out would be fatal.
    let possible = |p: &Pose| {
        let normal = crate::geometry::normal_of(p.rotation_rad);
        known_m.iter().all(|q| !(crate::geometry::front_margin_m(&p.center_m, &normal, q) < -crate::shield::POSE_CLEARANCE_M))
    };
    h.n = 0;
    h.first_is_reading = false;
    for (i, p) in all.iter().enumerate() {
        if possible(p) {
            h.poses[h.n] = *p;
            if Some(i) == command_at {
                h.command_index = Some(h.n);
            }
            h.first_is_reading |= i == 0;
            h.n += 1;
        }
    }
    if h.n == 0 {
        h.poses[..all.len()].copy_from_slice(all);
        h.n = all.len();
        h.first_is_reading = true;
        h.command_index = command_at;
    }
    h
}

/// [`pose_hypotheses`] with the points the slot knows, gathered only when the encoder is off
/// the last command (the budget of a plain slot stays as it was).
#[inline(never)]
pub(super) fn hypotheses_for(s: &Scenario, state: &ControllerState, reading: &Pose, t: &Resolved) -> PoseHypotheses {
    // The common case, the encoder reading the last command to the bit: nothing to gather.
    if !may_hedge(state, reading) {
        return PoseHypotheses::reading_alone(reading);
    }
    let (known, n) = known_points(s, t);
    pose_hypotheses(s, state, reading, &known[..n])
}

/// Whether [`hypotheses_for`] may give more than the reading alone (the only case with one
/// plane): decided before the slot's hypotheses are gathered, from the state alone.
pub(super) fn may_hedge(state: &ControllerState, reading: &Pose) -> bool {
    !(state.pose_commanded.is_none_or(|c| c == *reading) && !state.pose_command_kept_hypothesis)
}

/// The points a pose hypothesis is judged by ([`pose_hypotheses`]): targets, end points, and
/// every UAV without a disputed fix (the others may be elsewhere); unused entries repeat a
/// target.
#[inline(never)]
fn known_points(s: &Scenario, t: &Resolved) -> ([Vec3; 2 * UAVS + TARGETS], usize) {
    let mut out = [Vec3::zeros(); 2 * UAVS + TARGETS];
    out[..TARGETS].copy_from_slice(&s.targets_m);
    out[TARGETS..TARGETS + UAVS].copy_from_slice(&s.uav_end_m);
    let mut n = TARGETS + UAVS;
    for (p, other) in t.position_m.iter().zip(t.other_m.iter()) {
        if other.is_none() {
            out[n] = *p;
            n += 1;
        }
    }
    (out, n)
}

#[inline(never)]
pub(super) fn pose_disagrees(state: &ControllerState, measured: &Pose) -> bool {
    state.pose_expected.as_ref().is_some_and(|expected| poses_differ(expected, measured))
}

/// Whether two poses differ by more than the encoder tolerance on any axis (NaN differs).
pub(crate) fn poses_differ(expected: &Pose, measured: &Pose) -> bool {
    let centre = (0..3).any(|i| !((measured.center_m[i] - expected.center_m[i]).abs() <= POSE_TOLERANCE_M));
    let rotation = (0..3).any(|i| !((measured.rotation_rad[i] - expected.rotation_rad[i]).abs() <= POSE_TOLERANCE_RAD));
    centre || rotation
}
