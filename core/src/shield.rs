//! The safety shield: turns any proposed action into one that satisfies the hard constraints.
//!
//! Pattern: repair the proposal, then *verify* the repaired command with the exact checks of
//! [`crate::constraints`], and fall back to a safe action if verification fails. The safe
//! actions, documented here and in ARCHITECTURE.md:
//! - UAVs: zero velocity (hover in place);
//! - 6DMA: keep the current pose;
//! - beams: MRT with equal power split `P_max / M`, or all-zero beams when the channel itself
//!   is unusable.
//!
//! The guarantee assumes the *current* state is admissible (it is, when the plant starts
//! admissible and only shielded commands drive it); a shield call on an inadmissible state
//! says so in its report rather than inventing a state.

use crate::channel::C32;
use crate::constraints::{
    Limits, TiltedReach, advance_m, check_flight_area, check_half_space, check_pose_tilted, check_reach_tilted, check_rotation,
    check_tx_power, check_uav_spacing, check_uav_speed, clamp_checked, finite3, max_f32, min_f32, sqrt_ge, sqrt_gt, sqrt_le,
};
use crate::geometry::{PlacedArray, Pose, Vec3, front_margin_m, normal_of};

/// What the shield had to do, as bit flags.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ShieldReport(pub u16);

impl ShieldReport {
    /// A NaN or infinite input was replaced by the safe action.
    pub const NON_FINITE_INPUT: u16 = 1 << 0;
    /// A speed above v_max was scaled down.
    pub const SPEED_CLAMPED: u16 = 1 << 1;
    /// A move leaving the flight area was clamped to it.
    pub const AREA_CLAMPED: u16 = 1 << 2;
    /// A move behind the surface plane was shortened.
    pub const HALF_SPACE_LIMITED: u16 = 1 << 3;
    /// Moves were shortened to keep UAVs d_min apart.
    pub const SPACING_LIMITED: u16 = 1 << 4;
    /// A rotation was clamped to its limit.
    pub const ROTATION_CLAMPED: u16 = 1 << 5;
    /// A surface position was projected onto the reachable set or its step.
    pub const REACH_CLAMPED: u16 = 1 << 6;
    /// A pose change was shortened (or dropped) to keep every point in front.
    pub const POSE_LIMITED: u16 = 1 << 7;
    /// Beams were scaled down to P_max.
    pub const POWER_SCALED: u16 = 1 << 8;
    /// The fallback action was used.
    pub const FALLBACK: u16 = 1 << 9;
    /// The current state itself violates a hard constraint: the output holds it.
    pub const STATE_INADMISSIBLE: u16 = 1 << 10;
    /// The surface centre's move was shortened to the per-update step (a bisection ran).
    pub const STEP_LIMITED: u16 = 1 << 11;
    /// The beams missed Γ_min and were blended towards sensing ([`guard_sensing`]).
    pub const SENSING_GUARDED: u16 = 1 << 12;
    /// The encoder disagreed with the last pose command: the command had to suit both poses
    /// (a pose admissible from both, [`crate::slot::hedge_pose`]; UAV moves in front of both
    /// planes, [`shield_uav_velocities_planes`]).
    pub const ENCODER_UNCONFIRMED: u16 = 1 << 13;
    /// ... and the shielded pose was not, so it was replaced.
    pub const ENCODER_HEDGED: u16 = 1 << 14;
    /// The half-way pose of the move (where a slipping positioner stops, [`half_way_pose`])
    /// left a point behind the surface or within [`POSE_CLEARANCE_M`]: the pose is kept
    /// (with [`ShieldReport::FALLBACK`]).
    pub const PATH_LIMITED: u16 = 1 << 15;

    /// Whether `flag` is set.
    pub fn has(self, flag: u16) -> bool {
        self.0 & flag != 0
    }
    pub(crate) fn set(&mut self, flag: u16) {
        self.0 |= flag;
    }
    /// Whether the shield changed anything.
    pub fn intervened(self) -> bool {
        self.0 != 0
    }
}

// Each flag is its own bit of the u16.
const _: () = {
    let flags = [
        ShieldReport::NON_FINITE_INPUT,
        ShieldReport::SPEED_CLAMPED,
        ShieldReport::AREA_CLAMPED,
        ShieldReport::HALF_SPACE_LIMITED,
        ShieldReport::SPACING_LIMITED,
        ShieldReport::ROTATION_CLAMPED,
        ShieldReport::REACH_CLAMPED,
        ShieldReport::POSE_LIMITED,
        ShieldReport::POWER_SCALED,
        ShieldReport::FALLBACK,
        ShieldReport::STATE_INADMISSIBLE,
        ShieldReport::STEP_LIMITED,
        ShieldReport::SENSING_GUARDED,
        ShieldReport::ENCODER_UNCONFIRMED,
        ShieldReport::ENCODER_HEDGED,
        ShieldReport::PATH_LIMITED,
    ];
    let mut seen = 0u16;
    let mut i = 0;
    while i < flags.len() {
        assert!(flags[i].count_ones() == 1 && seen & flags[i] == 0, "ShieldReport flags must be distinct single bits");
        seen |= flags[i];
        i += 1;
    }
};

/// Shields UAV velocity commands for one slot against the current surface.
///
/// Order: non-finite → hover; speed clamp; slide along the flight-area walls; shorten to stay
/// in front of the surface; shorten pairs of moves (halving, at most 4 times, then hover)
/// until all pairs are d_min apart; verify.
pub fn shield_uav_velocities<const M: usize, const N: usize>(
    limits: &Limits,
    array: &PlacedArray<N>,
    positions_m: &[Vec3; M],
    proposed_mps: &[Vec3; M],
) -> ([Vec3; M], ShieldReport) {
    shield_uav_velocities_planes(limits, &[FrontPlane::of(array)], positions_m, proposed_mps)
}

