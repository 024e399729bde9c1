//! Hover stations (issue 22): the site's hover layout, and which UAV hovers at which of its
//! points on a given mission.
//!
//! The optimiser hovers the UAVs in a small pattern near the mast, whose shape (the angles
//! between the UAVs as the surface sees them) carries most of the sum rate. The pattern is a
//! property of the site, nearly the same for every mission; which UAV takes which point
//! depends on the mission. A decentralised UAV actor that sees only itself cannot agree with
//! the others on that, so the controller decides it in closed form and tells each UAV agent
//! its station (observation layout 4, [`crate::scenario::UavLayout::Station`]).
//!
//! The assignment minimises the longest route start → station → end over the UAVs (what
//! bounds the hover time of the worst-placed UAV), then the total route length. The M!
//! permutations are enumerated in lexicographic order and the first best one is kept, so the
//! result is deterministic. It depends on the scenario alone, so it is the same in every slot.

use crate::geometry::Vec3;

/// Next lexicographic permutation of `p` in place; false after the last one.
#[inline(never)]
fn next_permutation<const M: usize>(p: &mut [usize; M]) -> bool {
    let Some(i) = (1..M).rev().find(|&i| p[i - 1] < p[i]) else {
        return false;
    };
    let pivot = i - 1;
    // A j > pivot with p[j] > p[pivot] exists: p[i] is one.
    let j = (i..M).rev().find(|&j| p[j] > p[pivot]).unwrap_or(i);
    p.swap(pivot, j);
    p[i..].reverse();
    true
}

/// Station of each UAV: `layout[π(m)]` for the permutation π with the shortest longest route
/// `|start_m − layout[π(m)]| + |layout[π(m)] − end_m|`, then the shortest total. Where a
/// point is not finite the identity is returned.
// Out of line: inlined and unrolled it cost the firmware image kilobytes of flash.
#[inline(never)]
pub fn assign_stations<const M: usize>(layout: &[Vec3; M], start_m: &[Vec3; M], end_m: &[Vec3; M]) -> [Vec3; M] {
    let mut route_m = [[0.0f32; M]; M];
    for m in 0..M {
        for (k, station) in layout.iter().enumerate() {
            route_m[m][k] = crate::geometry::norm(&(start_m[m] - station)) + crate::geometry::norm(&(station - end_m[m]));
        }
    }
    if !route_m.as_flattened().iter().all(|d| d.is_finite()) {
        return *layout;
    }
    let mut perm: [usize; M] = core::array::from_fn(|i| i);
    let (mut best, mut best_cost) = (perm, (f32::INFINITY, f32::INFINITY));
    loop {
        let mut longest = 0.0f32;
        let mut total = 0.0f32;
        for (m, &k) in perm.iter().enumerate() {
            longest = crate::float::max_f32(longest, route_m[m][k]);
            total += route_m[m][k];
        }
        // Strictly better only: the first of equal permutations stays.
        if longest < best_cost.0 || (longest == best_cost.0 && total < best_cost.1) {
            (best, best_cost) = (perm, (longest, total));
        }
        if !next_permutation(&mut perm) {
            break;
        }
    }
    core::array::from_fn(|m| layout[best[m]])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn permutations_are_all_visited_once() {
        let mut p = [0usize, 1, 2, 3];
        let mut n = 1;
        while next_permutation(&mut p) {
            n += 1;
        }
        assert_eq!(n, 24);
        assert_eq!(p, [3, 2, 1, 0]);
    }

    #[test]
    fn each_uav_takes_the_station_on_its_way() {
        // Four missions crossing the mast from the four sides; the layout listed in an order
        // that is not theirs.
        let layout = [Vec3::new(0.0, 4.0, 0.0), Vec3::new(-4.0, 0.0, 0.0), Vec3::new(0.0, -4.0, 0.0), Vec3::new(4.0, 0.0, 0.0)];
        let start = [Vec3::new(100.0, 0.0, 0.0), Vec3::new(0.0, 100.0, 0.0), Vec3::new(-100.0, 0.0, 0.0), Vec3::new(0.0, -100.0, 0.0)];
        let end = start.map(|p| p * 1.5);
        let got = assign_stations(&layout, &start, &end);
        assert_eq!(got, [layout[3], layout[0], layout[1], layout[2]]);
    }

    #[test]
    fn the_longest_route_decides_before_the_total() {
        // UAV 0 far out, UAV 1 near: the near station goes to the far UAV even though the
        // total is the same either way round.
        let layout = [Vec3::new(10.0, 0.0, 0.0), Vec3::new(-10.0, 0.0, 0.0)];
        let start = [Vec3::new(100.0, 0.0, 0.0), Vec3::new(0.0, 0.0, 0.0)];
        let got = assign_stations(&layout, &start, &start);
        assert_eq!(got, layout);
        let swapped = assign_stations(&[layout[1], layout[0]], &start, &start);
        assert_eq!(swapped, layout);
    }

    #[test]
    fn nan_points_give_the_identity() {
        let layout = [Vec3::new(1.0, 0.0, 0.0), Vec3::new(2.0, 0.0, 0.0)];
        let start = [Vec3::new(f32::NAN, 0.0, 0.0), Vec3::new(0.0, 0.0, 0.0)];
        assert_eq!(assign_stations(&layout, &start, &start), layout);
    }
}
