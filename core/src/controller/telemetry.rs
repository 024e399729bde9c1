//! The positions a slot decides on: each UAV's fix taken, disputed, dead-reckoned or held
//! (the telemetry gate, lost frames).

use crate::constraints::advance_m;
use crate::geometry::Vec3;
use crate::scenario::*;

use super::input::*;
use super::state::ControllerState;

pub(super) fn finite3(v: &Vec3) -> bool {
    v.x.is_finite() && v.y.is_finite() && v.z.is_finite()
}

/// The positions a slot decides on, per [`TelemetryStatus`].
pub(super) struct Resolved {
    pub(super) position_m: [Vec3; UAVS],
    pub(super) status: [TelemetryStatus; UAVS],
    pub(super) blind: [u32; UAVS],
    pub(super) other_m: [Option<Vec3>; UAVS],
}

impl Resolved {
    /// The other hypotheses of disputed fixes, packed at the front, and how many there are.
    pub(super) fn others(&self) -> ([Vec3; UAVS], usize) {
        let mut out = [Vec3::zeros(); UAVS];
        let mut n = 0;
        for p in self.other_m.iter().flatten() {
            out[n] = *p;
            n += 1;
        }
        (out, n)
    }
}

pub(super) fn resolve_telemetry(s: &Scenario, state: &ControllerState, input: &SlotInput) -> Resolved {
    let mut r =
        Resolved { position_m: [Vec3::zeros(); UAVS], status: [TelemetryStatus::Fresh; UAVS], blind: [0; UAVS], other_m: [None; UAVS] };
    let follows = state.last_slot.is_some_and(|k| k.checked_add(1) == Some(input.slot));
    // Slots the controller did not see since its last (a frame lost on the link): the UAVs
    // flew on without it, so its estimates are that many slots old.
    let skipped = state.last_slot.and_then(|k| input.slot.checked_sub(k + 1)).map_or(0, |g| g.min(u32::MAX as usize) as u32);
    for m in 0..UAVS {
        // An absent UAV's fix is ignored: it stands where it will join or where it left, the
        // points the pose keeps in front (a parked UAV's real position may be behind the
        // surface, and would wrongly rule out pose hypotheses: campaign finding F9).
        #[cfg(feature = "uav-presence")]
        if !input.active.contains(m) {
            r.position_m[m] = crate::slot::absent_point(s, input.slot, m);
            continue;
        }
        // An absent UAV has no history. One that joins after the first slot appears at its
        // nominal start (the plant holds it there; a device flies it there): its first fix is
        // gated against that point, as against a hover, so a glitch at the join is refused
        // (campaign finding F8, docs/campaigns.md).
        #[cfg(feature = "uav-presence")]
        if follows && input.active.contains(m) && !state.active.contains(m) {
            let mut joined = *state;
            joined.position_m[m] = s.uav_start_m[m];
            joined.velocity_mps[m] = Vec3::zeros();
            joined.blind_slots[m] = 0;
            joined.other_m[m] = None;
            (r.position_m[m], r.status[m], r.blind[m], r.other_m[m]) = resolve_uav(s, &joined, &input.uav[m], m, true);
            continue;
        }
        // No history at all (the first slot this state sees: after boot, or after its first
        // frames were lost on the link): the UAV is within the gate, widened by the slots since
        // the mission began, of its nominal start. A fix beyond that is impossible, and taking
        // it as the first estimate would fly the UAV on it; it is held at its start instead
        // (campaign finding F12, docs/campaigns.md).
        if state.last_slot.is_none() {
            let fix = &input.uav[m];
            let gate_m = telemetry_gate_m(&s.limits, input.slot.min(u32::MAX as usize) as u32);
            if fix.age_slots == 0 && finite3(&fix.position_m) && (fix.position_m - s.uav_start_m[m]).norm_squared() > gate_m * gate_m {
                (r.position_m[m], r.status[m], r.blind[m]) = (s.uav_start_m[m], TelemetryStatus::Held, MAX_DEAD_RECKONING_SLOTS + 1);
                continue;
            }
        }
        (r.position_m[m], r.status[m], r.blind[m], r.other_m[m]) = if skipped > 0 {
            resolve_after_gap(s, state, &input.uav[m], m, skipped)
        } else {
            resolve_uav(s, state, &input.uav[m], m, follows)
        };
    }
    r
}