/// A plane the UAVs must stay in front of: a surface's centre and outward normal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrontPlane {
    /// A point of the plane (the surface centre), metres.
    pub center_m: Vec3,
    /// The outward unit normal.
    pub normal: Vec3,
}

impl FrontPlane {
    /// The plane of a placed surface.
    pub fn of<const N: usize>(array: &PlacedArray<N>) -> Self {
        Self { center_m: array.center_m, normal: array.normal }
    }
    /// The plane of a pose (the same bits as [`FrontPlane::of`] its placed array).
    pub fn of_pose(pose: &Pose) -> Self {
        Self { center_m: pose.center_m, normal: normal_of(pose.rotation_rad) }
    }
    fn margin_m(&self, p: &Vec3) -> f32 {
        front_margin_m(&self.center_m, &self.normal, p)
    }
}

/// [`shield_uav_velocities`] against every plane of `planes` at once (the surface where the
/// encoder reads it and where it was last commanded, when the two disagree): the state must be
/// in front of all of them, and each move is shortened until it stays in front of each.
pub fn shield_uav_velocities_planes<const M: usize>(
    limits: &Limits,
    planes: &[FrontPlane],
    positions_m: &[Vec3; M],
    proposed_mps: &[Vec3; M],
) -> ([Vec3; M], ShieldReport) {
    shield_uav_velocities_around(limits, planes, positions_m, proposed_mps, &[])
}

/// Whether every point is d_min from every obstacle (NaN is not).
fn clear_of_obstacles(points_m: &[Vec3], obstacles_m: &[Vec3], spacing_m_min: f32) -> bool {
    points_m.iter().all(|p| obstacles_m.iter().all(|o| sqrt_ge((p - o).norm_squared(), spacing_m_min)))
}

/// [`shield_uav_velocities_planes`] with hovering obstacles: points where a UAV may be although
/// the controller believes it elsewhere (the other hypothesis of a disputed fix,
/// [`crate::controller::TelemetryStatus::Disputed`]). Every UAV keeps d_min from each of them,
/// and each must be in front of every plane; a UAV that would close in is slowed as in a pair.
/// With no obstacles it is [`shield_uav_velocities_planes`], bit for bit.
pub fn shield_uav_velocities_around<const M: usize>(
    limits: &Limits,
    planes: &[FrontPlane],
    positions_m: &[Vec3; M],
    proposed_mps: &[Vec3; M],
    obstacles_m: &[Vec3],
) -> ([Vec3; M], ShieldReport) {
    let (velocity, report, _) = shield_uav_velocities_first(limits, planes, positions_m, proposed_mps, obstacles_m, M, usize::MAX);
    (velocity, report)
}

