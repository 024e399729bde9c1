//! The simulator's half of a slot (feature `sim`): the plant ([`Env`]) produces what a
//! device would measure ([`SlotInput`]), the controller decides on it
//! ([`crate::controller::decide_pose`], [`crate::controller::decide_layer2`]), the plant
//! applies the commands; every constraint of (P1) is audited on what was commanded
//! ([`check_commanded`]), and the slot is written to the bit-exact trace ([`TraceWriter`]).
//! The firmware-sim, the firmware under QEMU, the trainer's evaluation and the Python package
//! all play episodes through [`run_slot`].

use core::fmt::{self, Write};

use crate::beam_head::BeamHead;
use crate::constraints::{
    ConstraintKind, Violation, advance_m, check_element_spacing, check_flight_area, check_half_space, check_reach, check_rotation,
    check_sensing_snr, check_tx_power, check_uav_spacing, check_uav_speed,
};
use crate::controller::STAGES;
use crate::controller::{
    Controller, ControllerState, Csi, CsiSource, ForwardPass, InferenceMode, InferenceStatus, InputReport, Layer2Decision, PoseDecision,
    SlotHooks, SlotInput, Stage, Tap, TelemetryStatus, UavFix, decide_layer2, decide_pose, scheme_name, sixdma_due,
};
use crate::cost::CostModel;
use crate::env::{Env, EnvError, Layer2Action, Layer2Command, Observation, SlotOutcome};
use crate::geometry::{Pose, Vec3};
use crate::mlp::Numeric;
use crate::scenario::*;

/// A 6DMA decision as it happened (the controller's [`PoseDecision`]).
pub type SixDmaRecord = PoseDecision;

/// The controller's audit of one slot: per constraint *checked* (index = [`ConstraintKind`]),
/// the worst violation, whose `kind` is that constraint or [`ConstraintKind::NonFinite`].
pub type SlotViolations = [Option<Violation>; ConstraintKind::COUNT];

/// Everything one slot read, decided and produced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlotRecord {
    /// Index k of the slot.
    pub slot: u32,
    /// The 6DMA decision, when this slot had one.
    pub sixdma: Option<SixDmaRecord>,
    /// Pose in force during the slot (after any 6DMA decision).
    pub pose: Pose,
    /// UAV positions at the start of the slot (the plant's truth).
    pub positions_m: [Vec3; UAVS],
    /// Layer-2 observations as the actors read them (after any tap).
    pub observation: Observation,
    /// Actor outputs (after any tap), before the shield.
    pub action: Layer2Action,
    /// How each UAV action was obtained (after any tap).
    pub status_uav: [InferenceStatus; UAVS],
    /// How the beam action was obtained (after any tap).
    pub status_beam: InferenceStatus,
    /// The shielded commands, after the sensing guard: what the actuators received.
    pub command: Layer2Command,
    /// UAV positions at the end of the slot under the commanded velocities.
    pub next_positions_m: [Vec3; UAVS],
    /// What the plant reported for the slot.
    pub outcome: SlotOutcome,
    /// The controller's audit: [`check_commanded`], and the sensing SNR on the outcome.
    pub violations: SlotViolations,
    /// What the controller made of its inputs (both phases of a 6DMA slot together).
    pub input: InputReport,
    /// The slot ran in safe mode (no actors: [`run_slot_safe_mode`]).
    pub safe_mode: bool,
    /// What the head search ran within the slot's allowance.
    pub search: crate::cost::SearchRun,
}

impl SlotRecord {
    /// Bit `k` set when a check reported a violation of kind `k`.
    pub fn violation_mask(&self) -> u16 {
        self.violations.iter().flatten().fold(0u16, |m, v| m | (1 << (v.kind as u16)))
    }
    /// Hard constraints the audit found broken this slot (must be zero).
    pub fn hard_violations(&self) -> u32 {
        self.violations.iter().flatten().filter(|v| v.kind.is_hard()).count() as u32
    }
    /// Actors whose output was replaced by the safe action this slot.
    pub fn inference_fallbacks(&self) -> u32 {
        let six = self.sixdma.map(|s| s.status != InferenceStatus::Ok).unwrap_or(false) as u32;
        // An agent the slot's budget left out is not a refused output (the trace shows `b`).
        let refused = |s: &InferenceStatus| !matches!(s, InferenceStatus::Ok | InferenceStatus::Absent | InferenceStatus::OverBudget);
        six + self.status_uav.iter().filter(|s| refused(s)).count() as u32 + refused(&self.status_beam) as u32
    }
}

