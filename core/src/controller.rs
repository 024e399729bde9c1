//! The controller as flashed: weight blobs → actors → one slot of Algorithm 1 → shield →
//! commands, plus the bit-exact slot trace. The firmware binary and the host firmware
//! simulation both run exactly this code; only the plant ([`Env`]) and the probes differ.
//!
//! One slot ([`run_slot`]):
//! 1. if `k % T_r == 0`: 6DMA observation → 6DMA actor → [`Env::shield_sixdma`] →
//!    [`Env::act_sixdma_commanded`];
//! 2. layer-2 observation → the M UAV actors and the beam actor → the shield
//!    ([`Env::shield_layer2_with_channels`], on the slot's CSI);
//! 3. every constraint of (P1) checked on what was commanded ([`check_commanded`]);
//! 4. [`Env::step_commanded`] applies it; the sensing SNR is checked on the outcome.
//!
//! A refused observation (NaN or infinite) gives an all-NaN action, and so does an actor
//! whose output is not finite: the environment maps NaN to the shield's documented safe
//! action (hover, MRT at P_max/M, keep the pose). Nothing here panics or allocates.

use core::fmt::{self, Write};

use crate::C32;
use crate::beam_head::BeamHead;
use crate::blob::{self, AgentKind, BlobError, Scheme};
use crate::constraints::{
    ConstraintKind, Violation, advance_m, check_element_spacing, check_flight_area, check_half_space, check_reach, check_rotation,
    check_sensing_snr, check_tx_power, check_uav_spacing, check_uav_speed,
};
use crate::env::{Env, EnvError, Layer2Action, Layer2Command, Observation, SixDmaCommand, SlotOutcome};
use crate::geometry::{Pose, Vec3};
use crate::mlp::{Actor, Numeric, WeightLengthError};
use crate::scenario::*;
use crate::shield::ShieldReport;

/// Which forward pass the actors run (the storage format of the weights is the blob's own).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InferenceMode {
    /// [`Actor::forward_f32`].
    F32,
    /// [`Actor::forward_fixed_f32`]: Q16.16 inside, f32 at the boundary.
    Fixed,
}

impl InferenceMode {
    /// Lower-case name, as the trace header (`numeric=`) and the golden files write it.
    pub fn name(self) -> &'static str {
        match self {
            InferenceMode::F32 => "f32",
            InferenceMode::Fixed => "fixed",
        }
    }
}

/// Chooses the forward pass: [`InferenceMode`] at run time (the host), or [`F32Pass`] /
/// [`FixedPass`] at compile time, so a firmware image carries only the pass it runs (the
/// other one's code is dead and dropped: ~14 KB of flash).
pub trait ForwardPass: Copy {
    /// The forward pass to run.
    fn mode(&self) -> InferenceMode;
}

impl ForwardPass for InferenceMode {
    #[inline(always)]
    fn mode(&self) -> InferenceMode {
        *self
    }
}

/// [`InferenceMode::F32`], fixed at compile time.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct F32Pass;
impl ForwardPass for F32Pass {
    #[inline(always)]
    fn mode(&self) -> InferenceMode {
        InferenceMode::F32
    }
}

/// [`InferenceMode::Fixed`], fixed at compile time.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FixedPass;
impl ForwardPass for FixedPass {
    #[inline(always)]
    fn mode(&self) -> InferenceMode {
        InferenceMode::Fixed
    }
}

/// Lower-case name of a scheme ([`Scheme::name`]).
pub fn scheme_name(scheme: Scheme) -> &'static str {
    scheme.name()
}

/// The six blobs a controller needs, borrowed (from flash, or from a host buffer).
#[derive(Clone, Copy, Debug)]
pub struct WeightBlobs<'a> {
    /// One blob per UAV agent, in UAV order.
    pub uav: [&'a [u8]; UAVS],
    /// The beam agent's blob (either head).
    pub beam: &'a [u8],
    /// The 6DMA agent's blob.
    pub sixdma: &'a [u8],
}

/// Why a blob could not be loaded into its controller slot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LoadErrorKind {
    /// The container or its match with the slot ([`blob::decode`], [`blob::BlobMeta::expect`]).
    Blob(BlobError),
    /// The weights disagree with the actor type (cannot happen after `expect`; kept typed).
    Weights(WeightLengthError),
    /// The blobs were trained under different schemes.
    SchemeMismatch {
        /// The scheme of the first UAV blob.
        expected: Scheme,
        /// The scheme of this blob.
        found: Scheme,
    },
}