/// [`shield_uav_velocities_around`] on the first `n` UAVs only (the active set, packed at the
/// front by [`crate::presence::ActiveUavs::pack`]); the others are in no check and get zero.
/// With `n = M` and no round limit it is [`shield_uav_velocities_around`], bit for bit.
/// At most `max_rounds` rounds of the spacing repair may find a pair too close (the slot's
/// allowance, [`crate::cost`]): when the repair needs more, every UAV hovers (admissible,
/// because the state is; flagged [`ShieldReport::FALLBACK`]). Also returns the rounds that
/// found a pair (what the cost model prices).
pub fn shield_uav_velocities_first<const M: usize>(
    limits: &Limits,
    planes: &[FrontPlane],
    positions_all_m: &[Vec3; M],
    proposed_mps: &[Vec3; M],
    obstacles_m: &[Vec3],
    n: usize,
    max_rounds: usize,
) -> ([Vec3; M], ShieldReport, u8) {
    let mut rounds = 0u8;
    let n = n.min(M);
    let positions_m = &positions_all_m[..n];
    let mut report = ShieldReport::default();
    let mut velocity = [Vec3::zeros(); M];
    let slot_s = limits.slot_s;
    let state_ok = positions_m.iter().all(finite3)
        && check_flight_area(positions_m, &limits.flight_area).is_none()
        && check_uav_spacing(positions_m, limits.uav_spacing_m_min).is_none()
        && planes.iter().all(|pl| check_half_space(&pl.center_m, &pl.normal, positions_m).is_none())
        && obstacles_m.iter().all(finite3)
        && clear_of_obstacles(positions_m, obstacles_m, limits.uav_spacing_m_min)
        && planes.iter().all(|pl| check_half_space(&pl.center_m, &pl.normal, obstacles_m).is_none());
    if !state_ok || !(slot_s > 0.0) || !slot_s.is_finite() {
        report.set(ShieldReport::STATE_INADMISSIBLE | ShieldReport::FALLBACK);
        return (velocity, report, rounds);
    }

    for m in 0..n {
        let p = positions_m[m];
        let mut v = proposed_mps[m];
        if !finite3(&v) {
            report.set(ShieldReport::NON_FINITE_INPUT);
            continue; // hover
        }
        if sqrt_gt(v.norm_squared(), limits.uav_speed_mps_max) {
            let speed = crate::geometry::norm(&v);
            // A hair inside the limit so rounding in `norm` cannot push it back over.
            v *= limits.uav_speed_mps_max / speed * (1.0 - 1e-6);
            report.set(ShieldReport::SPEED_CLAMPED);
        }
        let next = advance_m(&p, &v, slot_s);
        if !limits.flight_area.contains(&next) {
            // Projection onto a box is non-expansive, so the speed bound survives.
            v = (limits.flight_area.clamp(&next) - p) / slot_s;
            report.set(ShieldReport::AREA_CLAMPED);
        }
        // Front half-space along the segment p → p + v·Δt is linear in the fraction t. Plane
        // by plane: a shorter move stays in front of the planes already passed.
        for plane in planes {
            let m0 = plane.margin_m(&p);
            let m1 = plane.margin_m(&advance_m(&p, &v, slot_s));
            if m1 < 0.0 {
                let t = if m0 > m1 { (m0 / (m0 - m1)) * 0.999 } else { 0.0 };
                v *= t.clamp(0.0, 1.0);
                report.set(ShieldReport::HALF_SPACE_LIMITED);
            }
        }
        // Rounding may still leave the single-UAV checks unmet: then hover.
        let next = advance_m(&p, &v, slot_s);
        if !sqrt_le(v.norm_squared(), limits.uav_speed_mps_max)
            || !limits.flight_area.contains(&next)
            || planes.iter().any(|pl| pl.margin_m(&next) < 0.0)
        {
            report.set(ShieldReport::FALLBACK);
            v = Vec3::zeros();
        }
        velocity[m] = v;
    }

    // Pairwise spacing: shrink both moves of a violating pair. Each round lowers at least one
    // scale, each scale takes at most 5 values, so this ends within 5·M rounds.
    let mut scale = [1.0f32; M];
    for _ in 0..(5 * n + 1) {
        let mut next = [Vec3::zeros(); M];
        for m in 0..n {
            next[m] = advance_m(&positions_m[m], &(velocity[m] * scale[m]), slot_s);
        }
        let halve = |x: f32| if x > 0.125 { x * 0.5 } else { 0.0 };
        let too_close = check_uav_spacing(&next[..n], limits.uav_spacing_m_min);
        let near_obstacle = match too_close {
            Some(_) => None,
            None => (0..n).find(|&i| !clear_of_obstacles(&next[i..=i], obstacles_m, limits.uav_spacing_m_min)),
        };
        if (too_close.is_some() || near_obstacle.is_some()) && rounds as usize >= max_rounds {
            // The allowance is spent: hover.
            report.set(ShieldReport::SPACING_LIMITED | ShieldReport::FALLBACK);
            return ([Vec3::zeros(); M], report, rounds);
        }
        if let Some(violation) = too_close {
            report.set(ShieldReport::SPACING_LIMITED);
            rounds += 1;
            let (a, b) = (violation.index as usize, violation.other as usize);
            for i in [a, b] {
                if i < n {
                    scale[i] = halve(scale[i]);
                }
            }
        } else if let Some(i) = near_obstacle {
            report.set(ShieldReport::SPACING_LIMITED);
            rounds += 1;
            scale[i] = halve(scale[i]);
        } else {
            break;
        }
    }
    for m in 0..n {
        velocity[m] *= scale[m];
    }

    // Verify the whole command; hover is admissible because the state is.
    let mut next = [Vec3::zeros(); M];
    for m in 0..n {
        next[m] = advance_m(&positions_m[m], &velocity[m], slot_s);
    }
    let ok = check_uav_speed(&velocity[..n], limits.uav_speed_mps_max).is_none()
        && check_flight_area(&next[..n], &limits.flight_area).is_none()
        && check_uav_spacing(&next[..n], limits.uav_spacing_m_min).is_none()
        && clear_of_obstacles(&next[..n], obstacles_m, limits.uav_spacing_m_min)
        && planes.iter().all(|pl| check_half_space(&pl.center_m, &pl.normal, &next[..n]).is_none());
    if !ok {
        report.set(ShieldReport::FALLBACK);
        velocity = [Vec3::zeros(); M];
    }
    (velocity, report, rounds)
}

/// Clearance a *new* pose keeps between the surface plane and every UAV, end point and target.
pub const POSE_CLEARANCE_M: f32 = 0.01;

fn lerp_pose(from: &Pose, to: &Pose, t: f32, reach: &TiltedReach<'_>) -> Pose {
    let mut rotation_rad = from.rotation_rad;
    for (r, (a, b)) in rotation_rad.iter_mut().zip(from.rotation_rad.iter().zip(to.rotation_rad.iter())) {
        *r = a + (b - a) * t;
    }
    let center = from.center_m + (to.center_m - from.center_m) * t;
    Pose { center_m: reach.project(&center), rotation_rad }
}

/// Where a positioner that slips half-way stops on the move `from` → `to`: every angle and the
/// centre half-way, the centre projected onto the rod's reach (a rod is only where it reaches).
pub fn half_way_pose(reach: &crate::constraints::RodReach, from: &Pose, to: &Pose) -> Pose {
    lerp_pose(from, to, 0.5, &reach.tilted())
}

/// Whether every point keeps [`POSE_CLEARANCE_M`] in front of the surface at `pose`.
pub fn clear_of_points(pose: &Pose, points_m: &[Vec3]) -> bool {
    let normal = normal_of(pose.rotation_rad);
    finite3(&pose.center_m)
        && finite3(&normal)
        && points_m.iter().all(|p| {
            let margin = front_margin_m(&pose.center_m, &normal, p);
            margin >= POSE_CLEARANCE_M && margin.is_finite()
        })
}

/// Whether the half-way pose of the move `from` → `to` ([`half_way_pose`]) keeps every point
/// clear. The endpoints being clear does not imply it: the normal turns while the centre
/// moves, so a point in front of both planes can be behind the one in between (F4,
/// docs/campaigns.md). A move of nothing is clear when its pose is.
pub(crate) fn half_way_clear(from: &Pose, to: &Pose, points_m: &[Vec3], reach: &TiltedReach<'_>) -> bool {
    from == to || clear_of_points(&lerp_pose(from, to, 0.5, reach), points_m)
}