/// Every constraint of (P1), plus flight area and rod reach, on what was commanded for a
/// slot: `previous` is the pose before the slot's 6DMA decision, `env` holds the pose in
/// force, the UAV positions at the start of the slot, and the targets. The sensing SNR
/// (soft) is checked on the outcome by [`run_slot`].
pub fn check_commanded(env: &Env, previous: &Pose, command: &Layer2Command, next_m: &[Vec3; UAVS]) -> SlotViolations {
    let s = env.scenario();
    let l = &s.limits;
    let array = env.array();
    let pose = env.pose();
    let mut v: SlotViolations = [None; ConstraintKind::COUNT];
    // Only the UAVs in the system (an absent one stays parked and is in no check).
    let active = env.active();
    let (now_m, n) = active.pack(env.uav_positions_m());
    let (next_m, _) = active.pack(next_m);
    let (velocity_mps, _) = active.pack(&command.velocity_mps);
    let (now_m, next_m, velocity_mps) = (&now_m[..n], &next_m[..n], &velocity_mps[..n]);
    v[ConstraintKind::UavSpacing as usize] = check_uav_spacing(next_m, l.uav_spacing_m_min);
    v[ConstraintKind::UavSpeed as usize] = check_uav_speed(velocity_mps, l.uav_speed_mps_max);
    v[ConstraintKind::ElementSpacing as usize] = check_element_spacing(&array.element_positions_m(), l.element_spacing_m_min);
    v[ConstraintKind::Rotation as usize] = check_rotation(&previous.rotation_rad, &pose.rotation_rad, &l.rotation);
    v[ConstraintKind::TxPower as usize] = check_tx_power(command.beams.as_flattened(), l.tx_power_w_max);
    // Every UAV where it starts and ends the slot, and every target, in front.
    let mut points = [Vec3::zeros(); 2 * UAVS + TARGETS];
    points[..n].copy_from_slice(now_m);
    points[n..2 * n].copy_from_slice(next_m);
    points[2 * n..2 * n + TARGETS].copy_from_slice(&s.targets_m);
    v[ConstraintKind::HalfSpace as usize] = check_half_space(&array.center_m, &array.normal, &points[..2 * n + TARGETS]);
    v[ConstraintKind::FlightArea as usize] = check_flight_area(next_m, &l.flight_area);
    v[ConstraintKind::Reach as usize] = check_reach(&previous.center_m, &pose.center_m, &l.reach);
    v
}

/// What the simulated device measures in the plant's current state: every fix fresh, the
/// encoder exact, the CSI (the plant's channels) when `with_csi`.
pub fn measure(env: &Env, with_csi: bool) -> SlotInput {
    let csi = with_csi.then(|| {
        let (uav, target) = env.channels();
        Csi { uav, target }
    });
    SlotInput {
        slot: env.slot(),
        uav: env.uav_positions_m().map(UavFix::fresh),
        pose: *env.pose(),
        csi,
        #[cfg(feature = "uav-presence")]
        active: env.active(),
    }
}

/// Plays one slot of Algorithm 1 with the controller's actors: the plant's measurements
/// ([`measure`], through [`Tap::Input`]) → [`decide_pose`] → the positioner moves
/// ([`Tap::Actuator`], [`Env::act_sixdma_commanded`]) → the encoder read again →
/// [`decide_layer2`] → [`check_commanded`] → [`Env::step_commanded`]; the sensing SNR is
/// checked on the outcome. `state` is the controller's, one per episode.
pub fn run_slot<P: ForwardPass, H: SlotHooks>(
    ctrl: &Controller<'_, P>,
    state: &mut ControllerState,
    env: &mut Env,
    hooks: &mut H,
) -> Result<SlotRecord, EnvError> {
    run_slot_with(Some(ctrl), state, env, hooks)
}

