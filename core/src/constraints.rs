//! The constraints of problem (P1) as checks that say which one failed and by how much.
//!
//! Every check is exact (no tolerance): the shield is what keeps commands strictly inside,
//! and it verifies its own output with these same functions.

use crate::channel::C32;
pub(crate) use crate::float::{max_f32, min_f32};
use crate::geometry::{Pose, Vec3, front_margin_m};

/// Which constraint failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum ConstraintKind {
    /// (P1b) pairwise UAV distance ≥ d_min. Excess in metres.
    UavSpacing = 0,
    /// (P1c) UAV speed ≤ v_max. Excess in m/s.
    UavSpeed = 1,
    /// (P1d) element spacing ≥ λ/2. Excess in metres.
    ElementSpacing = 2,
    /// (P1e) rotation within its limit. Excess in radians.
    Rotation = 3,
    /// (P1f) mean sensing SNR ≥ Γ_min (soft: reported, not enforced). Excess as linear SNR.
    SensingSnr = 4,
    /// (P1g) total transmit power ≤ P_max. Excess in watts.
    TxPower = 5,
    /// (P1h) every UAV and target in front of the surface. Excess in metres behind the plane.
    HalfSpace = 6,
    /// UAVs stay inside the flight area. Excess in metres outside.
    FlightArea = 7,
    /// The surface centre stays inside the rod's reachable set and its per-update step.
    /// Excess in metres.
    Reach = 8,
    /// A value that should be a number is NaN or infinite.
    NonFinite = 9,
}

impl ConstraintKind {
    /// Number of kinds: the length of per-kind tables.
    pub const COUNT: usize = 10;
    /// Every kind once, in discriminant order (`kind as usize` indexes per-kind tables).
    pub const ALL: [ConstraintKind; Self::COUNT] = [
        ConstraintKind::UavSpacing,
        ConstraintKind::UavSpeed,
        ConstraintKind::ElementSpacing,
        ConstraintKind::Rotation,
        ConstraintKind::SensingSnr,
        ConstraintKind::TxPower,
        ConstraintKind::HalfSpace,
        ConstraintKind::FlightArea,
        ConstraintKind::Reach,
        ConstraintKind::NonFinite,
    ];

    /// Hard constraints are enforced by the shield; only the sensing SNR is soft.
    pub fn is_hard(self) -> bool {
        !matches!(self, ConstraintKind::SensingSnr)
    }

    /// Hard violations in a per-kind count table (the rule both the plant's
    /// `EpisodeMetrics` and the controller's `RunSummary` report by).
    pub fn hard_total(counts: &[u32; Self::COUNT]) -> u32 {
        Self::ALL.iter().filter(|k| k.is_hard()).map(|k| counts[*k as usize]).sum()
    }

    /// Snake-case name, as the reports and the Python bindings write it.
    pub fn name(self) -> &'static str {
        match self {
            ConstraintKind::UavSpacing => "uav_spacing",
            ConstraintKind::UavSpeed => "uav_speed",
            ConstraintKind::ElementSpacing => "element_spacing",
            ConstraintKind::Rotation => "rotation",
            ConstraintKind::SensingSnr => "sensing_snr",
            ConstraintKind::TxPower => "tx_power",
            ConstraintKind::HalfSpace => "half_space",
            ConstraintKind::FlightArea => "flight_area",
            ConstraintKind::Reach => "reach",
            ConstraintKind::NonFinite => "non_finite",
        }
    }
}

// `ALL` lists every kind once, in discriminant order, so `kind as usize` indexes the
// per-kind tables (`[_; ConstraintKind::COUNT]`, the trace's `viol=` counts).
const _: () = {
    let mut i = 0;
    while i < ConstraintKind::COUNT {
        assert!(ConstraintKind::ALL[i] as usize == i, "ConstraintKind::ALL must be in discriminant order");
        i += 1;
    }
    assert!(ConstraintKind::NonFinite as usize + 1 == ConstraintKind::COUNT, "COUNT must count every kind");
};

/// A failed check: the worst offender of one constraint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Violation {
    /// Which constraint failed.
    pub kind: ConstraintKind,
    /// Index of the offending UAV, element, point or axis (first of a pair).
    pub index: u16,
    /// Second of a pair, else equal to `index`.
    pub other: u16,
    /// How far past the limit, in the unit of that constraint (see [`ConstraintKind`]).
    pub excess: f32,
}