/// A load failure and the slot it happened in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LoadError {
    /// Which agent's blob failed.
    pub agent: AgentKind,
    /// UAV index for [`AgentKind::Uav`], else 0.
    pub index: u8,
    /// What was wrong.
    pub kind: LoadErrorKind,
}

fn agent_label(agent: AgentKind) -> &'static str {
    match agent {
        AgentKind::Uav => "uav",
        AgentKind::Beam => "beam",
        AgentKind::SixDma => "sixdma",
    }
}

impl fmt::Display for LoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.agent {
            AgentKind::Uav => write!(f, "{} agent {}: ", agent_label(self.agent), self.index)?,
            other => write!(f, "{} agent: ", agent_label(other))?,
        }
        match self.kind {
            LoadErrorKind::Blob(e) => write_blob_error(f, &e),
            LoadErrorKind::Weights(e) => {
                write!(f, "weights are {} bytes, the actor needs {}", e.found_bytes, e.expected_bytes)
            }
            LoadErrorKind::SchemeMismatch { expected, found } => {
                write!(f, "trained for scheme {} but the other blobs are {}", scheme_name(found), scheme_name(expected))
            }
        }
    }
}

/// One sentence per [`BlobError`] (docs/weight-blob.md lists them).
pub fn write_blob_error(f: &mut dyn Write, e: &BlobError) -> fmt::Result {
    match *e {
        BlobError::Truncated { needed, found } => write!(f, "truncated blob: {found} bytes, needs {needed}"),
        BlobError::BadMagic => f.write_str("not a weight blob (magic is not \"6DMW\")"),
        BlobError::UnsupportedVersion { found } => {
            write!(f, "blob format version {found}, this build reads {}", blob::FORMAT_VERSION)
        }
        BlobError::TrailingBytes { extra } => write!(f, "{extra} bytes after the blob's end"),
        BlobError::CrcMismatch { stored, computed } => {
            write!(f, "CRC mismatch (stored {stored:#010x}, computed {computed:#010x}): the blob is corrupt")
        }
        BlobError::MalformedBody => f.write_str("malformed blob body (not postcard BlobMeta)"),
        BlobError::BodyTrailingBytes { extra } => write!(f, "{extra} unread bytes in the blob body"),
        BlobError::ShapeMismatch => f.write_str("layer shapes differ from the actor this controller is built for"),
        BlobError::WeightLength { expected, found } => {
            write!(f, "weights are {found} bytes, the declared layers need {expected}")
        }
        BlobError::FingerprintMismatch { expected, found } => {
            write!(f, "trained for other scenario sizes (fingerprint {found:#018x}, this build is {expected:#018x})")
        }
        BlobError::WrongAgent => f.write_str("blob is for another agent or agent index"),
        BlobError::NonFiniteWeight { word } => write!(f, "weight word {word} is NaN or infinite"),
        BlobError::BufferTooSmall { needed } => write!(f, "encode buffer too small ({needed} bytes needed)"),
        BlobError::Encode => f.write_str("metadata could not be serialised"),
    }
}

/// How an actor's inference went.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InferenceStatus {
    /// The action is the actor's finite output.
    Ok,
    /// The observation had a NaN or infinite entry: the action is all NaN (safe action).
    NonFiniteInput,
    /// The actor produced a NaN or infinite output: the action is all NaN (safe action).
    NonFiniteOutput,
}

impl InferenceStatus {
    /// One character in the trace: `.` ok, `i` input refused, `o` output refused.
    pub fn code(self) -> char {
        match self {
            InferenceStatus::Ok => '.',
            InferenceStatus::NonFiniteInput => 'i',
            InferenceStatus::NonFiniteOutput => 'o',
        }
    }
}

/// An actor's action and how it was obtained.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inference<const O: usize> {
    /// The action; all NaN when `status` is not [`InferenceStatus::Ok`].
    pub action: [f32; O],
    /// How the action was obtained.
    pub status: InferenceStatus,
}

/// The flashed controller: M UAV actors, the beam actor and the 6DMA actor on borrowed
/// weight bytes (no copy: the weights stay in flash), running forward pass `P`.
#[derive(Clone, Copy, Debug)]
pub struct Controller<'a, P: ForwardPass = InferenceMode> {
    pass: P,
    scheme: Scheme,
    uav: [UavActor<'a>; UAVS],
    beam: BeamNet<'a>,
    sixdma: SixDmaActor<'a>,
    /// CRC-32 of each blob (its last four bytes), UAVs then beam then 6DMA: names the
    /// weights in the trace header.
    crc: [u32; UAVS + 2],
}