/// [`run_slot`] in safe mode (the blobs were refused): no actors, every agent's safe action.
pub fn run_slot_safe_mode<H: SlotHooks>(state: &mut ControllerState, env: &mut Env, hooks: &mut H) -> Result<SlotRecord, EnvError> {
    run_slot_with(None::<&Controller<'_, InferenceMode>>, state, env, hooks)
}

fn run_slot_with<P: ForwardPass, H: SlotHooks>(
    ctrl: Option<&Controller<'_, P>>,
    state: &mut ControllerState,
    env: &mut Env,
    hooks: &mut H,
) -> Result<SlotRecord, EnvError> {
    if env.done() {
        return Err(EnvError::Done);
    }
    let slot = env.slot();
    let previous = *env.pose();
    let due = ctrl.is_some() && sixdma_due(env.scenario(), slot);
    let mut input = measure(env, !due && hooks.csi_measured(slot));
    hooks.tap(slot, Tap::Input(&mut input));
    let sixdma = decide_pose(ctrl, env.scenario(), state, &input, hooks);
    if let Some(decision) = &sixdma {
        move_positioner(env, decision, hooks)?;
        // The encoder read after the move, and the CSI at the new pose.
        let after = measure(env, hooks.csi_measured(slot));
        input.pose = after.pose;
        input.csi = after.csi;
        hooks.tap(slot, Tap::Input(&mut input));
    }
    let layer2 = decide_layer2(ctrl, env.scenario(), state, &input, hooks);
    finish_slot(env, &previous, sixdma, &layer2, ctrl.is_none(), hooks)
}

/// The positioner takes a 6DMA command: what it reaches ([`Tap::Actuator`]) becomes the
/// plant's pose ([`Env::act_sixdma_commanded`], stage [`Stage::SixDmaApply`]).
pub fn move_positioner<H: SlotHooks>(env: &mut Env, decision: &PoseDecision, hooks: &mut H) -> Result<(), EnvError> {
    let mut applied = decision.command;
    // A hold reaches where the surface is (a disobeying positioner cannot do otherwise).
    if applied.hold {
        applied.pose = *env.pose();
    }
    hooks.tap(env.slot(), Tap::Actuator(&mut applied.pose));
    hooks.enter(Stage::SixDmaApply);
    let moved = env.act_sixdma_commanded(&applied);
    hooks.exit(Stage::SixDmaApply);
    moved.map(|_| ())
}

/// The rest of a slot once the controller has decided: the audit of the commands on the
/// plant's truth ([`check_commanded`], stage [`Stage::Check`]), the plant applies them
/// ([`Env::step_commanded`], stage [`Stage::Plant`]), the sensing SNR on the outcome.
/// `previous` is the pose before the slot's 6DMA decision.
pub fn finish_slot<H: SlotHooks>(
    env: &mut Env,
    previous: &Pose,
    sixdma: Option<PoseDecision>,
    layer2: &Layer2Decision,
    safe_mode: bool,
    hooks: &mut H,
) -> Result<SlotRecord, EnvError> {
    let slot = env.slot();
    let pose = *env.pose();
    let positions_m = *env.uav_positions_m();
    let command = layer2.command;
    hooks.enter(Stage::Check);
    let slot_s = env.scenario().limits.slot_s;
    let mut next_positions_m = positions_m;
    for (n, (p, v)) in next_positions_m.iter_mut().zip(positions_m.iter().zip(command.velocity_mps.iter())) {
        *n = advance_m(p, v, slot_s);
    }
    let mut violations = check_commanded(env, previous, &command, &next_positions_m);
    hooks.exit(Stage::Check);

    hooks.enter(Stage::Plant);
    let stepped = env.step_commanded(&command);
    hooks.exit(Stage::Plant);
    let outcome = stepped?;
    violations[ConstraintKind::SensingSnr as usize] =
        check_sensing_snr(outcome.metrics.sensing_snr_mean, env.scenario().limits.sensing_snr_min);
    let mut input = layer2.input;
    if let Some(d) = &sixdma {
        input.pose_mismatch |= d.input.pose_mismatch;
    }
    Ok(SlotRecord {
        slot: slot as u32,
        sixdma,
        pose,
        positions_m,
        observation: layer2.observation,
        action: layer2.action,
        status_uav: layer2.status_uav,
        status_beam: layer2.status_beam,
        command,
        next_positions_m,
        outcome,
        violations,
        input,
        safe_mode,
        search: layer2.search,
    })
}

/// A slot's priced instructions per stage ([`crate::cost`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SlotCost {
    /// Instructions per [`Stage::index`].
    pub insn: [u64; STAGES],
}