impl Violation {
    fn new(kind: ConstraintKind, index: usize, other: usize, excess: f32) -> Self {
        Self { kind, index: index as u16, other: other as u16, excess }
    }
    fn non_finite(index: usize) -> Self {
        Self::new(ConstraintKind::NonFinite, index, index, f32::INFINITY)
    }
}

/// Keeps the worst violation seen so far.
fn worse(current: Option<Violation>, candidate: Violation) -> Option<Violation> {
    match current {
        Some(c) if c.kind == ConstraintKind::NonFinite || c.excess >= candidate.excess => Some(c),
        _ => Some(candidate),
    }
}

/// Every coordinate is a number (not NaN, not infinite). The crate's one copy.
/// Whether a UAV at `position_m` has arrived at `end_m` (the destination rule, checked at the
/// last slot).
pub fn arrived(position_m: &Vec3, end_m: &Vec3, tolerance_m: f32) -> bool {
    (position_m - end_m).norm() <= tolerance_m
}

/// Mean per slot of a running total; 0 before the first slot.
pub fn per_slot_mean(total: f32, slots: u32) -> f32 {
    if slots == 0 { 0.0 } else { total / slots as f32 }
}

pub(crate) fn finite3(v: &Vec3) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Relative margin around `m²` outside which the square-root comparisons below are decided
/// without the root: far wider than the roundings of `m²` and of the root (2⁻²⁴ each).
const SQRT_MARGIN: f32 = 1e-5;

/// `m²` when it is a positive normal float and `m ≥ 0` (the fast paths' condition).
#[inline(always)]
fn square_bound(m: f32) -> Option<f32> {
    let m2 = m * m;
    (m >= 0.0 && (f32::MIN_POSITIVE..=f32::MAX).contains(&m2)).then_some(m2)
}

/// `libm::sqrtf(s) >= m`, the same answer (NaN included), taking the root only when `s` is
/// within [`SQRT_MARGIN`] of `m²` (the Cortex-M4 has no `VSQRT` reachable from safe stable
/// Rust, and `libm::sqrtf` is ~40 instructions there). A correctly rounded root is monotone,
/// so `s ≥ m²(1+δ)` gives a root above `m` and `s ≤ m²(1−δ)` one below it.
#[inline(always)]
pub(crate) fn sqrt_ge(s: f32, m: f32) -> bool {
    sqrt_cmp(s, m, |root, m| root >= m)
}

/// `libm::sqrtf(s) > m`, decided like [`sqrt_ge`].
#[inline(always)]
pub(crate) fn sqrt_gt(s: f32, m: f32) -> bool {
    sqrt_cmp(s, m, |root, m| root > m)
}

/// `cmp(libm::sqrtf(s), m)` for `cmp` one of ≥, >: outside the margin both agree, so the
/// root is taken only inside it.
#[inline(always)]
fn sqrt_cmp(s: f32, m: f32, cmp: impl Fn(f32, f32) -> bool) -> bool {
    if let Some(m2) = square_bound(m) {
        if s >= m2 * (1.0 + SQRT_MARGIN) {
            return true;
        }
        if s <= m2 * (1.0 - SQRT_MARGIN) {
            return false;
        }
    }
    cmp(libm::sqrtf(s), m)
}

/// `libm::sqrtf(s) <= m`, decided like [`sqrt_ge`] (a negative `s` has a NaN root: false).
#[inline(always)]
pub(crate) fn sqrt_le(s: f32, m: f32) -> bool {
    if let Some(m2) = square_bound(m) {
        if s >= m2 * (1.0 + SQRT_MARGIN) {
            return false;
        }
        if s <= m2 * (1.0 - SQRT_MARGIN) && s >= 0.0 {
            return true;
        }
    }
    libm::sqrtf(s) <= m
}

/// `x.clamp(lo, hi)` when `lo ≤ hi` (neither NaN), else `None`: `f32::clamp` panics there, and
/// `Limits` is plain public data that only `Scenario::validate` checks. For valid bounds the
/// result is exactly `f32::clamp`'s.
#[inline]
pub(crate) fn clamp_checked(x: f32, lo: f32, hi: f32) -> Option<f32> {
    if lo <= hi { Some(x.clamp(lo, hi)) } else { None }
}