/// Halvings of the centre's move when it is longer than the per-update step: the step kept is
/// within 2^-12 of the move short of the longest (< 1 mm on the shipped rod). Each costs about
/// 425 instructions on the Cortex-M4, so 12 rather than 20 keep a site controller's 6DMA slot
/// within the 1 ms budget whatever its weights (docs/results.md).
pub const STEP_BISECTIONS: usize = 12;

/// Halvings of the pose path when the shortened pose would leave a point behind the surface:
/// the fraction kept is within 1/256 of the move short of the largest. Each is an admissibility
/// test (three `sincosf`, the rod, every point), about 875 instructions on the Cortex-M4.
pub const POSE_BISECTIONS: usize = 8;

/// Shields a proposed 6DMA pose (taken every T_r slots) given the current pose, the element
/// layout and every point that must stay in front (UAVs and targets).
///
/// Rotation is clamped per axis to the step and absolute limits; the centre is projected onto
/// the rod's reachable set; if the step is too long or a point would fall behind the
/// surface, the change is shortened by bisection along the path from the current pose (which
/// is admissible), [`POSE_BISECTIONS`] halvings at most; the current pose is the fallback. The pose half-way
/// along the chosen move (where a slipping positioner stops) must keep every point clear too,
/// else the current pose is kept ([`ShieldReport::PATH_LIMITED`]).
pub fn shield_pose<const N: usize>(
    limits: &Limits,
    current: &Pose,
    proposed: &Pose,
    elements_local_m: &[[f32; 3]; N],
    points_m: &[Vec3],
) -> (Pose, ShieldReport) {
    let mut report = ShieldReport::default();
    // The admissibility tests need only the normal (the element layout is rigid: spacing
    // never changes with the pose), so none of them builds the matrix or the offsets.
    let _ = elements_local_m;
    // Every candidate is tested against the same tilt limit: its sin and cos once.
    let reach = limits.reach.tilted();
    let admissible = |pose: &Pose| check_pose_tilted(current, pose, &normal_of(pose.rotation_rad), points_m, limits, &reach).is_none();
    if !current.is_finite() || !admissible(current) {
        report.set(ShieldReport::STATE_INADMISSIBLE | ShieldReport::FALLBACK);
        return (*current, report);
    }
    if !proposed.is_finite() {
        report.set(ShieldReport::NON_FINITE_INPUT | ShieldReport::FALLBACK);
        return (*current, report);
    }

    let rot = &limits.rotation;
    let mut target = *proposed;
    for axis in 0..3 {
        let lo = max_f32(current.rotation_rad[axis] - rot.step_rad_max, rot.rest_rad[axis] - rot.abs_rad_max);
        let hi = min_f32(current.rotation_rad[axis] + rot.step_rad_max, rot.rest_rad[axis] + rot.abs_rad_max);
        let r = target.rotation_rad[axis];
        // lo ≤ hi holds because the current pose is admissible. With NaN limits both bounds
        // can be NaN (no bound known on this axis): hold the current angle, the one move that
        // needs no bound, rather than f32::clamp's panic.
        let clamped = clamp_checked(r, min_f32(lo, hi), max_f32(hi, lo)).unwrap_or(current.rotation_rad[axis]);
        if clamped != r {
            report.set(ShieldReport::ROTATION_CLAMPED);
        }
        target.rotation_rad[axis] = clamped;
    }
    let projected = reach.project(&target.center_m);
    if crate::geometry::norm(&(projected - target.center_m)) > 0.0 {
        report.set(ShieldReport::REACH_CLAMPED);
    }
    target.center_m = projected;
    if check_reach_tilted(&current.center_m, &target.center_m, &reach).is_some() {
        // Too long a step: shorten the move of the centre alone, keeping the rotation.
        report.set(ShieldReport::REACH_CLAMPED | ShieldReport::STEP_LIMITED);
        let goal = target.center_m;
        let (mut lo, mut hi) = (0.0f32, 1.0f32);
        target.center_m = current.center_m;
        for _ in 0..STEP_BISECTIONS {
            let mid = 0.5 * (lo + hi);
            let c = reach.project(&(current.center_m + (goal - current.center_m) * mid));
            if check_reach_tilted(&current.center_m, &c, &reach).is_none() {
                lo = mid;
                target.center_m = c;
            } else {
                hi = mid;
            }
        }
    }

    // A new pose also keeps every point at least POSE_CLEARANCE_M in front: a point left
    // exactly on the plane could never move again without rounding behind it.
    // `check_pose` and the clearance in one pass over the points: a finite margin of at least
    // the clearance is also the half-space test's (finite, ≥ 0), so the answer is the same.
    let clear = |pose: &Pose| {
        check_rotation(&current.rotation_rad, &pose.rotation_rad, &limits.rotation).is_none()
            && check_reach_tilted(&current.center_m, &pose.center_m, &reach).is_none()
            && clear_of_points(pose, points_m)
    };
    // The half-way pose is tested once, on the chosen pose, not on every bisection candidate
    // (budget): a move that fails it is dropped.
    let path_checked = |pose: Pose, mut report: ShieldReport| {
        if half_way_clear(current, &pose, points_m, &reach) {
            (pose, report)
        } else {
            report.set(ShieldReport::PATH_LIMITED | ShieldReport::FALLBACK);
            (*current, report)
        }
    };
    if clear(&target) {
        return path_checked(target, report);
    }
    report.set(ShieldReport::POSE_LIMITED);
    let (mut lo, mut hi) = (0.0f32, 1.0f32);
    let mut best = *current;
    for _ in 0..POSE_BISECTIONS {
        let mid = 0.5 * (lo + hi);
        let candidate = lerp_pose(current, &target, mid, &reach);
        if clear(&candidate) {
            lo = mid;
            best = candidate;
        } else {
            hi = mid;
        }
    }
    if lo == 0.0 {
        report.set(ShieldReport::FALLBACK);
        return (best, report);
    }
    path_checked(best, report)
}