impl SlotCost {
    /// The observations, the agents' inference and the shields: what must fit the compute
    /// budget (what the budget timer times).
    pub fn controller_insn(&self) -> u64 {
        Stage::all().iter().filter(|s| s.is_controller()).map(|s| self.insn[s.index()]).sum()
    }
}

/// The layer-2 shield of a record ([`CostModel::shield_layer2`]).
fn priced_shield(model: &CostModel, rec: &SlotRecord) -> u64 {
    let short = rec.violations[ConstraintKind::SensingSnr as usize].is_some();
    model.shield_layer2(&rec.command, short, rec.search)
}

/// A safe-mode slot (refused blobs), priced: no actors and no pose decisions, only the
/// observations and the layer-2 shield on the safe actions (MRT beams through the guard,
/// hover).
pub fn price_safe_mode(model: &CostModel, rec: &SlotRecord) -> SlotCost {
    let mut insn = [0u64; STAGES];
    insn[Stage::Observe.index()] = model.observe(false);
    insn[Stage::Shield.index()] = priced_shield(model, rec);
    SlotCost { insn }
}

/// Instructions of every stage the record executed (indexed by [`Stage::index`]), as `model`
/// prices them; plant and audit stages are not priced (they are not flight code). `layout`
/// is the controller's observation layout: a site controller's (layout 4) 6DMA slots run the
/// pose sensing guard.
pub fn price_slot(
    model: &CostModel,
    rec: &SlotRecord,
    mode: InferenceMode,
    storage: &[Numeric; UAVS + 2],
    head: BeamHead,
    layout: UavLayout,
) -> SlotCost {
    let mut insn = [0u64; STAGES];
    for m in 0..UAVS {
        // An absent UAV's actor does not run (issue 23).
        if !matches!(rec.status_uav[m], InferenceStatus::Absent | InferenceStatus::OverBudget) {
            insn[Stage::UavAgent(m as u8).index()] = model.actor(UavActor::SHAPES, mode, storage[m]);
        }
    }
    if rec.status_beam != InferenceStatus::OverBudget {
        insn[Stage::BeamAgent.index()] = model.beam_agent(mode, storage[UAVS], head);
    }
    insn[Stage::Observe.index()] = model.observe(layout == UavLayout::Station);
    insn[Stage::Shield.index()] = priced_shield(model, rec);
    if let Some(six) = &rec.sixdma {
        let [observe, agent, shield] =
            model.pose_half(six.command.shield, six.kept_plan(), six.status != InferenceStatus::Planned, mode, storage[UAVS + 1], layout);
        insn[Stage::SixDmaObserve.index()] = observe;
        insn[Stage::SixDmaAgent.index()] = agent;
        insn[Stage::SixDmaShield.index()] = shield;
    }
    SlotCost { insn }
}

/// Totals of a run, from the controller's own audit (not the environment's counters).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct RunSummary {
    /// Episodes closed with [`RunSummary::finish_episode`].
    pub episodes: u32,
    /// Slots recorded.
    pub slots: u32,
    /// Violations by the kind the checks reported (index = [`ConstraintKind`]).
    pub violations: [u32; ConstraintKind::COUNT],
    /// UAVs farther than the arrival tolerance from their end point when an episode ended.
    pub destination_misses: u32,
    /// Actor outputs replaced by the safe action.
    pub inference_fallbacks: u32,
    /// Slots in which the shield changed a layer-2 proposal, plus 6DMA decisions it changed.
    pub shield_interventions: u32,
    /// Σ over slots of R_total (bit/s/Hz).
    pub sum_rate_total: f32,
    /// The controller's responses to missing or bad inputs.
    pub responses: Responses,
}