/// Axis-aligned box, e.g. the flight area with its altitude bounds.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Aabb {
    /// Lower corner.
    pub min_m: Vec3,
    /// Upper corner.
    pub max_m: Vec3,
}

impl Aabb {
    /// Whether `p` lies inside, faces included (false for a NaN coordinate).
    pub fn contains(&self, p: &Vec3) -> bool {
        (0..3).all(|i| p[i] >= self.min_m[i] && p[i] <= self.max_m[i])
    }
    /// Nearest point of the box. An axis whose bounds are empty (min > max) or NaN admits no
    /// point, and `contains` is false for every point: that coordinate is left as it is (finite
    /// stays finite) instead of `f32::clamp`'s panic, and the caller's `contains` check rejects
    /// the result.
    pub fn clamp(&self, p: &Vec3) -> Vec3 {
        let axis = |i: usize| clamp_checked(p[i], self.min_m[i], self.max_m[i]).unwrap_or(p[i]);
        Vec3::new(axis(0), axis(1), axis(2))
    }
    /// Largest distance by which `p` is outside (0 inside).
    pub fn outside_m(&self, p: &Vec3) -> f32 {
        let mut worst = 0.0f32;
        for i in 0..3 {
            worst = max_f32(max_f32(worst, self.min_m[i] - p[i]), p[i] - self.max_m[i]);
        }
        worst
    }
}

/// What θ_max bounds: the change per 6DMA update, the angle from the rest orientation, or
/// both. An unbounded side is `f32::INFINITY`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct RotationLimit {
    /// Largest change of each rotation angle per update.
    pub step_rad_max: f32,
    /// Largest deviation of each angle from `rest_rad`.
    pub abs_rad_max: f32,
    /// Rest orientation (array rotation vector) the absolute bound is measured from.
    pub rest_rad: [f32; 3],
}

/// Rod model of the 6DMA positioner: the surface centre sits at the tip of a rod hinged at
/// `pivot_m`; the rod may tilt by up to `tilt_rad_max` from `axis` (any azimuth) and extend
/// between `length_m_min` and `length_m_max`. Each update moves the centre by at most
/// `step_m_max`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct RodReach {
    /// Hinge point of the rod.
    pub pivot_m: Vec3,
    /// Unit vector of the rod at rest.
    pub axis: Vec3,
    /// Shortest rod length.
    pub length_m_min: f32,
    /// Longest rod length.
    pub length_m_max: f32,
    /// Largest angle between the rod and `axis`.
    pub tilt_rad_max: f32,
    /// Largest move of the surface centre per 6DMA update.
    pub step_m_max: f32,
}

/// Mechanical tolerance of the reachable set. A fixed-length rod's sphere cannot be hit
/// exactly in floating point (nor by a real actuator), so points within 1 mm of the set count
/// as inside; `acos` near 1 is the other source of a few tenths of a millimetre.
pub const REACH_TOLERANCE_M: f32 = 1e-3;

impl RodReach {
    /// How far `center_m` lies outside the reachable set (0 inside, within
    /// [`REACH_TOLERANCE_M`]), in metres.
    pub fn outside_m(&self, center_m: &Vec3) -> f32 {
        self.tilted().outside_m(center_m)
    }

    /// Nearest reachable point (radial clamp, then tilt clamp towards the axis).
    ///
    /// An empty or NaN length interval (`!(length_m_min <= length_m_max)`) has no reachable
    /// point: the result is then a NaN point, which every check rejects (the pose shield keeps
    /// the current centre), rather than a point the rod cannot be shown to reach.
    pub fn project(&self, center_m: &Vec3) -> Vec3 {
        self.tilted().project(center_m)
    }

    /// This reach with `(sin, cos)` of its tilt limit computed once.
    pub(crate) fn tilted(&self) -> TiltedReach<'_> {
        let (sin, cos) = crate::trig::sincosf(self.tilt_rad_max);
        TiltedReach { reach: self, tilt_sin: sin, tilt_cos: cos }
    }
}

/// A [`RodReach`] with `(sin, cos)` of its tilt limit at hand: the pose shield tests up to 37
/// candidate centres per call against the same limit, so it computes them once (the same
/// bits as computing them per test).
#[derive(Clone, Copy, Debug)]
pub(crate) struct TiltedReach<'a> {
    pub(crate) reach: &'a RodReach,
    tilt_sin: f32,
    tilt_cos: f32,
}