/// Maximum-ratio transmission with equal power per UAV: `w_m ∝ conj(h_m)`. A UAV whose
/// channel is non-finite or zero gets a zero beam, and the others share P_max.
#[inline(never)]
pub fn mrt_beams<const N: usize, const M: usize>(h_uav: &[[C32; N]; M], power_w_max: f32) -> [[C32; N]; M] {
    let mut beams = [[C32::new(0.0, 0.0); N]; M];
    if M == 0 || !(power_w_max > 0.0) || !power_w_max.is_finite() {
        return beams;
    }
    mrt_into(beams.as_flattened_mut(), h_uav.as_flattened(), N, power_w_max);
    beams
}

/// [`mrt_beams`] on rows of `n` antennas, into zeroed `beams`. A fallback, so out of line on
/// slices with an opaque row length: rolled loops (flash).
#[cold]
#[inline(never)]
fn mrt_into(beams: &mut [C32], h_uav: &[C32], n: usize, power_w_max: f32) {
    let n = core::hint::black_box(n).max(1);
    let usable = |norm_sq: f32| norm_sq > 0.0 && norm_sq.is_finite();
    let norm_sq = |h: &[C32]| h.iter().map(|c| c.norm_sqr()).sum::<f32>();
    // Absent UAVs have zero rows (crate::presence): the power goes to the others.
    let served = h_uav.chunks_exact(n).filter(|h| usable(norm_sq(h))).count().max(1);
    let per_uav_w = power_w_max / served as f32 * (1.0 - 1e-6);
    for (w, h) in beams.chunks_exact_mut(n).zip(h_uav.chunks_exact(n)) {
        let norm_sq = norm_sq(h);
        if !usable(norm_sq) {
            continue;
        }
        let scale = crate::fpu::sqrtf(per_uav_w / norm_sq);
        for (wn, hn) in w.iter_mut().zip(h.iter()) {
            *wn = hn.conj() * scale;
        }
    }
}

/// Shields beams: non-finite → MRT fallback; above P_max → scaled onto it; verified.
pub fn shield_beams<const N: usize, const M: usize>(
    limits: &Limits,
    proposed: &[[C32; N]; M],
    h_uav: &[[C32; N]; M],
) -> ([[C32; N]; M], ShieldReport) {
    let mut report = ShieldReport::default();
    let p_max = limits.tx_power_w_max;
    let finite = proposed.as_flattened().iter().all(|c| c.re.is_finite() && c.im.is_finite());
    let mut beams = *proposed;
    if !finite {
        report.set(ShieldReport::NON_FINITE_INPUT | ShieldReport::FALLBACK);
        beams = mrt_beams(h_uav, p_max);
    } else {
        let power_w: f32 = crate::channel::tx_power_w(beams.as_flattened());
        if !power_w.is_finite() {
            // Finite entries whose squares overflow: treat like non-finite input.
            report.set(ShieldReport::NON_FINITE_INPUT | ShieldReport::FALLBACK);
            beams = mrt_beams(h_uav, p_max);
        } else if power_w > p_max {
            let scale = crate::fpu::sqrtf(p_max / power_w) * (1.0 - 1e-6);
            for c in beams.as_flattened_mut() {
                *c *= scale;
            }
            report.set(ShieldReport::POWER_SCALED);
        }
    }
    if check_tx_power(beams.as_flattened(), p_max).is_some() {
        report.set(ShieldReport::FALLBACK);
        beams = mrt_beams(h_uav, p_max);
        if check_tx_power(beams.as_flattened(), p_max).is_some() {
            beams = [[C32::new(0.0, 0.0); N]; M];
        }
    }
    (beams, report)
}

/// Squarings of the targets' Gram matrix for the sensing direction of [`guard_sensing`]:
/// `A^(2^k)·v` is 2^k power-iteration steps (64 here) for the price of k 4×4 products.
pub const GUARD_SQUARINGS: usize = 6;
/// Bisection steps on the blend weight of [`guard_sensing`] (x to 2⁻¹⁶); each is a handful of
/// scalar operations, because the blend's SNR and power are quadratic forms computed once.
pub const GUARD_BISECTIONS: usize = 16;

/// Mean over targets of the sensing SNR (eq. 20), linear, summed as `channel::slot_metrics`
/// sums it, so the guard and the plant agree on whether Γ_min is met.
fn sensing_snr_mean<const N: usize, const M: usize, const J: usize>(beams: &[[C32; N]; M], h_target: &[[C32; N]; J], noise_w: f32) -> f32 {
    let mut snr = [0.0f32; J];
    // Sizes are consistent by construction, so this cannot fail.
    let _ = crate::channel::sensing_snr_into(h_target.as_flattened(), beams.as_flattened(), N, noise_w, &mut snr);
    snr.iter().sum::<f32>() / J as f32
}