/// How often the controller answered a missing or bad input (docs/integration.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Responses {
    /// UAV-slots flown on a dead-reckoned position ([`TelemetryStatus::DeadReckoned`]).
    pub dead_reckoned: u32,
    /// UAV-slots held in hover for want of telemetry ([`TelemetryStatus::Held`]).
    pub held: u32,
    /// UAV-slots whose fresh fix failed the telemetry gate and was dead-reckoned instead
    /// ([`TelemetryStatus::Rejected`]).
    pub fixes_rejected: u32,
    /// UAV-slots held in hover on a disputed fix, with the position it displaced kept as a
    /// hypothesis ([`TelemetryStatus::Disputed`]).
    pub disputed: u32,
    /// CSI rows refused (NaN or infinite) and computed from the positions instead.
    pub csi_rows_repaired: u32,
    /// Slots whose encoder disagreed with the last pose command.
    pub pose_mismatches: u32,
    /// 6DMA decisions whose shielded pose was replaced to be admissible from both the
    /// encoder's pose and the last command ([`ShieldReport::ENCODER_HEDGED`]).
    pub poses_hedged: u32,
    /// Slots run in safe mode (refused blobs).
    pub safe_mode_slots: u32,
}

impl Responses {
    /// Whether nothing was answered.
    pub fn is_empty(&self) -> bool {
        *self == Responses::default()
    }
    fn add(&mut self, o: &Responses) {
        self.dead_reckoned += o.dead_reckoned;
        self.held += o.held;
        self.fixes_rejected += o.fixes_rejected;
        self.disputed += o.disputed;
        self.csi_rows_repaired += o.csi_rows_repaired;
        self.pose_mismatches += o.pose_mismatches;
        self.poses_hedged += o.poses_hedged;
        self.safe_mode_slots += o.safe_mode_slots;
    }
}

impl RunSummary {
    /// Adds one slot's audit.
    pub fn record(&mut self, rec: &SlotRecord) {
        self.slots += 1;
        for v in rec.violations.iter().flatten() {
            self.violations[v.kind as usize] += 1;
        }
        self.inference_fallbacks += rec.inference_fallbacks();
        let c = &rec.command;
        self.shield_interventions += (c.shield_uav.intervened() || c.shield_beam.intervened()) as u32;
        self.shield_interventions += rec.sixdma.map(|s| s.command.shield.intervened()).unwrap_or(false) as u32;
        self.sum_rate_total += rec.outcome.metrics.sum_rate_bps_hz;
        let r = &mut self.responses;
        for t in rec.input.telemetry.iter() {
            r.dead_reckoned += (*t == TelemetryStatus::DeadReckoned) as u32;
            r.held += (*t == TelemetryStatus::Held) as u32;
            r.fixes_rejected += (*t == TelemetryStatus::Rejected) as u32;
            r.disputed += (*t == TelemetryStatus::Disputed) as u32;
        }
        if let CsiSource::Repaired { rows } = rec.input.csi {
            r.csi_rows_repaired += rows as u32;
        }
        r.pose_mismatches += rec.input.pose_mismatch as u32;
        r.poses_hedged += rec.sixdma.is_some_and(|d| d.command.shield.has(crate::shield::ShieldReport::ENCODER_HEDGED)) as u32;
        r.safe_mode_slots += rec.safe_mode as u32;
    }

    /// Closes an episode: the destination check on the final positions.
    pub fn finish_episode(&mut self, env: &Env) {
        self.episodes += 1;
        let s = env.scenario();
        for (p, end) in env.uav_positions_m().iter().zip(s.uav_end_m.iter()) {
            if !crate::constraints::arrived(p, end, s.arrival_tolerance_m) {
                self.destination_misses += 1;
            }
        }
    }

    /// Adds another summary's totals to this one.
    pub fn add(&mut self, other: &RunSummary) {
        self.episodes += other.episodes;
        self.slots += other.slots;
        for (a, b) in self.violations.iter_mut().zip(other.violations.iter()) {
            *a += b;
        }
        self.destination_misses += other.destination_misses;
        self.inference_fallbacks += other.inference_fallbacks;
        self.shield_interventions += other.shield_interventions;
        self.sum_rate_total += other.sum_rate_total;
        self.responses.add(&other.responses);
    }

