//! 6DMA surface geometry (paper eqs. 3–9).
//!
//! Conventions (shared/NOTES.md §1): all three elementary rotations are *active,
//! right-handed, counter-clockwise positive* (the paper's printed `R_x` is the transpose of
//! that; we do not follow the misprint), composed as `R = Rz·Ry·Rx`. In the local frame the
//! elements lie in the x'y' plane and local +z' is the outward normal (boresight).

use nalgebra::{Matrix3, Vector3};

/// A point or direction in metres (global frame unless the name says local).
pub type Vec3 = Vector3<f32>;

/// `‖v‖`: nalgebra's `norm()` (the same sum of squares, the same correctly rounded root)
/// through [`crate::fpu::sqrtf`], the FPU's root on the Cortex-M4F.
#[inline(always)]
pub fn norm(v: &Vec3) -> f32 {
    crate::fpu::sqrtf(v.norm_squared())
}

/// A 3x3 rotation matrix.
pub type Mat3 = Matrix3<f32>;

/// Outward normal of the surface in its local frame.
pub const NORMAL_LOCAL: [f32; 3] = [0.0, 0.0, 1.0];

/// Default element layout: 2x2 grid on a 1 m square surface, 0.5 m pitch (= 4λ at λ = 0.125 m).
pub const LAYOUT_2X2_M: [[f32; 3]; 4] = [[-0.25, -0.25, 0.0], [0.25, -0.25, 0.0], [-0.25, 0.25, 0.0], [0.25, 0.25, 0.0]];

/// `R = Rz(θz)·Ry(θy)·Rx(θx)` for the array rotation vector `[θx, θy, θz]` in radians, in
/// closed form (each entry one product of sines and cosines, at most one sum), not as two
/// matrix products.
pub fn rotation_matrix(angles_rad: [f32; 3]) -> Mat3 {
    let [(sx, cx), (sy, cy), (sz, cz)] = angles_rad.map(crate::trig::sincosf);
    let n = normal_from_sincos([(sx, cx), (sy, cy), (sz, cz)]);
    Mat3::new(cz * cy, cz * sy * sx - sz * cx, n[0], sz * cy, sz * sy * sx + cz * cx, n[1], -sy, cy * sx, n[2])
}

/// The outward normal `R·ẑ'` (the third column of [`rotation_matrix`], the same bits) from
/// `(sin, cos)` of the three angles.
fn normal_from_sincos([(sx, cx), (sy, cy), (sz, cz)]: [(f32, f32); 3]) -> Vec3 {
    Vec3::new(cz * sy * cx + sz * sx, sz * sy * cx - cz * sx, cy * cx)
}

/// The outward normal `R·ẑ'` of a rotation vector alone: what the pose shield's admissibility
/// tests need, without the matrix and the element offsets. The same bits as
/// `PlacedArray::new(..).normal`.
pub fn normal_of(angles_rad: [f32; 3]) -> Vec3 {
    normal_from_sincos(angles_rad.map(crate::trig::sincosf))
}

/// Position of the surface centre and its array rotation vector.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Pose {
    /// Surface centre `p_a`, metres.
    pub center_m: Vec3,
    /// Array rotation vector `[θx, θy, θz]`.
    pub rotation_rad: [f32; 3],
}

impl Pose {
    /// Whether every coordinate and angle is finite.
    pub fn is_finite(&self) -> bool {
        self.center_m.iter().all(|v| v.is_finite()) && self.rotation_rad.iter().all(|v| v.is_finite())
    }
}

/// A surface pose with everything that depends on it precomputed: the rotation, the outward
/// normal and the rotated element offsets `R·p̄_n`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlacedArray<const N: usize> {
    /// Surface centre `p_a`.
    pub center_m: Vec3,
    /// `R = Rz·Ry·Rx` of the pose's rotation vector.
    pub rotation: Mat3,
    /// Outward unit normal `R·ẑ'` (boresight), global axes.
    pub normal: Vec3,
    /// `R·p̄_n`: element positions relative to the centre, global axes.
    pub offsets_m: [Vec3; N],
}

impl<const N: usize> PlacedArray<N> {
    /// Precomputes `pose` for the local element layout `elements_local_m` (p̄_n).
    pub fn new(pose: &Pose, elements_local_m: &[[f32; 3]; N]) -> Self {
        let rotation = rotation_matrix(pose.rotation_rad);
        // R·ẑ' is R's third column: taken, not multiplied (the same bits as `normal_of`).
        let normal = rotation.column(2).into_owned();
        let mut offsets_m = [Vec3::zeros(); N];
        for (o, p) in offsets_m.iter_mut().zip(elements_local_m.iter()) {
            *o = rotation * Vec3::from(*p);
        }
        Self { center_m: pose.center_m, rotation, normal, offsets_m }
    }

    /// Element positions `p_n = p_a + R·p̄_n` (eq. 9).
    pub fn element_positions_m(&self) -> [Vec3; N] {
        let mut out = self.offsets_m;
        for p in out.iter_mut() {
            *p += self.center_m;
        }
        out
    }

    /// Signed distance of `point_m` in front of the surface plane, `n·(p − p_a)`; the
    /// half-space constraint (P1h) holds when it is ≥ 0.
    pub fn front_margin_m(&self, point_m: &Vec3) -> f32 {
        front_margin_m(&self.center_m, &self.normal, point_m)
    }

    /// Smallest distance between two elements (constraint P1d compares it with λ/2).
    pub fn min_element_spacing_m(&self) -> f32 {
        min_pairwise_distance_m(&self.offsets_m)
    }
}

/// `n·(p − p_a)`.
pub fn front_margin_m(center_m: &Vec3, normal: &Vec3, point_m: &Vec3) -> f32 {
    normal.dot(&(point_m - center_m))
}

/// Smallest pairwise distance of a point set; `f32::INFINITY` for fewer than two points.
pub fn min_pairwise_distance_m(points_m: &[Vec3]) -> f32 {
    let mut best = f32::INFINITY;
    for (i, a) in points_m.iter().enumerate() {
        for b in points_m.iter().skip(i + 1) {
            let d = norm(&(a - b));
            // NaN compares false: make a NaN distance the minimum so it is never hidden.
            if !(d >= best) {
                best = d;
            }
        }
    }
    best
}