/// The unit direction `u` that maximises `Σ_j |h_j·u|²`: the principal eigenvector of the
/// Gram matrix `A[a][b] = Σ_j conj(h_j[a])·h_j[b]`, as `A^(2^k)` applied to the first
/// target's matched direction.
pub fn sensing_direction<const N: usize, const J: usize>(h_target: &[[C32; N]; J]) -> Option<[C32; N]> {
    let zero = C32::new(0.0, 0.0);
    let mut a = [[zero; N]; N];
    for h in h_target.iter() {
        for (r, row) in a.iter_mut().enumerate() {
            for (c, x) in row.iter_mut().enumerate() {
                *x += h[r].conj() * h[c];
            }
        }
    }
    // A is Hermitian bit for bit (conj(x)·y and conj(y)·x are exact conjugates in f32), and so
    // is every power: each squaring computes the upper triangle and mirrors it, the same bits
    // as the full product at 10 of 16 entries' cost.
    for _ in 0..GUARD_SQUARINGS {
        let mut sq = [[zero; N]; N];
        let mut peak = 0.0f32;
        for r in 0..N {
            for c in r..N {
                let mut acc = zero;
                for k in 0..N {
                    acc += a[r][k] * a[k][c];
                }
                sq[r][c] = acc;
                sq[c][r] = acc.conj();
                peak = max_f32(max_f32(peak, acc.re.abs()), acc.im.abs());
            }
        }
        // Rescaled each time: only the direction matters, and the powers would overflow.
        if !(peak > 0.0 && peak.is_finite()) {
            return None;
        }
        for (ar, sr) in a.iter_mut().zip(sq.iter()) {
            for (x, y) in ar.iter_mut().zip(sr.iter()) {
                *x = y / peak;
            }
        }
    }
    let mut v = [zero; N];
    for (r, x) in v.iter_mut().enumerate() {
        for (c, h0) in h_target.first()?.iter().enumerate() {
            *x += a[r][c] * h0.conj();
        }
    }
    let n = crate::fpu::sqrtf(v.iter().map(|c| c.norm_sqr()).sum::<f32>());
    if !(n > 0.0 && n.is_finite()) {
        return None;
    }
    v.iter_mut().for_each(|c| *c /= n);
    Some(v)
}

/// The largest mean sensing SNR (linear) that beams of total power `power_w` can give the
/// targets of `h_target`: all of it along their principal direction, so `power_w · λ_max /
/// (J · noise_w)` with λ_max the largest eigenvalue of the targets' Gram matrix. For J ≤ 3 that
/// is the J×J matrix `G[i][k] = h_i·conj(h_k)` (the same non-zero eigenvalues as the N×N one),
/// in closed form ([`largest_eigenvalue_3`]); for more targets, the Rayleigh quotient of
/// [`sensing_direction`]. 0 when the matrix is degenerate or the result not finite; infinite
/// without targets (nothing to sense).
pub fn sensing_capability<const N: usize, const J: usize>(h_target: &[[C32; N]; J], power_w: f32, noise_w: f32) -> f32 {
    if J == 0 {
        return f32::INFINITY;
    }
    let gain = if J <= 3 {
        let zero = C32::new(0.0, 0.0);
        let mut g = [[zero; 3]; 3];
        for i in 0..J {
            for k in i..J {
                let x = h_target[i].iter().zip(h_target[k].iter()).fold(zero, |acc, (a, b)| acc + a * b.conj());
                g[i][k] = x;
                g[k][i] = x.conj();
            }
        }
        largest_eigenvalue_3(&g)
    } else {
        match sensing_direction(h_target) {
            Some(u) => h_target.iter().map(|h| crate::channel::amplitude(h, &u).norm_sqr()).sum(),
            None => 0.0,
        }
    };
    let capability = power_w * gain / (J as f32 * noise_w);
    if capability.is_finite() && capability > 0.0 { capability } else { 0.0 }
}

/// The largest eigenvalue of a 3×3 Hermitian matrix `a`, from its characteristic cubic by the
/// trigonometric method (O. K. Smith, "Eigenvalues of a symmetric 3 × 3 matrix", CACM 4(4),
/// 1961): `λ = q + 2p·cos(acos(det(B)/2)/3)` with `q = tr(a)/3`, `p² = ‖a − qI‖²_F / 6` and
/// `B = (a − qI)/p`. One `acosf` and one `cosf` instead of a power iteration.
pub fn largest_eigenvalue_3(a: &[[C32; 3]; 3]) -> f32 {
    let (d0, d1, d2) = (a[0][0].re, a[1][1].re, a[2][2].re);
    let off = a[0][1].norm_sqr() + a[0][2].norm_sqr() + a[1][2].norm_sqr();
    let q = (d0 + d1 + d2) / 3.0;
    let (b0, b1, b2) = (d0 - q, d1 - q, d2 - q);
    let p = crate::fpu::sqrtf((b0 * b0 + b1 * b1 + b2 * b2 + 2.0 * off) / 6.0);
    if !(p > 0.0 && p.is_finite()) {
        // A multiple of the identity (or nonsense, which the caller turns into 0).
        return q;
    }
    // det(a − qI) of a Hermitian matrix, real: b0 b1 b2 + 2 Re(a01 a12 a20) − b0|a12|² − b1|a02|² − b2|a01|².
    let triple = (a[0][1] * a[1][2] * a[2][0]).re;
    let det = b0 * b1 * b2 + 2.0 * triple - b0 * a[1][2].norm_sqr() - b1 * a[0][2].norm_sqr() - b2 * a[0][1].norm_sqr();
    let r = (det / (2.0 * p * p * p)).clamp(-1.0, 1.0);
    q + 2.0 * p * libm::cosf(libm::acosf(r) / 3.0)
}