    /// Hard-constraint violations over the run (must be zero).
    pub fn hard_violations(&self) -> u32 {
        ConstraintKind::hard_total(&self.violations)
    }
    /// Slots whose mean sensing SNR fell below Γ_min.
    pub fn sensing_shortfall_slots(&self) -> u32 {
        self.violations[ConstraintKind::SensingSnr as usize]
    }
    /// Mean R_total per slot in bit/s/Hz (0 with no slots).
    pub fn mean_sum_rate_bps_hz(&self) -> f32 {
        crate::constraints::per_slot_mean(self.sum_rate_total, self.slots)
    }
}

/// Version of the trace text format (docs in firmware-sim/README.md).
pub const TRACE_VERSION: u32 = 1;

/// Writes the slot trace: one header line, one line per slot, one `end` line carrying the
/// FNV-1a 64 hash of every byte before it. Floats are their IEEE-754 bits in hex, so the
/// text is bit-exact; host and firmware print it with this same code.
pub struct TraceWriter<W: Write> {
    out: W,
    hash: crate::hash::Fnv1a64,
}

impl<W: Write> Write for TraceWriter<W> {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        self.hash.write(s.as_bytes());
        self.out.write_str(s)
    }
}

fn floats<W: Write>(w: &mut W, key: &str, xs: &[f32]) -> fmt::Result {
    write!(w, " {key}=")?;
    for (i, x) in xs.iter().enumerate() {
        if i > 0 {
            w.write_char(',')?;
        }
        write!(w, "{:08x}", x.to_bits())?;
    }
    Ok(())
}

fn vecs<W: Write>(w: &mut W, key: &str, vs: &[Vec3]) -> fmt::Result {
    write!(w, " {key}=")?;
    for (i, v) in vs.iter().enumerate() {
        if i > 0 {
            w.write_char(',')?;
        }
        write!(w, "{:08x},{:08x},{:08x}", v.x.to_bits(), v.y.to_bits(), v.z.to_bits())?;
    }
    Ok(())
}

fn pose_field<W: Write>(w: &mut W, key: &str, p: &Pose) -> fmt::Result {
    let c = p.center_m;
    let r = p.rotation_rad;
    floats(w, key, &[c.x, c.y, c.z, r[0], r[1], r[2]])
}

impl<W: Write> TraceWriter<W> {
    /// Wraps `out`; the hash starts empty.
    pub fn new(out: W) -> Self {
        Self { out, hash: crate::hash::Fnv1a64::new() }
    }
    /// FNV-1a 64 of everything written so far.
    pub fn hash(&self) -> u64 {
        self.hash.finish()
    }
    /// The underlying writer.
    pub fn into_inner(self) -> W {
        self.out
    }
    /// The underlying writer; what is written through it is not hashed.
    pub fn inner_mut(&mut self) -> &mut W {
        &mut self.out
    }

    /// `# sixdma-trace v1 numeric=… scheme=… seed=… fingerprint=… blobs=<CRC-32 ×6>`
    pub fn header<P: ForwardPass>(&mut self, ctrl: &Controller<'_, P>, seed: u64) -> fmt::Result {
        write!(
            self,
            "# sixdma-trace v{TRACE_VERSION} numeric={} scheme={} seed={seed} fingerprint={:016x} blobs=",
            ctrl.mode().name(),
            scheme_name(ctrl.scheme()),
            ctrl.fingerprint()
        )?;
        for (i, c) in ctrl.blob_crcs().iter().enumerate() {
            if i > 0 {
                self.write_char(',')?;
            }
            write!(self, "{c:08x}")?;
        }
        self.write_char('\n')
    }

    /// The header of a safe-mode run (refused blobs): `numeric=none scheme=none … blobs=refused`.
    pub fn header_safe_mode(&mut self, seed: u64) -> fmt::Result {
        writeln!(self, "# sixdma-trace v{TRACE_VERSION} numeric=none scheme=none seed={seed} fingerprint={FINGERPRINT:016x} blobs=refused")
    }