impl TiltedReach<'_> {
    /// [`RodReach::outside_m`].
    pub(crate) fn outside_m(&self, center_m: &Vec3) -> f32 {
        max_f32(self.outside_exact_m(center_m) - REACH_TOLERANCE_M, 0.0)
    }

    fn outside_exact_m(&self, center_m: &Vec3) -> f32 {
        let reach = self.reach;
        let v = center_m - reach.pivot_m;
        let r = crate::geometry::norm(&v);
        let radial = max_f32(max_f32(reach.length_m_min - r, r - reach.length_m_max), 0.0);
        if r <= 0.0 {
            return radial;
        }
        let cos_tilt = (v.dot(&reach.axis) / r).clamp(-1.0, 1.0);
        // Within the tilt limit (acos is decreasing): no arc, and no acosf.
        if cos_tilt >= self.tilt_cos {
            return radial;
        }
        let tilt = libm::acosf(cos_tilt);
        // Arc length past the tilt limit at this radius.
        let angular = max_f32((tilt - reach.tilt_rad_max) * r, 0.0);
        max_f32(radial, angular)
    }

    /// [`RodReach::project`].
    pub(crate) fn project(&self, center_m: &Vec3) -> Vec3 {
        let reach = self.reach;
        if !(reach.length_m_min <= reach.length_m_max) {
            return Vec3::repeat(f32::NAN);
        }
        let v = center_m - reach.pivot_m;
        let r = crate::geometry::norm(&v);
        let dir = if r > 1e-9 && finite3(&v) { v / r } else { reach.axis };
        let cos_tilt = dir.dot(&reach.axis).clamp(-1.0, 1.0);
        // tilt > tilt_max as cos(tilt) < cos(tilt_max) (acos is decreasing): no acosf.
        let (s, c) = (self.tilt_sin, self.tilt_cos);
        let dir = if cos_tilt < c {
            let perp = dir - reach.axis * cos_tilt;
            let pn = perp.norm();
            let perp = if pn > 1e-9 { perp / pn } else { any_perpendicular(&reach.axis) };
            reach.axis * c + perp * s
        } else {
            dir
        };
        let r = if r.is_finite() { r.clamp(reach.length_m_min, reach.length_m_max) } else { reach.length_m_min };
        reach.pivot_m + dir * r
    }
}

/// Some unit vector perpendicular to `v` (which must be non-zero).
pub fn any_perpendicular(v: &Vec3) -> Vec3 {
    let helper = if v.x.abs() < 0.9 { Vec3::x() } else { Vec3::y() };
    let p = v.cross(&helper);
    let n = p.norm();
    if n > 0.0 { p / n } else { Vec3::z() }
}

/// The bounds of problem (P1) the controller must respect.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Limits {
    /// Δt: duration of one slot.
    pub slot_s: f32,
    /// v_max of (P1c).
    pub uav_speed_mps_max: f32,
    /// d_min of (P1b).
    pub uav_spacing_m_min: f32,
    /// Where the UAVs may fly, altitude bounds included.
    pub flight_area: Aabb,
    /// P_max of (P1g).
    pub tx_power_w_max: f32,
    /// Γ_min as a linear ratio.
    pub sensing_snr_min: f32,
    /// λ/2 for (P1d).
    pub element_spacing_m_min: f32,
    /// θ_max of (P1e).
    pub rotation: RotationLimit,
    /// Reachable set of the surface centre.
    pub reach: RodReach,
}

/// Where a UAV is after flying `velocity_mps` for one slot. The plant and the shield both use
/// this, so what the shield checks is exactly what will happen.
#[inline]
pub fn advance_m(position_m: &Vec3, velocity_mps: &Vec3, slot_s: f32) -> Vec3 {
    position_m + velocity_mps * slot_s
}

/// (P1c) speeds of the commanded velocities.
pub fn check_uav_speed(velocities_mps: &[Vec3], speed_mps_max: f32) -> Option<Violation> {
    let mut worst = None;
    for (i, v) in velocities_mps.iter().enumerate() {
        if !finite3(v) {
            return Some(Violation::non_finite(i));
        }
        if sqrt_gt(v.norm_squared(), speed_mps_max) {
            let s = v.norm();
            worst = worse(worst, Violation::new(ConstraintKind::UavSpeed, i, i, s - speed_mps_max));
        }
    }
    worst
}