fn blob_crc(bytes: &[u8]) -> u32 {
    match bytes.len().checked_sub(blob::CRC_LEN).and_then(|at| bytes.get(at..)) {
        Some([a, b, c, d]) => u32::from_le_bytes([*a, *b, *c, *d]),
        _ => 0,
    }
}

fn load_actor<'a, const I: usize, const H1: usize, const H2: usize, const O: usize>(
    bytes: &'a [u8],
    agent: AgentKind,
    index: u8,
) -> Result<(Actor<'a, I, H1, H2, O>, Scheme), LoadError> {
    let err = |kind| LoadError { agent, index, kind };
    let meta = blob::decode(bytes).map_err(|e| err(LoadErrorKind::Blob(e)))?;
    meta.expect(agent, index, FINGERPRINT, &Actor::<I, H1, H2, O>::SHAPES).map_err(|e| err(LoadErrorKind::Blob(e)))?;
    let actor = Actor::from_weights(meta.numeric, meta.weights).map_err(|e| err(LoadErrorKind::Weights(e)))?;
    Ok((actor, meta.scheme))
}

#[cfg(not(any(feature = "direct-beam-head", feature = "structured-beam-head")))]
compile_error!("sixdma-core needs at least one beam head: feature direct-beam-head or structured-beam-head");

/// The beam actor, with either head; the blob's output width says which. Each head is a
/// feature of the crate (both by default), so a firmware image carries only the code of the
/// head it ships (the pair does not fit the part's flash beside a direct head's weights).
#[derive(Clone, Copy, Debug)]
enum BeamNet<'a> {
    #[cfg(feature = "direct-beam-head")]
    Direct(BeamActor<'a>),
    #[cfg(feature = "structured-beam-head")]
    Structured(HeadActor<'a>),
}

impl BeamNet<'_> {
    fn numeric(&self) -> Numeric {
        match self {
            #[cfg(feature = "direct-beam-head")]
            BeamNet::Direct(a) => a.numeric(),
            #[cfg(feature = "structured-beam-head")]
            BeamNet::Structured(a) => a.numeric(),
        }
    }
    fn is_aligned(&self) -> bool {
        match self {
            #[cfg(feature = "direct-beam-head")]
            BeamNet::Direct(a) => a.is_aligned(),
            #[cfg(feature = "structured-beam-head")]
            BeamNet::Structured(a) => a.is_aligned(),
        }
    }
}

/// The beam blob as a direct actor, or else as a structured one, among the heads this build
/// has; a blob that is neither gets the first head's error (a shape mismatch for a head that
/// was compiled out).
fn load_beam(bytes: &[u8]) -> Result<(BeamNet<'_>, Scheme), LoadError> {
    #[cfg(feature = "direct-beam-head")]
    let first = match load_actor::<OBS_BEAM, ACTOR_HIDDEN, ACTOR_HIDDEN, ACT_BEAM>(bytes, AgentKind::Beam, 0) {
        Ok((a, s)) => return Ok((BeamNet::Direct(a), s)),
        Err(e) if e.kind == LoadErrorKind::Blob(BlobError::ShapeMismatch) => e,
        Err(e) => return Err(e),
    };
    #[cfg(feature = "structured-beam-head")]
    {
        let second = load_actor::<OBS_BEAM, ACTOR_HIDDEN, ACTOR_HIDDEN, { crate::beam_head::HEAD_PARAMS }>(bytes, AgentKind::Beam, 0);
        #[cfg(feature = "direct-beam-head")]
        return second.map(|(a, s)| (BeamNet::Structured(a), s)).map_err(|_| first);
        #[cfg(not(feature = "direct-beam-head"))]
        return second.map(|(a, s)| (BeamNet::Structured(a), s));
    }
    #[cfg(not(feature = "structured-beam-head"))]
    Err(first)
}

fn infer<const I: usize, const H1: usize, const H2: usize, const O: usize>(
    actor: &Actor<'_, I, H1, H2, O>,
    mode: InferenceMode,
    input: &[f32; I],
) -> Inference<O> {
    let result = match mode {
        InferenceMode::F32 => actor.forward_f32(input),
        InferenceMode::Fixed => actor.forward_fixed_f32(input),
    };
    match result {
        Ok(action) if action.iter().all(|x| x.is_finite()) => Inference { action, status: InferenceStatus::Ok },
        Ok(_) => Inference { action: [f32::NAN; O], status: InferenceStatus::NonFiniteOutput },
        Err(_) => Inference { action: [f32::NAN; O], status: InferenceStatus::NonFiniteInput },
    }
}

