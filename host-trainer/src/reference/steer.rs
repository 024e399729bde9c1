//! Steering primitives the heuristic baselines and the planner share: the rotation whose
//! normal points along a direction, and the UAV action that flies towards a goal.

use sixdma_core::geometry::Vec3;
use sixdma_core::scenario::{ACT_UAV, Scenario};

/// ARV `[θx, θy, 0]` whose normal `R·z` points along `dir` (θz = 0: `n = (sin θy cos θx,
/// −sin θx, cos θy cos θx)`).
pub fn rotation_towards(dir: &Vec3) -> [f32; 3] {
    let d = dir.normalize();
    [-(d.y.clamp(-1.0, 1.0)).asin(), d.x.atan2(d.z), 0.0]
}

/// A UAV action that flies from `p` towards `goal` at `speed_mps` (at most v_max, and no
/// further than the goal in one slot); hover at the goal.
pub fn uav_action_towards(s: &Scenario, p: &Vec3, goal: &Vec3, speed_mps: f32) -> [f32; ACT_UAV] {
    let d = goal - p;
    let v_max = s.limits.uav_speed_mps_max;
    let dist = d.norm();
    if dist < 1e-3 {
        return [0.0; ACT_UAV];
    }
    let speed = speed_mps.min(v_max).min(dist / s.slot_s());
    let u = d / dist;
    [u.x, u.y, u.z, 2.0 * speed / v_max - 1.0]
}