/// (P1b) pairwise UAV distances.
pub fn check_uav_spacing(positions_m: &[Vec3], spacing_m_min: f32) -> Option<Violation> {
    let mut worst = None;
    for (i, a) in positions_m.iter().enumerate() {
        if !finite3(a) {
            return Some(Violation::non_finite(i));
        }
        for (j, b) in positions_m.iter().enumerate().skip(i + 1) {
            if !sqrt_ge((a - b).norm_squared(), spacing_m_min) {
                let d = (a - b).norm();
                worst = worse(worst, Violation::new(ConstraintKind::UavSpacing, i, j, spacing_m_min - d));
            }
        }
    }
    worst
}

/// UAVs inside the flight area.
pub fn check_flight_area(positions_m: &[Vec3], area: &Aabb) -> Option<Violation> {
    let mut worst = None;
    for (i, p) in positions_m.iter().enumerate() {
        if !finite3(p) {
            return Some(Violation::non_finite(i));
        }
        if !area.contains(p) {
            worst = worse(worst, Violation::new(ConstraintKind::FlightArea, i, i, area.outside_m(p)));
        }
    }
    worst
}

/// (P1h) every point in front of the surface: `n·(p − p_a) ≥ 0`.
pub fn check_half_space(center_m: &Vec3, normal: &Vec3, points_m: &[Vec3]) -> Option<Violation> {
    if !finite3(center_m) || !finite3(normal) {
        return Some(Violation::non_finite(0));
    }
    let mut worst = None;
    for (i, p) in points_m.iter().enumerate() {
        let margin = front_margin_m(center_m, normal, p);
        if !margin.is_finite() {
            return Some(Violation::non_finite(i));
        }
        if margin < 0.0 {
            worst = worse(worst, Violation::new(ConstraintKind::HalfSpace, i, i, -margin));
        }
    }
    worst
}

/// (P1d) element spacing ≥ `spacing_m_min` (λ/2) for element positions.
pub fn check_element_spacing(element_positions_m: &[Vec3], spacing_m_min: f32) -> Option<Violation> {
    let mut worst = None;
    for (i, a) in element_positions_m.iter().enumerate() {
        for (j, b) in element_positions_m.iter().enumerate().skip(i + 1) {
            let d = (a - b).norm();
            if !d.is_finite() {
                return Some(Violation::non_finite(i));
            }
            if d < spacing_m_min {
                worst = worse(worst, Violation::new(ConstraintKind::ElementSpacing, i, j, spacing_m_min - d));
            }
        }
    }
    worst
}

/// (P1e) the new rotation against the previous one and the rest orientation.
pub fn check_rotation(previous: &[f32; 3], next: &[f32; 3], limit: &RotationLimit) -> Option<Violation> {
    let mut worst = None;
    for axis in 0..3 {
        if !next[axis].is_finite() || !previous[axis].is_finite() {
            return Some(Violation::non_finite(axis));
        }
        let step = libm::fabsf(next[axis] - previous[axis]) - limit.step_rad_max;
        let abs = libm::fabsf(next[axis] - limit.rest_rad[axis]) - limit.abs_rad_max;
        let excess = max_f32(step, abs);
        if excess > 0.0 {
            worst = worse(worst, Violation::new(ConstraintKind::Rotation, axis, axis, excess));
        }
    }
    worst
}

/// The new surface centre against the rod's reachable set and the per-update step.
pub fn check_reach(previous_m: &Vec3, next_m: &Vec3, reach: &RodReach) -> Option<Violation> {
    check_reach_tilted(previous_m, next_m, &reach.tilted())
}

/// [`check_reach`] with the tilt limit's `(sin, cos)` at hand.
pub(crate) fn check_reach_tilted(previous_m: &Vec3, next_m: &Vec3, tilted: &TiltedReach<'_>) -> Option<Violation> {
    let reach = tilted.reach;
    if !finite3(next_m) || !finite3(previous_m) {
        return Some(Violation::non_finite(0));
    }
    let outside = tilted.outside_m(next_m);
    // A step within the limit adds nothing to a finite `outside` (≥ 0): skip its root.
    let step_ok = outside.is_finite() && sqrt_le((next_m - previous_m).norm_squared(), reach.step_m_max);
    let excess = if step_ok { outside } else { max_f32(outside, (next_m - previous_m).norm() - reach.step_m_max) };
    (excess > 0.0).then(|| Violation::new(ConstraintKind::Reach, 0, 0, excess))
}