/// The sensing guard (constraint P1f is soft, so the hard-constraint shields leave it alone).
/// When `beams` give a mean sensing SNR below `gamma_min`, every beam is blended towards the
/// sensing direction `u` (in phase with its own component along `u`),
/// `w_i ← (1−x)·w_i + x·‖w_i‖·u·e^{jθ_i}`, and the set is rescaled to the power it had; x is
/// the smallest weight that meets Γ_min ([`GUARD_BISECTIONS`] steps), or 1 when none does (the
/// most sensing this power can give). Returns the beams and whether they changed; beams that
/// meet Γ_min, zero or non-finite beams, and scenarios without targets pass unchanged.
pub fn guard_sensing<const N: usize, const M: usize, const J: usize>(
    beams: &[[C32; N]; M],
    h_target: &[[C32; N]; J],
    noise_sense_w: f32,
    gamma_min: f32,
) -> ([[C32; N]; M], bool) {
    let (guarded, blend) = guard_sensing_blend(beams, h_target, None, noise_sense_w, gamma_min);
    (guarded, blend != Blend::Unchanged)
}

/// What the guard's blend did.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Blend {
    Unchanged,
    /// Blended to Γ_min.
    Met,
    /// Blended all the way, and still short of Γ_min.
    Short,
}

/// `direction`: the slot's [`sensing_direction`] when at hand (the same bits), else computed
/// here, and only when the guard has work.
fn guard_sensing_blend<const N: usize, const M: usize, const J: usize>(
    beams: &[[C32; N]; M],
    h_target: &[[C32; N]; J],
    direction: Option<&[C32; N]>,
    noise_sense_w: f32,
    gamma_min: f32,
) -> ([[C32; N]; M], Blend) {
    let Some(power_w) = guard_needed(beams, h_target, noise_sense_w, gamma_min) else { return (*beams, Blend::Unchanged) };
    let computed;
    let u = match direction {
        Some(u) => u,
        None => {
            computed = sensing_direction(h_target);
            match &computed {
                Some(u) => u,
                None => return (*beams, Blend::Unchanged),
            }
        }
    };
    blend_towards(beams, h_target, u, power_w, noise_sense_w, gamma_min)
}

/// [`guard_sensing`] that also serves the UAVs as well as it can when even full sensing
/// misses Γ_min (the pose cannot reach it; the optimiser's convention is then the beams closest
/// to Γ_min). Full sensing puts every beam along the sensing direction `u`, and on one
/// direction the sum rate is convex in the power split (each term is `log(σ² + g_k P) −
/// log(σ² + g_k (P − p_k))`), so its best is every watt on the one stream whose UAV gains most
/// along `u`, `g_k = |h_k·u|²`: the same covariance `P·u·uᴴ`, so the same sensing SNR, at the
/// best rate. `h_uav`'s zero rows (absent UAVs) never win; with no gain anywhere the blend stays.
/// `direction`: the slot's [`sensing_direction`] of `h_target` when the caller has it (the head
/// search does), which spares its Gram-matrix squarings; `None` computes it when needed.
/// In place (flash: no copies of the beams); returns whether the beams changed.
#[inline(never)]
pub fn guard_sensing_serving<const N: usize, const M: usize, const J: usize>(
    beams: &mut [[C32; N]; M],
    h_uav: &[[C32; N]; M],
    h_target: &[[C32; N]; J],
    direction: Option<&[C32; N]>,
    noise_sense_w: f32,
    gamma_min: f32,
) -> bool {
    let blend;
    (*beams, blend) = guard_sensing_blend(beams, h_target, direction, noise_sense_w, gamma_min);
    if blend == Blend::Short {
        serve_strongest(beams.as_flattened_mut(), h_uav.as_flattened(), N);
    }
    blend != Blend::Unchanged
}

/// Fully blended beams (every row along the sensing direction; `n` antennas per row) become
/// one stream of their whole power, on the row of the UAV that gains most along that
/// direction: each row is along it, so UAV k's gain is `|h_k·w_k|² / ‖w_k‖²` from its own row
/// (a row without power, as an absent UAV's, cannot win); with no gain anywhere they stay.
/// Slices with an opaque row length keep the loops rolled (flash). The host's heuristic
/// baseline calls it on its own full blend.
#[cold]
#[inline(never)]
pub fn serve_strongest(beams: &mut [C32], h_uav: &[C32], n: usize) {
    let n = core::hint::black_box(n).max(1);
    let (mut best, mut best_gain, mut best_w, mut power_w) = (usize::MAX, 0.0f32, 1.0f32, 0.0f32);
    for (k, (w, h)) in beams.chunks_exact(n).zip(h_uav.chunks_exact(n)).enumerate() {
        let p = crate::channel::tx_power_w(w);
        power_w += p;
        let g = crate::channel::amplitude(h, w).norm_sqr();
        // g / p > best_gain / best_w, without the divisions.
        if g * best_w > best_gain * p {
            (best, best_gain, best_w) = (k, g, p);
        }
    }
    if best == usize::MAX {
        return;
    }
    // The whole power on one row, a hair under it (f32 sums of the same power differ by ulps).
    let scale = crate::fpu::sqrtf(power_w / best_w) * (1.0 - 1e-5);
    for (k, w) in beams.chunks_exact_mut(n).enumerate() {
        let f = if k == best { scale } else { 0.0 };
        w.iter_mut().for_each(|c| *c *= f);
    }
}

/// [`guard_sensing`] along a sensing direction `u` already at hand (the slot's
/// [`sensing_direction`]): the same beams, bit for bit, without its Gram-matrix squarings.
pub fn guard_sensing_along<const N: usize, const M: usize, const J: usize>(
    beams: &[[C32; N]; M],
    h_target: &[[C32; N]; J],
    u: &[C32; N],
    noise_sense_w: f32,
    gamma_min: f32,
) -> ([[C32; N]; M], bool) {
    let (guarded, blend) = guard_sensing_blend(beams, h_target, Some(u), noise_sense_w, gamma_min);
    (guarded, blend != Blend::Unchanged)
}