/// A UAV's position after `skipped` slots the controller did not see (frames lost on the
/// link). Its estimate, and a disputed fix's other hypothesis, are the last ones moved one
/// slot by the velocity it commanded; the UAV may have flown `skipped` slots more unseen. A
/// fresh fix within the telemetry gate widened by those slots is taken (disputed still while
/// an other hypothesis lasts); one beyond it is disputed, with the estimate as the other
/// hypothesis, so the UAV hovers and the others keep clear of both. A dispute ends when a fix
/// lands within that gate of the other hypothesis. No fresh fix: the UAV is held at the
/// estimate.
#[inline(never)]
fn resolve_after_gap(
    s: &Scenario,
    state: &ControllerState,
    fix: &UavFix,
    m: usize,
    skipped: u32,
) -> (Vec3, TelemetryStatus, u32, Option<Vec3>) {
    let slot_s = s.limits.slot_s;
    let within = |a: &Vec3, b: &Vec3, gate_m: f32| (a - b).norm_squared() <= gate_m * gate_m;
    let reckoned = advance_m(&state.position_m[m], &state.velocity_mps[m], slot_s);
    let other = state.other_m[m].map(|p| advance_m(&p, &state.velocity_mps[m], slot_s));
    let blind = state.blind_slots[m].saturating_add(skipped);
    // The gate widened by the gap alone: the slots the UAV flew unseen.
    let gap_gate_m = telemetry_gate_m(&s.limits, skipped);
    if fix.age_slots == 0 && finite3(&fix.position_m) {
        if let Some(o) = other
            && within(&fix.position_m, &o, gap_gate_m)
        {
            return (fix.position_m, TelemetryStatus::Fresh, 0, None);
        }
        // Beyond that gate the fix may be a glitch or a drift nothing tells apart: disputed,
        // as a fix the widened gate of blind slots accepts (resolve_uav).
        let other = if within(&fix.position_m, &state.position_m[m], gap_gate_m) { other } else { other.or(Some(reckoned)) };
        let status = if other.is_some() { TelemetryStatus::Disputed } else { TelemetryStatus::Fresh };
        return (fix.position_m, status, 0, other);
    }
    let status = if other.is_some() { TelemetryStatus::Disputed } else { TelemetryStatus::Held };
    (reckoned, status, blind.max(MAX_DEAD_RECKONING_SLOTS + 1), other)
}

// Not inlined: one copy of the per-UAV rule, not one per unrolled UAV (flash).
#[inline(never)]
fn resolve_uav(s: &Scenario, state: &ControllerState, fix: &UavFix, m: usize, follows: bool) -> (Vec3, TelemetryStatus, u32, Option<Vec3>) {
    let slot_s = s.limits.slot_s;
    let within = |a: &Vec3, b: &Vec3, gate_m: f32| (a - b).norm_squared() <= gate_m * gate_m;
    let fresh_gate_m = telemetry_gate_m(&s.limits, 0);
    // The other hypothesis moves as the UAV was commanded (a disputed UAV hovers).
    let other = if follows { state.other_m[m].map(|p| advance_m(&p, &state.velocity_mps[m], slot_s)) } else { None };
    let mut rejected = false;
    if fix.age_slots == 0 && finite3(&fix.position_m) {
        if let Some(o) = other
            && within(&fix.position_m, &o, fresh_gate_m)
        {
            // The glitch is over: the fix agrees with the position it had displaced.
            return (fix.position_m, TelemetryStatus::Fresh, 0, None);
        }
        // Gated only against an estimate of the controller's own (a slot that follows).
        let gate_m = telemetry_gate_m(&s.limits, state.blind_slots[m]);
        if !follows || within(&fix.position_m, &state.position_m[m], gate_m) {
            // Accepted only because the gate had widened: the reckoned position stays a
            // hypothesis (the first one kept while a dispute lasts).
            let reckoned = advance_m(&state.position_m[m], &state.velocity_mps[m], slot_s);
            let disputed = follows && !within(&fix.position_m, &state.position_m[m], fresh_gate_m);
            let other = other.or(disputed.then_some(reckoned));
            let status = if other.is_some() { TelemetryStatus::Disputed } else { TelemetryStatus::Fresh };
            return (fix.position_m, status, 0, other);
        }
        rejected = true;
    }
    let mut blind = state.blind_slots[m].saturating_add(1);
    let (p, reckoned) = if follows {
        (advance_m(&state.position_m[m], &state.velocity_mps[m], s.limits.slot_s), true)
    } else if finite3(&fix.position_m) {
        (fix.position_m, false)
    } else {
        (s.uav_start_m[m], false)
    };
    if !reckoned {
        // A stale fix or the nominal start is no estimate of the controller's own: the UAV
        // stays held until a fresh fix, rather than flown on a reckoning from it (its first
        // frame lost on the link left the UAV where no estimate had it).
        blind = blind.max(MAX_DEAD_RECKONING_SLOTS + 1);
    }
    let status = match (reckoned && blind <= MAX_DEAD_RECKONING_SLOTS, rejected) {
        // A dispute outlives a blind slot: the UAV still hovers.
        _ if other.is_some() => TelemetryStatus::Disputed,
        (true, true) => TelemetryStatus::Rejected,
        (true, false) => TelemetryStatus::DeadReckoned,
        (false, _) => TelemetryStatus::Held,
    };
    (p, status, blind, other)
}