    /// One slot, one line (field order fixed; see firmware-sim/README.md).
    pub fn slot(&mut self, r: &SlotRecord) -> fmt::Result {
        write!(self, "k={}", r.slot)?;
        match &r.sixdma {
            Some(s) => {
                floats(self, "o6", &s.observation)?;
                floats(self, "a6", &s.action)?;
                write!(self, " i6={}", s.status.code())?;
                pose_field(self, "pose6", &s.command.pose)?;
                write!(self, " s6={:04x} bp={}", s.command.shield.0, s.command.blocking_proposed as u8)?;
            }
            None => self.write_str(" o6=- a6=- i6=- pose6=- s6=- bp=-")?,
        }
        pose_field(self, "pose", &r.pose)?;
        vecs(self, "p", &r.positions_m)?;
        floats(self, "ou", r.observation.uav.as_flattened())?;
        floats(self, "ob", &r.observation.beam)?;
        floats(self, "au", r.action.uav.as_flattened())?;
        floats(self, "ab", &r.action.beam)?;
        self.write_str(" iu=")?;
        for s in r.status_uav.iter() {
            self.write_char(s.code())?;
        }
        write!(self, " ib={}", r.status_beam.code())?;
        let c = &r.command;
        vecs(self, "v", &c.velocity_mps)?;
        write!(self, " w=")?;
        for (i, b) in c.beams.as_flattened().iter().enumerate() {
            if i > 0 {
                self.write_char(',')?;
            }
            write!(self, "{:08x},{:08x}", b.re.to_bits(), b.im.to_bits())?;
        }
        write!(self, " su={:04x} sb={:04x} cp=", c.shield_uav.0, c.shield_beam.0)?;
        for p in c.collision_proposed.iter() {
            self.write_char(if *p { '1' } else { '0' })?;
        }
        vecs(self, "q", &r.next_positions_m)?;
        let m = &r.outcome.metrics;
        floats(self, "sinr", &m.sinr)?;
        floats(self, "rate", &m.rate_bps_hz)?;
        floats(self, "snr", &m.sensing_snr)?;
        floats(self, "sum", &[m.sum_rate_bps_hz, m.sensing_snr_mean, m.tx_power_w])?;
        floats(self, "ru", &r.outcome.reward_uav)?;
        floats(self, "rb", &[r.outcome.reward_beam])?;
        match r.outcome.reward_sixdma {
            Some(x) => floats(self, "r6", &[x])?,
            None => self.write_str(" r6=-")?,
        }
        write!(self, " viol={:04x} done={}", r.violation_mask(), r.outcome.done as u8)?;
        if !r.input.is_plain() {
            // Only where an input was missing or bad: `in=<telemetry per UAV>,<csi>,<encoder>`.
            self.write_str(" in=")?;
            for t in r.input.telemetry.iter() {
                self.write_char(t.code())?;
            }
            match r.input.csi {
                CsiSource::Computed => self.write_str(",.")?,
                CsiSource::Measured => self.write_str(",m")?,
                CsiSource::Repaired { rows } => write!(self, ",r{rows}")?,
            }
            self.write_str(if r.input.pose_mismatch { ",p" } else { ",." })?;
        }
        self.write_char('\n')
    }

    /// `end slots=… hard=… viol=<count per kind> short=… miss=… fallback=… shield=… rate=<bits> [responses=…] hash=<FNV of all before>`
    pub fn end(&mut self, s: &RunSummary) -> fmt::Result {
        let hash = self.hash.finish();
        write!(self, "end slots={} hard={} viol=", s.slots, s.hard_violations())?;
        for (i, n) in s.violations.iter().enumerate() {
            if i > 0 {
                self.write_char(',')?;
            }
            write!(self, "{n}")?;
        }
        write!(
            self,
            " short={} miss={} fallback={} shield={} rate={:08x}",
            s.sensing_shortfall_slots(),
            s.destination_misses,
            s.inference_fallbacks,
            s.shield_interventions,
            s.sum_rate_total.to_bits()
        )?;
        if !s.responses.is_empty() {
            // Only where the controller answered a missing or bad input.
            let r = &s.responses;
            write!(
                self,
                " responses=dead_reckoned:{},held:{},fixes_rejected:{},csi_rows_repaired:{},pose_mismatches:{},poses_hedged:{},safe_mode_slots:{}",
                r.dead_reckoned, r.held, r.fixes_rejected, r.csi_rows_repaired, r.pose_mismatches, r.poses_hedged, r.safe_mode_slots
            )?;
        }
        writeln!(self, " hash={hash:016x}")
    }
}