/// The beams' power when the guard has work: they miss `gamma_min` and can be blended
/// (targets, finite power and noise); `None` when they pass unchanged.
#[inline(never)]
fn guard_needed<const N: usize, const M: usize, const J: usize>(
    beams: &[[C32; N]; M],
    h_target: &[[C32; N]; J],
    noise_sense_w: f32,
    gamma_min: f32,
) -> Option<f32> {
    let power_w = crate::channel::tx_power_w(beams.as_flattened());
    if J == 0 || !(power_w > 0.0 && power_w.is_finite()) || !(noise_sense_w > 0.0) || !gamma_min.is_finite() {
        return None;
    }
    (sensing_snr_mean(beams, h_target, noise_sense_w) < gamma_min).then_some(power_w)
}

/// The guard's blend along `u` (see [`guard_sensing`]) of beams with power `power_w`, and
/// whether it met Γ_min.
#[inline(never)]
fn blend_towards<const N: usize, const M: usize, const J: usize>(
    beams: &[[C32; N]; M],
    h_target: &[[C32; N]; J],
    u: &[C32; N],
    power_w: f32,
    noise_sense_w: f32,
    gamma_min: f32,
) -> ([[C32; N]; M], Blend) {
    let unchanged = (*beams, Blend::Unchanged);
    // Each beam's sensing part t_i: its norm along u, in phase with its own projection.
    let zero = C32::new(0.0, 0.0);
    let mut towards = [[zero; N]; M];
    // The blend's received power at the targets, Σ|h_j·(a·w + b·t)|², and its transmit power,
    // Σ‖a·w + b·t‖², are a²·X_ww + 2ab·X_wt + b²·X_tt: six sums, computed once.
    let (mut s_ww, mut s_wt, mut s_tt, mut p_wt) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
    for (t, w) in towards.iter_mut().zip(beams.iter()) {
        let norm = crate::fpu::sqrtf(w.iter().map(|c| c.norm_sqr()).sum::<f32>());
        let mut proj = zero;
        for (un, wn) in u.iter().zip(w.iter()) {
            proj += un.conj() * wn;
        }
        let mag = crate::fpu::sqrtf(proj.norm_sqr());
        let phase = if mag > 0.0 { proj / mag } else { C32::new(1.0, 0.0) };
        for (tn, un) in t.iter_mut().zip(u.iter()) {
            *tn = un * phase * norm;
        }
        p_wt += norm * mag;
        for h in h_target.iter() {
            let hw = crate::channel::amplitude(h, w);
            let ht = crate::channel::amplitude(h, t);
            s_ww += hw.norm_sqr();
            s_tt += ht.norm_sqr();
            s_wt += (hw.conj() * ht).re;
        }
    }
    // Mean SNR after the rescale to power_w of the blend (1 − x)·w + x·t (x ∈ [0, 1] spans the
    // same directions as √(1−ρ), √ρ, and needs no square root per step).
    let snr_of = |x: f32| -> f32 {
        let (a, b) = (1.0 - x, x);
        let received = a * a * s_ww + 2.0 * a * b * s_wt + b * b * s_tt;
        let sent = (a * a + b * b) * power_w + 2.0 * a * b * p_wt;
        if sent > 0.0 { received / sent * power_w / (noise_sense_w * J as f32) } else { 0.0 }
    };
    // A hair above Γ_min, so that other summation orders of the same SNR still meet it.
    let aim = gamma_min * (1.0 + 1e-4);
    let (mut lo, mut hi) = (0.0f32, 1.0f32);
    for _ in 0..GUARD_BISECTIONS {
        let mid = 0.5 * (lo + hi);
        if snr_of(mid) >= aim {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let (a, b) = (1.0 - hi, hi);
    let mut guarded = *beams;
    for (o, t) in guarded.iter_mut().zip(towards.iter()) {
        for (on, tn) in o.iter_mut().zip(t.iter()) {
            *on = *on * a + tn * b;
        }
    }
    let p = crate::channel::tx_power_w(guarded.as_flattened());
    if p > 0.0 && p.is_finite() {
        let k = crate::fpu::sqrtf(power_w / p) * (1.0 - 1e-6);
        guarded.as_flattened_mut().iter_mut().for_each(|c| *c *= k);
    }
    // Never trade a hard constraint for the soft one: the rescale must not exceed the power.
    if !(crate::channel::tx_power_w(guarded.as_flattened()) <= power_w)
        || !guarded.as_flattened().iter().all(|c| c.re.is_finite() && c.im.is_finite())
    {
        return unchanged;
    }
    // Bisection keeps hi = 1 exactly only when no weight met the aim.
    (guarded, if hi < 1.0 { Blend::Met } else { Blend::Short })
}

/// Beams with no UAV to serve ([`crate::presence`]: none in the system): the first stream
/// carries P_max along the sensing direction, the others are zero. Zero beams without targets
/// or with a degenerate target Gram matrix.
pub fn sensing_only_beams<const N: usize, const M: usize, const J: usize>(h_target: &[[C32; N]; J], power_w_max: f32) -> [[C32; N]; M] {
    let mut beams = [[C32::new(0.0, 0.0); N]; M];
    if J == 0 || M == 0 || !(power_w_max > 0.0 && power_w_max.is_finite()) {
        return beams;
    }
    if let Some(u) = sensing_direction(h_target) {
        let amplitude = crate::fpu::sqrtf(power_w_max * (1.0 - 1e-6));
        for (w, un) in beams[0].iter_mut().zip(u.iter()) {
            *w = un * amplitude;
        }
    }
    beams
}