impl<'a, P: ForwardPass> Controller<'a, P> {
    /// Verifies and wraps every blob: container ([`blob::decode`]), then agent kind, index,
    /// [`FINGERPRINT`] and layer shapes ([`blob::BlobMeta::expect`]); all blobs must share
    /// one scheme. The first failure is returned, naming its slot.
    pub fn load(blobs: &WeightBlobs<'a>, pass: P) -> Result<Self, LoadError> {
        let (u0, scheme) = load_actor(blobs.uav[0], AgentKind::Uav, 0)?;
        let mut uav = [u0; UAVS];
        let mut crc = [0u32; UAVS + 2];
        let same_scheme = |found: Scheme, agent, index| {
            if found == scheme {
                Ok(())
            } else {
                Err(LoadError { agent, index, kind: LoadErrorKind::SchemeMismatch { expected: scheme, found } })
            }
        };
        for (m, (slot, bytes)) in uav.iter_mut().zip(blobs.uav.iter()).enumerate() {
            let (actor, s) = load_actor(bytes, AgentKind::Uav, m as u8)?;
            same_scheme(s, AgentKind::Uav, m as u8)?;
            *slot = actor;
            crc[m] = blob_crc(bytes);
        }
        let (beam, s) = load_beam(blobs.beam)?;
        same_scheme(s, AgentKind::Beam, 0)?;
        let (sixdma, s) = load_actor(blobs.sixdma, AgentKind::SixDma, 0)?;
        same_scheme(s, AgentKind::SixDma, 0)?;
        crc[UAVS] = blob_crc(blobs.beam);
        crc[UAVS + 1] = blob_crc(blobs.sixdma);
        Ok(Self { pass, scheme, uav, beam, sixdma, crc })
    }

    /// The forward pass the actors run.
    pub fn mode(&self) -> InferenceMode {
        self.pass.mode()
    }
    /// The scheme the weights were trained for (the environment must run the same one).
    pub fn scheme(&self) -> Scheme {
        self.scheme
    }
    /// CRC-32 of each blob (its trailer), UAVs then beam then 6DMA, as the trace header lists them.
    pub fn blob_crcs(&self) -> &[u32; UAVS + 2] {
        &self.crc
    }
    /// Storage format of each blob's weights: UAVs, then beam, then 6DMA.
    pub fn storage(&self) -> [Numeric; UAVS + 2] {
        let mut s = [self.beam.numeric(); UAVS + 2];
        for (d, a) in s.iter_mut().zip(self.uav.iter()) {
            *d = a.numeric();
        }
        s[UAVS + 1] = self.sixdma.numeric();
        s
    }
    /// Whether every actor reads its weights as aligned words (blobs on 4-byte boundaries).
    pub fn weights_aligned(&self) -> bool {
        self.uav.iter().all(|a| a.is_aligned()) && self.beam.is_aligned() && self.sixdma.is_aligned()
    }

    /// UAV agent `m`; an index out of range is refused like a non-finite input.
    pub fn infer_uav(&self, m: usize, observation: &[f32; OBS_UAV]) -> Inference<ACT_UAV> {
        match (self.uav.get(m), self.mode()) {
            (Some(actor), InferenceMode::F32) => uav_f32(actor, observation),
            (Some(actor), InferenceMode::Fixed) => uav_fixed(actor, observation),
            (None, _) => Inference { action: [f32::NAN; ACT_UAV], status: InferenceStatus::NonFiniteInput },
        }
    }
    /// Which head the beam actor has.
    pub fn beam_head(&self) -> BeamHead {
        match self.beam {
            #[cfg(feature = "direct-beam-head")]
            BeamNet::Direct(_) => BeamHead::Direct,
            #[cfg(feature = "structured-beam-head")]
            BeamNet::Structured(_) => BeamHead::Structured,
        }
    }
    /// The beam action; a structured head's parameters become beams here
    /// ([`crate::beam_head::structured_beam_action`], on the observation's CSI).
    pub fn infer_beam(&self, observation: &[f32; OBS_BEAM]) -> Inference<ACT_BEAM> {
        match (&self.beam, self.mode()) {
            #[cfg(feature = "direct-beam-head")]
            (BeamNet::Direct(a), InferenceMode::F32) => beam_f32(a, observation),
            #[cfg(feature = "direct-beam-head")]
            (BeamNet::Direct(a), InferenceMode::Fixed) => beam_fixed(a, observation),
            #[cfg(feature = "structured-beam-head")]
            (BeamNet::Structured(a), mode) => {
                let params = match mode {
                    InferenceMode::F32 => head_f32(a, observation),
                    InferenceMode::Fixed => head_fixed(a, observation),
                };
                beam_from_head(&params, observation)
            }
        }
    }
    /// The 6DMA agent's action.
    pub fn infer_sixdma(&self, observation: &[f32; OBS_SIXDMA]) -> Inference<ACT_SIXDMA> {
        match self.mode() {
            InferenceMode::F32 => sixdma_f32(&self.sixdma, observation),
            InferenceMode::Fixed => sixdma_fixed(&self.sixdma, observation),
        }
    }
}