/// (P1g) total transmit power.
pub fn check_tx_power(beams: &[C32], power_w_max: f32) -> Option<Violation> {
    let mut total_w = 0.0f32;
    for (i, w) in beams.iter().enumerate() {
        if !(w.re.is_finite() && w.im.is_finite()) {
            return Some(Violation::non_finite(i));
        }
        total_w += w.norm_sqr();
    }
    if !total_w.is_finite() {
        return Some(Violation::non_finite(0));
    }
    (total_w > power_w_max).then(|| Violation::new(ConstraintKind::TxPower, 0, 0, total_w - power_w_max))
}

/// (P1f) mean sensing SNR (linear) against Γ_min (linear). Soft: the shield does not enforce it.
pub fn check_sensing_snr(snr_mean: f32, snr_min: f32) -> Option<Violation> {
    if !snr_mean.is_finite() {
        return Some(Violation::non_finite(0));
    }
    (snr_mean < snr_min).then(|| Violation::new(ConstraintKind::SensingSnr, 0, 0, snr_min - snr_mean))
}

/// A pose is admissible after `previous` when rotation, reach and half-space all hold.
pub fn check_pose(previous: &Pose, next: &Pose, normal: &Vec3, points_m: &[Vec3], limits: &Limits) -> Option<Violation> {
    check_pose_tilted(previous, next, normal, points_m, limits, &limits.reach.tilted())
}

/// [`check_pose`] with the tilt limit's `(sin, cos)` at hand (`tilted` is `limits.reach`'s).
pub(crate) fn check_pose_tilted(
    previous: &Pose,
    next: &Pose,
    normal: &Vec3,
    points_m: &[Vec3],
    limits: &Limits,
    tilted: &TiltedReach<'_>,
) -> Option<Violation> {
    check_rotation(&previous.rotation_rad, &next.rotation_rad, &limits.rotation)
        .or_else(|| check_reach_tilted(&previous.center_m, &next.center_m, tilted))
        .or_else(|| check_half_space(&next.center_m, normal, points_m))
}

#[cfg(test)]
mod fast_path_tests {
    use super::*;

    /// The root-free comparisons and the inline max/min give exactly the answers of the
    /// libm calls they replace, near the boundary, far from it, and for NaN, ±0 and ±inf.
    #[test]
    fn sqrt_comparisons_and_max_min_equal_the_libm_forms() {
        let specials = [0.0f32, -0.0, 1.0, -1.0, f32::NAN, f32::INFINITY, f32::NEG_INFINITY, f32::MIN_POSITIVE, 1e-30, 1e30, f32::MAX];
        let mut seed = 7u64;
        let mut next = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 40) as u32
        };
        for i in 0..200_000 {
            let m = if i % 10 == 0 { specials[(next() as usize) % specials.len()] } else { f32::from_bits(next() % 0x4780_0000) };
            let m2 = m * m;
            // Near m² (a few ulps either side), or anywhere.
            let s = match i % 3 {
                0 => f32::from_bits(m2.to_bits().wrapping_add(next() % 64).wrapping_sub(32)),
                1 => specials[(next() as usize) % specials.len()],
                _ => f32::from_bits(next()),
            };
            let r = libm::sqrtf(s);
            assert_eq!(sqrt_ge(s, m), r >= m, "ge s={s:e} m={m:e}");
            assert_eq!(sqrt_gt(s, m), r > m, "gt s={s:e} m={m:e}");
            assert_eq!(sqrt_le(s, m), r <= m, "le s={s:e} m={m:e}");
            // Bits, except a NaN's payload when both operands are NaN.
            let same = |a: f32, b: f32| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
            assert!(same(max_f32(s, m), libm::fmaxf(s, m)), "max {s:e} {m:e}");
            assert!(same(min_f32(s, m), libm::fminf(s, m)), "min {s:e} {m:e}");
        }
    }
}