// One non-generic function per (actor, pass): compiled here with the core's optimisation
// level whatever crate instantiates `Controller<P>`, and left out of an image whose pinned
// pass never calls it. `inline(never)` keeps LTO from re-optimising the loops for size.
#[inline(never)]
fn uav_f32(actor: &UavActor<'_>, x: &[f32; OBS_UAV]) -> Inference<ACT_UAV> {
    infer(actor, InferenceMode::F32, x)
}
#[inline(never)]
fn uav_fixed(actor: &UavActor<'_>, x: &[f32; OBS_UAV]) -> Inference<ACT_UAV> {
    infer(actor, InferenceMode::Fixed, x)
}
#[cfg(feature = "direct-beam-head")]
#[inline(never)]
fn beam_f32(actor: &BeamActor<'_>, x: &[f32; OBS_BEAM]) -> Inference<ACT_BEAM> {
    infer(actor, InferenceMode::F32, x)
}
#[cfg(feature = "direct-beam-head")]
#[inline(never)]
fn beam_fixed(actor: &BeamActor<'_>, x: &[f32; OBS_BEAM]) -> Inference<ACT_BEAM> {
    infer(actor, InferenceMode::Fixed, x)
}
#[cfg(feature = "structured-beam-head")]
#[inline(never)]
fn head_f32(actor: &HeadActor<'_>, x: &[f32; OBS_BEAM]) -> Inference<{ crate::beam_head::HEAD_PARAMS }> {
    infer(actor, InferenceMode::F32, x)
}
#[cfg(feature = "structured-beam-head")]
#[inline(never)]
fn head_fixed(actor: &HeadActor<'_>, x: &[f32; OBS_BEAM]) -> Inference<{ crate::beam_head::HEAD_PARAMS }> {
    infer(actor, InferenceMode::Fixed, x)
}
/// Parameters → beam action; a refused or non-finite actor output stays all-NaN (the
/// shield's MRT fallback), and unusable CSI gives NaN beams as well.
#[cfg(feature = "structured-beam-head")]
#[inline(never)]
fn beam_from_head(params: &Inference<{ crate::beam_head::HEAD_PARAMS }>, x: &[f32; OBS_BEAM]) -> Inference<ACT_BEAM> {
    if params.status != InferenceStatus::Ok {
        return Inference { action: [f32::NAN; ACT_BEAM], status: params.status };
    }
    let action = crate::beam_head::structured_beam_action(&params.action, x);
    Inference { action, status: InferenceStatus::Ok }
}
#[inline(never)]
fn sixdma_f32(actor: &SixDmaActor<'_>, x: &[f32; OBS_SIXDMA]) -> Inference<ACT_SIXDMA> {
    infer(actor, InferenceMode::F32, x)
}
#[inline(never)]
fn sixdma_fixed(actor: &SixDmaActor<'_>, x: &[f32; OBS_SIXDMA]) -> Inference<ACT_SIXDMA> {
    infer(actor, InferenceMode::Fixed, x)
}

/// The parts of a slot that a probe can time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// o_6DMA from the plant.
    SixDmaObserve,
    /// The 6DMA actor's forward pass.
    SixDmaAgent,
    /// The 6DMA proposal through [`Env::shield_sixdma`].
    SixDmaShield,
    /// The positioner moves ([`Env::act_sixdma_commanded`]): plant side.
    SixDmaApply,
    /// Layer-2 observations (positions, CSI) from the plant.
    Observe,
    /// UAV agent `m`'s forward pass.
    UavAgent(u8),
    /// The beam actor's forward pass (and a structured head's beams).
    BeamAgent,
    /// Beams and velocities through the shield ([`Env::shield_layer2_with_channels`]).
    Shield,
    /// [`check_commanded`]: the simulation's own audit, not flight code.
    Check,
    /// The plant applies the commands ([`Env::step_commanded`]).
    Plant,
}

/// Number of distinct [`Stage::index`] values.
pub const STAGES: usize = 9 + UAVS;

impl Stage {
    /// Dense index in `0..STAGES`, for per-stage tables.
    pub const fn index(self) -> usize {
        match self {
            Stage::SixDmaObserve => 0,
            Stage::SixDmaAgent => 1,
            Stage::SixDmaShield => 2,
            Stage::SixDmaApply => 3,
            Stage::Observe => 4,
            Stage::UavAgent(m) => 5 + if (m as usize) < UAVS { m as usize } else { UAVS - 1 },
            Stage::BeamAgent => 5 + UAVS,
            Stage::Shield => 6 + UAVS,
            Stage::Check => 7 + UAVS,
            Stage::Plant => 8 + UAVS,
        }
    }

    /// Every stage, in [`Stage::index`] order.
    pub const fn all() -> [Stage; STAGES] {
        let mut all = [Stage::Plant; STAGES];
        let mut i = 0;
        while i < STAGES {
            all[i] = match i {
                0 => Stage::SixDmaObserve,
                1 => Stage::SixDmaAgent,
                2 => Stage::SixDmaShield,
                3 => Stage::SixDmaApply,
                4 => Stage::Observe,
                i if i < 5 + UAVS => Stage::UavAgent((i - 5) as u8),
                i if i == 5 + UAVS => Stage::BeamAgent,
                i if i == 6 + UAVS => Stage::Shield,
                i if i == 7 + UAVS => Stage::Check,
                _ => Stage::Plant,
            };
            i += 1;
        }
        all
    }

    /// Whether the stage runs on the controller (agents and shield), not the plant or audit.
    pub fn is_controller(self) -> bool {
        matches!(self, Stage::SixDmaAgent | Stage::SixDmaShield | Stage::UavAgent(_) | Stage::BeamAgent | Stage::Shield)
    }

    /// Snake-case name, as the cost reports write it.
    pub fn name(self) -> &'static str {
        match self {
            Stage::SixDmaObserve => "sixdma_observe",
            Stage::SixDmaAgent => "sixdma_agent",
            Stage::SixDmaShield => "sixdma_shield",
            Stage::SixDmaApply => "sixdma_apply",
            Stage::Observe => "observe",
            Stage::UavAgent(0) => "uav0_agent",
            Stage::UavAgent(1) => "uav1_agent",
            Stage::UavAgent(2) => "uav2_agent",
            Stage::UavAgent(3) => "uav3_agent",
            Stage::UavAgent(_) => "uav_agent",
            Stage::BeamAgent => "beam_agent",
            Stage::Shield => "shield",
            Stage::Check => "check",
            Stage::Plant => "plant",
        }
    }
}

// The per-stage tables are tied to the sizes: `Stage::all` lists each index of `0..STAGES`
// once, in order (so `[_; STAGES]` tables indexed by `Stage::index` have no hole and no
// collision), and `Stage::name` has a name of its own for each UAV agent only up to four.
const _: () = {
    let all = Stage::all();
    let mut i = 0;
    while i < STAGES {
        assert!(all[i].index() == i, "Stage::all must be in Stage::index order");
        i += 1;
    }
    assert!(Stage::Plant.index() + 1 == STAGES, "STAGES must count every Stage::index");
    assert!(UAVS >= 1 && UAVS <= 4, "Stage::name names uav0_agent … uav3_agent: extend it for more UAVs");
};

/// Where a test may change what flows between the plant and the agents (fault injection).
pub enum Tap<'r> {
    /// The slot's CSI as the controller obtains it (UAVs, targets), before the observation,
    /// the beam shield and the sensing guard use it: where channel-estimation errors enter.
    Channels(&'r mut [[C32; ANTENNAS]; UAVS], &'r mut [[C32; ANTENNAS]; TARGETS]),
    /// o_6DMA, before the 6DMA actor reads it.
    SixDmaObservation(&'r mut [f32; OBS_SIXDMA]),
    /// The 6DMA actor's output, before the shield.
    SixDmaAction(&'r mut [f32; ACT_SIXDMA]),
    /// The layer-2 observations, before the actors read them.
    Observation(&'r mut Observation),
    /// The layer-2 actors' outputs, before the shield.
    Layer2Action(&'r mut Layer2Action),
}

/// Probes and fault injection around a slot; every method defaults to nothing. Timing
/// probes only observe: no decision of the slot depends on them.
pub trait SlotHooks {
    /// Called as `stage` starts.
    fn enter(&mut self, _stage: Stage) {}
    /// Called as `stage` ends.
    fn exit(&mut self, _stage: Stage) {}
    /// May change what flows at `tap` in slot `slot`.
    fn tap(&mut self, _slot: usize, _tap: Tap<'_>) {}
}

/// No probes, no faults.
pub struct NoHooks;
impl SlotHooks for NoHooks {}

/// A 6DMA decision as it happened.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SixDmaRecord {
    /// o_6DMA as the actor read it (after any tap).
    pub observation: [f32; OBS_SIXDMA],
    /// What the actor proposed (after any tap), before the shield.
    pub action: [f32; ACT_SIXDMA],
    /// How the action was obtained (after any tap).
    pub status: InferenceStatus,
    /// The shielded command the positioner received.
    pub command: SixDmaCommand,
}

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
    /// UAV positions at the start of the slot.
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
        let uav = self.status_uav.iter().filter(|s| **s != InferenceStatus::Ok).count() as u32;
        six + uav + (self.status_beam != InferenceStatus::Ok) as u32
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
    v[ConstraintKind::UavSpacing as usize] = check_uav_spacing(next_m, l.uav_spacing_m_min);
    v[ConstraintKind::UavSpeed as usize] = check_uav_speed(&command.velocity_mps, l.uav_speed_mps_max);
    v[ConstraintKind::ElementSpacing as usize] = check_element_spacing(&array.element_positions_m(), l.element_spacing_m_min);
    v[ConstraintKind::Rotation as usize] = check_rotation(&previous.rotation_rad, &pose.rotation_rad, &l.rotation);
    v[ConstraintKind::TxPower as usize] = check_tx_power(command.beams.as_flattened(), l.tx_power_w_max);
    // Every UAV where it starts and ends the slot, and every target, in front.
    let mut points = [Vec3::zeros(); 2 * UAVS + TARGETS];
    points[..UAVS].copy_from_slice(env.uav_positions_m());
    points[UAVS..2 * UAVS].copy_from_slice(next_m);
    points[2 * UAVS..].copy_from_slice(&s.targets_m);
    v[ConstraintKind::HalfSpace as usize] = check_half_space(&array.center_m, &array.normal, &points);
    v[ConstraintKind::FlightArea as usize] = check_flight_area(next_m, &l.flight_area);
    v[ConstraintKind::Reach as usize] = check_reach(&previous.center_m, &pose.center_m, &l.reach);
    v
}

/// The controller's sensing guard on shielded layer-2 commands ([`crate::shield::guard_sensing`]
/// with the scenario's Γ_min and sensing noise): blended beams are flagged
/// [`ShieldReport::SENSING_GUARDED`] in `command.shield_beam`.
pub fn guard_command_sensing(scenario: &crate::scenario::Scenario, command: &mut Layer2Command, h_target: &[[C32; ANTENNAS]; TARGETS]) {
    let (beams, changed) =
        crate::shield::guard_sensing(&command.beams, h_target, scenario.radio.noise_sense_w, scenario.limits.sensing_snr_min);
    if changed {
        command.beams = beams;
        command.shield_beam.set(ShieldReport::SENSING_GUARDED);
    }
}

/// Plays one slot of Algorithm 1 with the controller's actors (see the module docs).
pub fn run_slot<P: ForwardPass, H: SlotHooks>(ctrl: &Controller<'_, P>, env: &mut Env, hooks: &mut H) -> Result<SlotRecord, EnvError> {
    if env.done() {
        return Err(EnvError::Done);
    }
    let slot = env.slot();
    let previous = *env.pose();
    let sixdma = if env.sixdma_due() {
        hooks.enter(Stage::SixDmaObserve);
        let mut observation = env.observe_sixdma();
        hooks.exit(Stage::SixDmaObserve);
        hooks.tap(slot, Tap::SixDmaObservation(&mut observation));
        hooks.enter(Stage::SixDmaAgent);
        let inference = ctrl.infer_sixdma(&observation);
        hooks.exit(Stage::SixDmaAgent);
        let mut action = inference.action;
        hooks.tap(slot, Tap::SixDmaAction(&mut action));
        hooks.enter(Stage::SixDmaShield);
        let command = env.shield_sixdma(&action);
        hooks.exit(Stage::SixDmaShield);
        hooks.enter(Stage::SixDmaApply);
        let applied = env.act_sixdma_commanded(&command);
        hooks.exit(Stage::SixDmaApply);
        applied?;
        Some(SixDmaRecord { observation, action, status: status_after_tap(inference.status, &action), command })
    } else {
        None
    };
    let pose = *env.pose();
    let positions_m = *env.uav_positions_m();

    hooks.enter(Stage::Observe);
    // The CSI once per slot: for the beam agent's observation and the beam shield's MRT.
    let (mut h_uav, mut h_target) = env.channels();
    hooks.tap(slot, Tap::Channels(&mut h_uav, &mut h_target));
    let mut observation = env.observe_with_channels(&h_uav, &h_target);
    hooks.exit(Stage::Observe);
    hooks.tap(slot, Tap::Observation(&mut observation));
    let mut action = Layer2Action { uav: [[0.0; ACT_UAV]; UAVS], beam: [0.0; ACT_BEAM] };
    let mut status_uav = [InferenceStatus::Ok; UAVS];
    for (m, (a, st)) in action.uav.iter_mut().zip(status_uav.iter_mut()).enumerate() {
        hooks.enter(Stage::UavAgent(m as u8));
        let inference = ctrl.infer_uav(m, &observation.uav[m]);
        hooks.exit(Stage::UavAgent(m as u8));
        *a = inference.action;
        *st = inference.status;
    }
    hooks.enter(Stage::BeamAgent);
    let beam = ctrl.infer_beam(&observation.beam);
    hooks.exit(Stage::BeamAgent);
    action.beam = beam.action;
    hooks.tap(slot, Tap::Layer2Action(&mut action));
    for (st, a) in status_uav.iter_mut().zip(action.uav.iter()) {
        *st = status_after_tap(*st, a);
    }
    let status_beam = status_after_tap(beam.status, &action.beam);

    hooks.enter(Stage::Shield);
    let mut command = env.shield_layer2_with_channels(&action, &h_uav);
    guard_command_sensing(env.scenario(), &mut command, &h_target);
    hooks.exit(Stage::Shield);

    hooks.enter(Stage::Check);
    let slot_s = env.scenario().limits.slot_s;
    let mut next_positions_m = positions_m;
    for (n, (p, v)) in next_positions_m.iter_mut().zip(positions_m.iter().zip(command.velocity_mps.iter())) {
        *n = advance_m(p, v, slot_s);
    }
    let mut violations = check_commanded(env, &previous, &command, &next_positions_m);
    hooks.exit(Stage::Check);

    hooks.enter(Stage::Plant);
    let stepped = env.step_commanded(&command);
    hooks.exit(Stage::Plant);
    let outcome = stepped?;
    violations[ConstraintKind::SensingSnr as usize] =
        check_sensing_snr(outcome.metrics.sensing_snr_mean, env.scenario().limits.sensing_snr_min);
    Ok(SlotRecord {
        slot: slot as u32,
        sixdma,
        pose,
        positions_m,
        observation,
        action,
        status_uav,
        status_beam,
        command,
        next_positions_m,
        outcome,
        violations,
    })
}

/// A tap may have replaced a finite output with NaN: say so.
fn status_after_tap(status: InferenceStatus, action: &[f32]) -> InferenceStatus {
    if status == InferenceStatus::Ok && !action.iter().all(|x| x.is_finite()) { InferenceStatus::NonFiniteOutput } else { status }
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
            "# sixdma-trace v{TRACE_VERSION} numeric={} scheme={} seed={seed} fingerprint={FINGERPRINT:016x} blobs=",
            ctrl.mode().name(),
            scheme_name(ctrl.scheme())
        )?;
        for (i, c) in ctrl.blob_crcs().iter().enumerate() {
            if i > 0 {
                self.write_char(',')?;
            }
            write!(self, "{c:08x}")?;
        }
        self.write_char('\n')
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
        writeln!(self, " viol={:04x} done={}", r.violation_mask(), r.outcome.done as u8)
    }

    /// `end slots=… hard=… viol=<count per kind> short=… miss=… fallback=… shield=… rate=<bits> hash=<FNV of all before>`
    pub fn end(&mut self, s: &RunSummary) -> fmt::Result {
        let hash = self.hash.finish();
        write!(self, "end slots={} hard={} viol=", s.slots, s.hard_violations())?;
        for (i, n) in s.violations.iter().enumerate() {
            if i > 0 {
                self.write_char(',')?;
            }
            write!(self, "{n}")?;
        }
        writeln!(
            self,
            " short={} miss={} fallback={} shield={} rate={:08x} hash={hash:016x}",
            s.sensing_shortfall_slots(),
            s.destination_misses,
            s.inference_fallbacks,
            s.shield_interventions,
            s.sum_rate_total.to_bits()
        )
    }
}
