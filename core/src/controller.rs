//! The controller as flashed: weight blobs → actors → one slot of Algorithm 1 → shield →
//! commands. It reads only what a device measures ([`SlotInput`]: the slot index, UAV
//! positions with their age, the encoder's pose, CSI when the device has it) and returns what
//! the actuators receive ([`SlotCommand`]); it never sees the plant. The simulated plant and
//! the slot trace live in `sim` and `env` (feature `sim`); docs/integration.md is the
//! integrator's guide, the firmware's main loop (firmware/src/main.rs) its example.
//!
//! One slot:
//! 1. if `k % T_r == 0`: [`Controller::decide_pose`]: o_6DMA → 6DMA actor →
//!    [`slot::shield_sixdma`] → a pose command;
//! 2. [`Controller::decide_layer2`], at the pose in force (the encoder read after the move):
//!    CSI (measured, or computed from the positions) → observations → the M UAV actors and
//!    the beam actor → [`slot::decode_and_shield`] → the sensing guard ([`guard_command_sensing`]).
//!
//! [`Controller::decide`] does both in one call, planning layer 2 at the commanded pose.
//! A refused observation (NaN or infinite) gives an all-NaN action, and so does an actor
//! whose output is not finite: the decoders map NaN to the shield's documented safe action
//! (hover, MRT at P_max/M, keep the pose). Missing or bad inputs have their own documented
//! responses ([`InputReport`]). Nothing here panics or allocates.

use core::fmt::{self, Write};

use crate::C32;
use crate::beam_head::BeamHead;
use crate::blob::{self, AgentKind, BlobError, Scheme};
use crate::constraints::advance_m;
use crate::geometry::{PlacedArray, Pose, Vec3};
use crate::mlp::{Actor, Numeric, WeightLengthError};
use crate::presence::ActiveUavs;
use crate::scenario::*;
use crate::shield::{FrontPlane, ShieldReport};
use crate::slot::{self, Layer2Action, Layer2Command, Observation, SixDmaCommand};

pub use crate::mlp::InferenceMode;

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
    /// The blobs were trained on different observation layouts ([`UavLayout`]).
    LayoutMismatch {
        /// The layout of the first UAV blob.
        expected: UavLayout,
        /// The layout of this blob.
        found: UavLayout,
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
            LoadErrorKind::LayoutMismatch { expected, found } => write!(
                f,
                "trained on observation layout {} ({}) but the other blobs are layout {} ({})",
                found.version(),
                found.describe(),
                expected.version(),
                expected.describe()
            ),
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
            match (UavLayout::from_fingerprint(found), UavLayout::from_fingerprint(expected)) {
                (Some(layout), Some(runs)) => write!(
                    f,
                    "trained on observation layout {} ({}), this controller runs layout {} ({}){}",
                    layout.version(),
                    layout.describe(),
                    runs.version(),
                    runs.describe(),
                    match layout {
                        UavLayout::Neighbours if !cfg!(feature = "uav-neighbours") =>
                            "; this build has no UAV neighbours (core feature uav-neighbours)",
                        UavLayout::Station if !cfg!(feature = "uav-stations") =>
                            "; this build has no hover stations (feature uav-stations)",
                        UavLayout::Correlation if !cfg!(feature = "beam-correlation") => "; no feature beam-correlation",
                        _ => "",
                    }
                ),
                _ => write!(f, "trained for other scenario sizes (fingerprint {found:#018x}, this build is {expected:#018x})"),
            }
        }
        BlobError::WrongAgent => f.write_str("blob is for another agent or agent index"),
        BlobError::NonFiniteWeight { word } => write!(f, "weight word {word} is NaN or infinite"),
        BlobError::BufferTooSmall { needed } => write!(f, "encode buffer too small ({needed} bytes needed)"),
        BlobError::Encode => f.write_str("metadata could not be serialised"),
    }
}

/// How an actor's inference went.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum InferenceStatus {
    /// The action is the actor's finite output.
    Ok,
    /// The observation had a NaN or infinite entry: the action is all NaN (safe action).
    NonFiniteInput,
    /// The actor produced a NaN or infinite output: the action is all NaN (safe action).
    NonFiniteOutput,
    /// No actor: safe mode after refused blobs ([`decide_layer2`] with no controller); the
    /// action is all NaN (safe action).
    Unavailable,
    /// The UAV is not in the system this slot ([`SlotInput::active`]): its actor did not run.
    Absent,
}

impl InferenceStatus {
    /// One character in the trace: `.` ok, `i` input refused, `o` output refused, `s` safe
    /// mode, `a` absent.
    pub fn code(self) -> char {
        match self {
            InferenceStatus::Ok => '.',
            InferenceStatus::NonFiniteInput => 'i',
            InferenceStatus::NonFiniteOutput => 'o',
            InferenceStatus::Unavailable => 's',
            InferenceStatus::Absent => 'a',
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
    uav: [UavNet<'a>; UAVS],
    beam: BeamNet<'a>,
    sixdma: SixDmaActor<'a>,
    /// CRC-32 of each blob (its last four bytes), UAVs then beam then 6DMA: names the
    /// weights in the trace header.
    crc: [u32; UAVS + 2],
    /// Observation layout 5: the beam actor reads [`crate::beam_head::correlation_features`].
    correlation: bool,
    /// The slot's compute budget in priced instructions ([`crate::cost`]): the head search
    /// takes what the slot's other stages leave of it.
    slot_budget_insn: u64,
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
    layout: UavLayout,
) -> Result<(Actor<'a, I, H1, H2, O>, Scheme), LoadError> {
    let err = |kind| LoadError { agent, index, kind };
    let meta = blob::decode(bytes).map_err(|e| err(LoadErrorKind::Blob(e)))?;
    // Only a build with both layouts can meet a set that mixes them; one without the
    // neighbours refuses their fingerprint below (`write_blob_error` names the layout).
    #[cfg(feature = "uav-neighbours")]
    if let Some(found) = UavLayout::from_fingerprint(meta.fingerprint).filter(|f| *f != layout) {
        return Err(err(LoadErrorKind::LayoutMismatch { expected: layout, found }));
    }
    meta.expect(agent, index, layout.fingerprint(), &Actor::<I, H1, H2, O>::SHAPES).map_err(|e| err(LoadErrorKind::Blob(e)))?;
    let actor = Actor::from_weights(meta.numeric, meta.weights).map_err(|e| err(LoadErrorKind::Weights(e)))?;
    Ok((actor, meta.scheme))
}

/// The observation layout a blob set runs on: the first UAV blob's (a blob that names none is
/// refused by its fingerprint when it loads). Without feature `uav-neighbours` (`uav-stations`)
/// a neighbours (stations) blob is read as layout 2, and refused by its fingerprint when it loads.
fn layout_of(bytes: &[u8]) -> UavLayout {
    match blob::decode(bytes).ok().and_then(|m| UavLayout::from_fingerprint(m.fingerprint)) {
        #[cfg(not(feature = "uav-neighbours"))]
        Some(UavLayout::Neighbours) => UavLayout::Plain,
        #[cfg(not(feature = "uav-stations"))]
        Some(UavLayout::Station) => UavLayout::Plain,
        #[cfg(not(feature = "beam-correlation"))]
        Some(UavLayout::Correlation) => UavLayout::Plain,
        Some(layout) => layout,
        None => UavLayout::Plain,
    }
}

/// A UAV actor on its observation layout ([`UavLayout`]).
#[derive(Clone, Copy, Debug)]
enum UavNet<'a> {
    Plain(UavActor<'a>),
    /// The layout-2 actor shape on the stations layout (o_m carries s_m over p_BS).
    Station(UavActor<'a>),
    #[cfg(feature = "uav-neighbours")]
    Neighbours(UavNeighboursActor<'a>),
}

impl<'a> UavNet<'a> {
    fn load(bytes: &'a [u8], index: u8, layout: UavLayout) -> Result<(Self, Scheme), LoadError> {
        match layout {
            #[cfg(feature = "uav-neighbours")]
            UavLayout::Neighbours => load_actor(bytes, AgentKind::Uav, index, layout).map(|(a, s)| (UavNet::Neighbours(a), s)),
            // One call for both layout-2-shaped nets: each call site of `load_actor` is a copy
            // of the blob decoder in the image.
            // The correlation layout's UAV actors are layout 2's (Controller::correlation).
            _ => load_actor(bytes, AgentKind::Uav, index, layout)
                .map(|(a, s)| (if layout == UavLayout::Station { UavNet::Station(a) } else { UavNet::Plain(a) }, s)),
        }
    }
    fn layout(&self) -> UavLayout {
        match self {
            UavNet::Plain(_) => UavLayout::Plain,
            UavNet::Station(_) => UavLayout::Station,
            #[cfg(feature = "uav-neighbours")]
            UavNet::Neighbours(_) => UavLayout::Neighbours,
        }
    }
    fn numeric(&self) -> Numeric {
        match self {
            UavNet::Plain(a) | UavNet::Station(a) => a.numeric(),
            #[cfg(feature = "uav-neighbours")]
            UavNet::Neighbours(a) => a.numeric(),
        }
    }
    fn is_aligned(&self) -> bool {
        match self {
            UavNet::Plain(a) | UavNet::Station(a) => a.is_aligned(),
            #[cfg(feature = "uav-neighbours")]
            UavNet::Neighbours(a) => a.is_aligned(),
        }
    }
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
fn load_beam(bytes: &[u8], layout: UavLayout) -> Result<(BeamNet<'_>, Scheme), LoadError> {
    #[cfg(feature = "direct-beam-head")]
    let first = match load_actor::<OBS_BEAM, ACTOR_HIDDEN, ACTOR_HIDDEN, ACT_BEAM>(bytes, AgentKind::Beam, 0, layout) {
        Ok((a, s)) => return Ok((BeamNet::Direct(a), s)),
        Err(e) if e.kind == LoadErrorKind::Blob(BlobError::ShapeMismatch) => e,
        Err(e) => return Err(e),
    };
    #[cfg(feature = "structured-beam-head")]
    {
        let second =
            load_actor::<OBS_BEAM, ACTOR_HIDDEN, ACTOR_HIDDEN, { crate::beam_head::HEAD_PARAMS }>(bytes, AgentKind::Beam, 0, layout);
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
    /// fingerprint and layer shapes ([`blob::BlobMeta::expect`]); all blobs must share one
    /// scheme and one observation layout (the first UAV blob's fingerprint names it:
    /// [`FINGERPRINT`] or, with feature `uav-neighbours`, [`FINGERPRINT_NEIGHBOURS`]). The first
    /// failure is returned, naming its slot.
    pub fn load(blobs: &WeightBlobs<'a>, pass: P) -> Result<Self, LoadError> {
        let layout = layout_of(blobs.uav[0]);
        let (u0, scheme) = UavNet::load(blobs.uav[0], 0, layout)?;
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
            let (actor, s) = UavNet::load(bytes, m as u8, layout)?;
            same_scheme(s, AgentKind::Uav, m as u8)?;
            *slot = actor;
            crc[m] = blob_crc(bytes);
        }
        let (beam, s) = load_beam(blobs.beam, layout)?;
        same_scheme(s, AgentKind::Beam, 0)?;
        let (sixdma, s) = load_actor(blobs.sixdma, AgentKind::SixDma, 0, layout)?;
        same_scheme(s, AgentKind::SixDma, 0)?;
        crc[UAVS] = blob_crc(blobs.beam);
        crc[UAVS + 1] = blob_crc(blobs.sixdma);
        let correlation = cfg!(feature = "beam-correlation") && layout == UavLayout::Correlation;
        Ok(Self { pass, scheme, uav, beam, sixdma, crc, correlation, slot_budget_insn: crate::cost::SLOT_BUDGET_INSN })
    }

    /// The forward pass the actors run.
    pub fn mode(&self) -> InferenceMode {
        self.pass.mode()
    }
    /// The scheme the weights were trained for (the environment must run the same one).
    pub fn scheme(&self) -> Scheme {
        self.scheme
    }
    /// The observation layout the UAV actors were trained on.
    pub fn uav_layout(&self) -> UavLayout {
        if self.correlation { UavLayout::Correlation } else { self.uav[0].layout() }
    }
    /// Whether this controller can serve the mission in `s`: a controller whose UAV agents
    /// read hover stations (observation layout 4) needs the site's stations
    /// (`Scenario::hover_layout_m`); without them it would observe a layout it was never
    /// trained on.
    pub fn check_mission(&self, s: &Scenario) -> Result<(), crate::scenario::ScenarioError> {
        if self.uav_layout() == UavLayout::Station && s.hover_layout_m.is_none() {
            return Err(crate::scenario::ScenarioError {
                key: "uav.hover_layout_m",
                reason: "is missing, and the controller's UAV agents read hover stations (observation layout 4): add the site's line (`sixdma scenario layout` prints one)",
            });
        }
        Ok(())
    }
    /// The fingerprint every blob of this controller carries ([`UavLayout::fingerprint`]).
    pub fn fingerprint(&self) -> u64 {
        self.uav_layout().fingerprint()
    }
    /// CRC-32 of each blob (its trailer), UAVs then beam then 6DMA, as the trace header lists them.
    pub fn blob_crcs(&self) -> &[u32; UAVS + 2] {
        &self.crc
    }
    /// The slot's compute budget in priced instructions (default
    /// [`crate::cost::SLOT_BUDGET_INSN`], the shipped part's 1 ms).
    pub fn slot_budget_insn(&self) -> u64 {
        self.slot_budget_insn
    }
    /// The controller for a part with another budget (priced instructions per slot: its
    /// clock × 1 ms / its cycles per instruction). Host and device must use the same, or their
    /// traces differ where the search's allowance does.
    pub fn with_slot_budget_insn(self, budget_insn: u64) -> Self {
        Self { slot_budget_insn: budget_insn, ..self }
    }
    /// The allowance of a layer-2 half ([`crate::cost::Allowance`]): `absent` are the UAVs
    /// whose actor does not run, `second_plane` whether the UAV moves must suit more than one
    /// pose plane, `pose_half_insn` what the slot's pose half cost (0 without one).
    pub fn allowance(&self, absent: &[bool; UAVS], second_plane: bool, pose_half_insn: u64) -> crate::cost::Allowance {
        let m = crate::cost::CostModel::CORTEX_M4F;
        let before = pose_half_insn
            + m.observe(self.uav_layout() == UavLayout::Station)
            + m.layer2_agents(absent, self.mode(), &self.storage(), self.beam_head());
        crate::cost::Allowance::new(&m, self.slot_budget_insn, before, second_plane)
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

    /// UAV agent `m` on a layout-2 o_m; an index out of range is refused like a non-finite
    /// input, and a controller on the neighbours layout answers [`InferenceStatus::Unavailable`]
    /// (it needs [`Controller::infer_uav_in`] or [`Controller::infer_uav_neighbours`]).
    pub fn infer_uav(&self, m: usize, observation: &[f32; OBS_UAV]) -> Inference<ACT_UAV> {
        match (self.uav.get(m), self.mode()) {
            (Some(UavNet::Plain(actor) | UavNet::Station(actor)), InferenceMode::F32) => uav_f32(actor, observation),
            (Some(UavNet::Plain(actor) | UavNet::Station(actor)), InferenceMode::Fixed) => uav_fixed(actor, observation),
            #[cfg(feature = "uav-neighbours")]
            (Some(UavNet::Neighbours(_)), _) => Inference { action: [f32::NAN; ACT_UAV], status: InferenceStatus::Unavailable },
            (None, _) => Inference { action: [f32::NAN; ACT_UAV], status: InferenceStatus::NonFiniteInput },
        }
    }
    /// UAV agent `m` on its own layout, reading o_m (and, on the neighbours layout, the other
    /// UAVs' positions: [`slot::uav_observation_with_neighbours`]) from `observation`.
    pub fn infer_uav_in(&self, m: usize, observation: &Observation) -> Inference<ACT_UAV> {
        match (self.uav.get(m), observation.uav.get(m)) {
            (Some(UavNet::Plain(_) | UavNet::Station(_)), Some(o)) => self.infer_uav(m, o),
            #[cfg(feature = "uav-neighbours")]
            (Some(UavNet::Neighbours(_)), Some(_)) => match slot::uav_observation_with_neighbours(observation, m) {
                Some(o) => self.infer_uav_neighbours(m, &o),
                None => Inference { action: [f32::NAN; ACT_UAV], status: InferenceStatus::NonFiniteInput },
            },
            _ => Inference { action: [f32::NAN; ACT_UAV], status: InferenceStatus::NonFiniteInput },
        }
    }
    /// UAV agent `m` on a layout-3 o_m (with neighbours); a controller on layout 2 answers
    /// [`InferenceStatus::Unavailable`], an index out of range is refused like a non-finite input.
    #[cfg(feature = "uav-neighbours")]
    pub fn infer_uav_neighbours(&self, m: usize, observation: &[f32; OBS_UAV_NEIGHBOURS]) -> Inference<ACT_UAV> {
        match (self.uav.get(m), self.mode()) {
            (Some(UavNet::Neighbours(actor)), InferenceMode::F32) => uav_neighbours_f32(actor, observation),
            (Some(UavNet::Neighbours(actor)), InferenceMode::Fixed) => uav_neighbours_fixed(actor, observation),
            (Some(UavNet::Plain(_) | UavNet::Station(_)), _) => {
                Inference { action: [f32::NAN; ACT_UAV], status: InferenceStatus::Unavailable }
            }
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
        self.infer_beam_and_head(observation).0
    }
    /// [`Controller::infer_beam`], and for a structured head whose actor's output is usable
    /// its parameters as well (what the head search starts from, [`search_command_beams`]).
    pub fn infer_beam_and_head(&self, observation: &[f32; OBS_BEAM]) -> (Inference<ACT_BEAM>, Option<HeadParams>) {
        let features = self.beam_input(observation);
        let x = features.as_ref().unwrap_or(observation);
        match (&self.beam, self.mode()) {
            #[cfg(feature = "direct-beam-head")]
            (BeamNet::Direct(a), InferenceMode::F32) => (beam_f32(a, x), None),
            #[cfg(feature = "direct-beam-head")]
            (BeamNet::Direct(a), InferenceMode::Fixed) => (beam_fixed(a, x), None),
            #[cfg(feature = "structured-beam-head")]
            (BeamNet::Structured(a), mode) => {
                let params = match mode {
                    InferenceMode::F32 => head_f32(a, x),
                    InferenceMode::Fixed => head_fixed(a, x),
                };
                // The closed form works on the CSI rows themselves.
                let usable = (params.status == InferenceStatus::Ok).then_some(params.action);
                (beam_from_head(&params, observation), usable)
            }
        }
    }
    /// The beam actor's input when it is not o_beam itself: its correlation features on
    /// observation layout 5.
    fn beam_input(&self, observation: &[f32; OBS_BEAM]) -> Option<[f32; OBS_BEAM]> {
        #[cfg(feature = "beam-correlation")]
        if self.correlation {
            return Some(crate::beam_head::correlation_features(observation));
        }
        let _ = observation;
        None
    }
    /// The pose plan of the mission in `s` ([`crate::pose_plan::PosePlan::for_mission`]) if
    /// this is a site controller (observation layout 4 and the structured head, whose closed
    /// form the plan scores with), else `None` ([`ControllerState::plan_mission`] keeps it).
    #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
    pub fn plan_mission(&self, s: &Scenario) -> Option<crate::pose_plan::PosePlan> {
        let site = self.uav_layout() == UavLayout::Station && self.beam_head() == BeamHead::Structured;
        if site { crate::pose_plan::PosePlan::for_mission(s, self.scheme()) } else { None }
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
#[cfg(feature = "uav-neighbours")]
#[inline(never)]
fn uav_neighbours_f32(actor: &UavNeighboursActor<'_>, x: &[f32; OBS_UAV_NEIGHBOURS]) -> Inference<ACT_UAV> {
    infer(actor, InferenceMode::F32, x)
}
#[cfg(feature = "uav-neighbours")]
#[inline(never)]
fn uav_neighbours_fixed(actor: &UavNeighboursActor<'_>, x: &[f32; OBS_UAV_NEIGHBOURS]) -> Inference<ACT_UAV> {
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

/// A structured head's parameters ([`crate::beam_head`]).
#[cfg(feature = "structured-beam-head")]
pub type HeadParams = [f32; crate::beam_head::HEAD_PARAMS];
/// A structured head's parameters: none in a build without a structured head.
#[cfg(not(feature = "structured-beam-head"))]
pub type HeadParams = [f32; 0];

/// The parts of a slot that a probe can time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// o_6DMA from the measured positions.
    SixDmaObserve,
    /// The 6DMA actor's forward pass.
    SixDmaAgent,
    /// The 6DMA proposal through [`slot::shield_sixdma`].
    SixDmaShield,
    /// The positioner moves: plant side (the simulation's `Env::act_sixdma_commanded`).
    SixDmaApply,
    /// Layer-2 observations: positions, the CSI (measured or computed), [`slot::encode_observation`].
    Observe,
    /// UAV agent `m`'s forward pass.
    UavAgent(u8),
    /// The beam actor's forward pass (and a structured head's beams).
    BeamAgent,
    /// Beams and velocities through the shield ([`slot::decode_and_shield`], the sensing guard).
    Shield,
    /// The simulation's own audit of the commands (`sim::check_commanded`), not flight code.
    Check,
    /// The plant applies the commands (the simulation's `Env::step_commanded`).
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

    /// Whether the stage runs on the controller (observations, agents and shields), not the
    /// plant or audit: what the slot budget covers.
    pub fn is_controller(self) -> bool {
        matches!(
            self,
            Stage::SixDmaObserve
                | Stage::SixDmaAgent
                | Stage::SixDmaShield
                | Stage::Observe
                | Stage::UavAgent(_)
                | Stage::BeamAgent
                | Stage::Shield
        )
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
    /// What the device measured for the slot, before the controller reads it (the simulation
    /// assembles it from the plant): where telemetry, encoder and CSI faults enter. A 6DMA slot
    /// has two: before the 6DMA decision, and after the move (the encoder read again, the CSI).
    Input(&'r mut SlotInput),
    /// The pose the positioner actually reaches for a 6DMA command (plant side): where a stuck
    /// or slipping actuator enters.
    Actuator(&'r mut Pose),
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
    /// Whether the simulated device has a CSI estimate in slot `slot` (default: no, the
    /// controller computes the CSI from the positions).
    fn csi_measured(&mut self, _slot: usize) -> bool {
        false
    }
}

/// No probes, no faults.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoHooks;
impl SlotHooks for NoHooks {}

/// One UAV's position as the device knows it (telemetry).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct UavFix {
    /// Position in metres, in the scenario's frame; NaN when the device has none.
    pub position_m: Vec3,
    /// Slots since the fix was taken: 0 when it was taken for this slot.
    pub age_slots: u32,
}

impl UavFix {
    /// A fix taken for this slot.
    pub fn fresh(position_m: Vec3) -> Self {
        Self { position_m, age_slots: 0 }
    }
}

/// Channel estimates in √W-normalised amplitude (the units of [`crate::channel`]), one row
/// per receiver: the UAVs, then the targets.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Csi {
    /// h_m, one row per UAV.
    pub uav: [[C32; ANTENNAS]; UAVS],
    /// h_j, one row per sensing target.
    pub target: [[C32; ANTENNAS]; TARGETS],
}

/// Everything the controller reads for one slot (docs/integration.md: units and rates).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlotInput {
    /// Index k of the slot, `0 ≤ k < K`.
    pub slot: usize,
    /// The UAVs' telemetry.
    pub uav: [UavFix; UAVS],
    /// The surface pose as the positioner's encoders read it.
    pub pose: Pose,
    /// The CSI, when the device has an estimate (else it is computed from the positions).
    pub csi: Option<Csi>,
    /// The UAVs in the system this slot ([`crate::presence`]): only they are served, shielded
    /// and observed; the others' fixes are ignored. A UAV that joins has no history: its
    /// first fix is taken as it is. Build the set with [`ActiveUavs::from_indices`], which
    /// refuses an index listed twice or `≥ M`.
    #[cfg(feature = "uav-presence")]
    pub active: ActiveUavs,
}

/// Where a UAV's position came from this slot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum TelemetryStatus {
    /// A finite fix of age 0.
    Fresh,
    /// No fresh fix: the last position the controller used, moved by the velocity it
    /// commanded (at most [`MAX_DEAD_RECKONING_SLOTS`] slots in a row).
    DeadReckoned,
    /// No fresh fix for longer, or no estimate of the controller's own: the UAV is commanded
    /// to hover, at its dead-reckoned position (or its fix, or its start point, in that order).
    Held,
    /// A fresh, finite fix farther from the controller's own estimate than the UAV could have
    /// flown since ([`telemetry_gate_m`]): refused, and the position dead-reckoned as for a
    /// missing fix (a blind slot; held after [`MAX_DEAD_RECKONING_SLOTS`]).
    Rejected,
    /// A fix accepted only because blind slots had widened the gate: beyond
    /// [`telemetry_gate_m`]`(0)` of the dead-reckoned estimate. Either the fix is a glitch
    /// (the UAV is where it was reckoned) or the UAV drifted while blind (the fix is right),
    /// and nothing tells them apart. The controller plans on the fix, keeps the reckoned
    /// position as the other hypothesis, and commands the UAV to hover, which is safe wherever
    /// it is; the other UAVs keep d_min from both positions and the surface keeps both in
    /// front. It ends when a fix lands within the fresh gate of the other hypothesis (the
    /// glitch is over: that fix is used) or in a slot that does not follow (F1,
    /// docs/campaigns.md).
    Disputed,
}

impl TelemetryStatus {
    /// One character in the trace: `.` fresh, `d` dead-reckoned, `h` held, `x` rejected,
    /// `?` disputed.
    pub fn code(self) -> char {
        match self {
            TelemetryStatus::Fresh => '.',
            TelemetryStatus::DeadReckoned => 'd',
            TelemetryStatus::Held => 'h',
            TelemetryStatus::Rejected => 'x',
            TelemetryStatus::Disputed => '?',
        }
    }
}

/// Where the slot's CSI came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum CsiSource {
    /// Computed from the positions and the pose (the device had no estimate).
    Computed,
    /// The device's estimate, every entry finite.
    Measured,
    /// The device's estimate with `rows` rows refused (a NaN or infinite entry, or a power
    /// beyond [`CSI_GATE_DB`] of the computed row's): those rows computed from the positions
    /// instead.
    Repaired {
        /// Rows replaced (UAVs and targets together).
        rows: u8,
    },
}

/// What the controller made of its inputs: telemetry per UAV, the CSI, the encoder.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct InputReport {
    /// Per UAV, where its position came from.
    pub telemetry: [TelemetryStatus; UAVS],
    /// Where the CSI came from.
    pub csi: CsiSource,
    /// The encoder's pose disagreed with the last pose command (by more than
    /// [`POSE_TOLERANCE_M`] or [`POSE_TOLERANCE_RAD`]): the controller plans at the encoder's
    /// pose, and a pose command must be admissible from both ([`slot::hedge_pose`]).
    pub pose_mismatch: bool,
}

impl InputReport {
    /// Fresh telemetry, computed CSI, the encoder as commanded: what the golden traces have.
    pub fn is_plain(&self) -> bool {
        self.telemetry.iter().all(|t| *t == TelemetryStatus::Fresh) && self.csi == CsiSource::Computed && !self.pose_mismatch
    }
}

/// How far a measured CSI row's power may lie from the row the controller computes from the
/// positions and the pose (dB, either way): a factor of 100, room for fading and model error,
/// while a scale or gain glitch (an AGC error, a wrong unit) is caught.
pub const CSI_GATE_DB: f32 = 20.0;

/// Whether a measured CSI row may replace the computed one: every entry finite, and its power
/// within [`CSI_GATE_DB`] of the computed row's (compared as a ratio of squared norms, no log).
pub fn csi_row_plausible(measured: &[C32; ANTENNAS], computed: &[C32; ANTENNAS]) -> bool {
    if !measured.iter().all(|z| z.re.is_finite() && z.im.is_finite()) {
        return false;
    }
    let power = |row: &[C32; ANTENNAS]| row.iter().map(|z| z.norm_sqr()).sum::<f32>();
    let (pm, pc) = (power(measured), power(computed));
    // 10^(20/10) = 100. A computed row of power 0 (or not finite) cannot judge: accepted.
    const RATIO: f32 = 100.0;
    const _: () = assert!(CSI_GATE_DB == 20.0, "RATIO is 10^(CSI_GATE_DB / 10)");
    !(pc > 0.0 && pc.is_finite()) || (pm <= RATIO * pc && pc <= RATIO * pm)
}

/// Slots in a row a UAV may fly on dead reckoning before it is held (commanded to hover).
pub const MAX_DEAD_RECKONING_SLOTS: u32 = 4;
/// Fix noise the telemetry gate allows on top of the flight distance (m): GNSS-class error.
pub const TELEMETRY_GATE_MARGIN_M: f32 = 5.0;

/// The telemetry gate (m): how far a fresh fix may lie from the controller's estimate of the
/// UAV, `2·(1 + blind_slots)·v_max·Δt + TELEMETRY_GATE_MARGIN_M`. After `b` blind slots the
/// last fix is `b + 1` slots old, and both the UAV and the estimate are within
/// `(b + 1)·v_max·Δt` of it, so a fix of a UAV within its speed limit is never refused; one
/// beyond the gate is a glitch (a jump, a frame error), not a flight.
pub fn telemetry_gate_m(limits: &crate::constraints::Limits, blind_slots: u32) -> f32 {
    2.0 * (1 + blind_slots) as f32 * limits.uav_speed_mps_max * limits.slot_s + TELEMETRY_GATE_MARGIN_M
}
/// Largest disagreement of the encoder's centre with the last pose command, per axis (m).
pub const POSE_TOLERANCE_M: f32 = 1e-3;
/// Largest disagreement of the encoder's rotation with the last pose command, per axis (rad).
pub const POSE_TOLERANCE_RAD: f32 = 1e-3;

/// What the controller carries from one slot to the next (a few hundred bytes; the caller
/// owns it, one per controller, [`ControllerState::new`] at the start of an episode).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControllerState {
    last_slot: Option<usize>,
    position_m: [Vec3; UAVS],
    velocity_mps: [Vec3; UAVS],
    blind_slots: [u32; UAVS],
    /// Per UAV, the other hypothesis of a disputed fix ([`TelemetryStatus::Disputed`]).
    other_m: [Option<Vec3>; UAVS],
    pose_expected: Option<Pose>,
    /// The last pose command (kept across slots, unlike `pose_expected`): what the encoder
    /// must read for the next pose decision to trust it alone.
    pose_commanded: Option<Pose>,
    /// Where the surface may have been when the last command was given ([`pose_hypotheses`]):
    /// the first `pose_starts_n` entries. One: the encoder's pose, trusted. More: the
    /// hypotheses of a hedged decision (the truth was among them). None: no history.
    pose_starts: [Pose; POSE_STARTS],
    pose_starts_n: u8,
    /// The last command is, within the tolerance, one of its decision's hypotheses other than
    /// the command before (the hedge kept, or barely moved from, a pose an unexplained reading
    /// showed): an encoder that agrees with it proves nothing ([`pose_hypotheses`]).
    pose_command_kept_hypothesis: bool,
    /// The last slot's active set: a UAV that was not in it has no history.
    #[cfg(feature = "uav-presence")]
    active: ActiveUavs,
    /// The structured head's search from slot to slot ([`crate::head_search`]).
    #[cfg(feature = "structured-beam-head")]
    head_search: crate::head_search::HeadSearch,
    /// A site controller's last pose decision: the pose and its sensing capability, when the
    /// pose sensing guard knows it ([`slot::guard_pose_sensing`]).
    #[cfg(feature = "uav-stations")]
    pose_capability: Option<(Pose, f32)>,
    /// The mission's pose plan ([`ControllerState::plan_mission`]), while it holds.
    #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
    pose_plan: Option<crate::pose_plan::PosePlan>,
    /// The last pose half's slot and its price ([`crate::cost::CostModel::pose_half`]): the
    /// same slot's layer-2 allowance starts from it.
    pose_half_insn: Option<(usize, u64)>,
}

impl Default for ControllerState {
    fn default() -> Self {
        Self::new()
    }
}

impl ControllerState {
    /// No history: the first slot's telemetry must be fresh for the UAVs to fly.
    pub fn new() -> Self {
        Self {
            last_slot: None,
            position_m: [Vec3::zeros(); UAVS],
            velocity_mps: [Vec3::zeros(); UAVS],
            blind_slots: [0; UAVS],
            other_m: [None; UAVS],
            pose_expected: None,
            pose_commanded: None,
            pose_starts: [Pose { center_m: Vec3::zeros(), rotation_rad: [0.0; 3] }; POSE_STARTS],
            pose_starts_n: 0,
            pose_command_kept_hypothesis: false,
            #[cfg(feature = "uav-presence")]
            active: ActiveUavs::ALL,
            #[cfg(feature = "structured-beam-head")]
            head_search: crate::head_search::HeadSearch::new(),
            #[cfg(feature = "uav-stations")]
            pose_capability: None,
            #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
            pose_plan: None,
            pose_half_insn: None,
        }
    }
    /// No history but the positioner's setpoint: `pose` is its last command (the scenario's
    /// rest pose at boot, or a setpoint kept across a restart). The first pose decision then
    /// holds the encoder to it as every later one holds it to the last command, so an encoder
    /// that is off from slot 0 is hedged against instead of trusted alone (F2,
    /// docs/campaigns.md). [`ControllerState::new`] trusts the first reading.
    pub fn with_pose_command(pose: Pose) -> Self {
        Self { pose_expected: Some(pose), pose_commanded: Some(pose), pose_starts: [pose; POSE_STARTS], pose_starts_n: 1, ..Self::new() }
    }
    /// [`ControllerState::with_pose_command`] at the scenario's rest pose, the state at boot,
    /// which also knows the rest pose's sensing capability (a site controller's pose sensing
    /// guard, [`slot::guard_pose_sensing`], then computes one capability at its first decision
    /// instead of two; the decisions are the same).
    pub fn at_rest(s: &Scenario) -> Self {
        #[cfg(feature = "uav-stations")]
        {
            let capability = slot::pose_sensing_capability(s, &s.rest_pose);
            Self { pose_capability: Some((s.rest_pose, capability)), ..Self::with_pose_command(s.rest_pose) }
        }
        #[cfg(not(feature = "uav-stations"))]
        Self::with_pose_command(s.rest_pose)
    }
    /// Plans the mission's poses ([`crate::pose_plan`]) for `ctrl`: when the mission is set,
    /// before its first slot (a few million instructions, outside every slot). A site
    /// controller's only (observation layout 4 and the structured head, whose closed form
    /// the plan scores with); without hover stations there is no plan either, and the 6DMA
    /// actor decides every pose.
    #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
    pub fn plan_mission<P: ForwardPass>(&mut self, s: &Scenario, ctrl: &Controller<'_, P>) {
        self.pose_plan = ctrl.plan_mission(s);
    }
    /// The mission's pose plan, while it holds (`None` once a decision left it).
    #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
    pub fn pose_plan(&self) -> Option<&crate::pose_plan::PosePlan> {
        self.pose_plan.as_ref()
    }
    /// The pose the controller expects the encoder to read: its last command, or the last
    /// pose it planned at.
    pub fn pose_expected(&self) -> Option<&Pose> {
        self.pose_expected.as_ref()
    }
    /// Where UAV `m` is if its disputed fix is a glitch ([`TelemetryStatus::Disputed`]).
    pub fn disputed_position_m(&self, m: usize) -> Option<Vec3> {
        self.other_m.get(m).copied().flatten()
    }
}

fn finite3(v: &Vec3) -> bool {
    v.x.is_finite() && v.y.is_finite() && v.z.is_finite()
}

/// The positions a slot decides on, per [`TelemetryStatus`].
struct Resolved {
    position_m: [Vec3; UAVS],
    status: [TelemetryStatus; UAVS],
    blind: [u32; UAVS],
    other_m: [Option<Vec3>; UAVS],
}

impl Resolved {
    /// The other hypotheses of disputed fixes, packed at the front, and how many there are.
    fn others(&self) -> ([Vec3; UAVS], usize) {
        let mut out = [Vec3::zeros(); UAVS];
        let mut n = 0;
        for p in self.other_m.iter().flatten() {
            out[n] = *p;
            n += 1;
        }
        (out, n)
    }
}

fn resolve_telemetry(s: &Scenario, state: &ControllerState, input: &SlotInput) -> Resolved {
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
            r.position_m[m] = slot::absent_point(s, input.slot, m);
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

/// Most poses the surface may be at when the encoder is unexplained ([`pose_hypotheses`]).
pub const POSE_HYPOTHESES: usize = 8;
/// Most poses kept from a hedged decision as where the next command was given from.
pub const POSE_STARTS: usize = 4;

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
fn hypotheses_for(s: &Scenario, state: &ControllerState, reading: &Pose, t: &Resolved) -> PoseHypotheses {
    // The common case, the encoder reading the last command to the bit: nothing to gather.
    if state.pose_commanded.is_none_or(|c| c == *reading) && !state.pose_command_kept_hypothesis {
        return PoseHypotheses::reading_alone(reading);
    }
    let (known, n) = known_points(s, t);
    pose_hypotheses(s, state, reading, &known[..n])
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
fn pose_disagrees(state: &ControllerState, measured: &Pose) -> bool {
    state.pose_expected.as_ref().is_some_and(|expected| poses_differ(expected, measured))
}

/// Whether two poses differ by more than the encoder tolerance on any axis (NaN differs).
pub(crate) fn poses_differ(expected: &Pose, measured: &Pose) -> bool {
    let centre = (0..3).any(|i| !((measured.center_m[i] - expected.center_m[i]).abs() <= POSE_TOLERANCE_M));
    let rotation = (0..3).any(|i| !((measured.rotation_rad[i] - expected.rotation_rad[i]).abs() <= POSE_TOLERANCE_RAD));
    centre || rotation
}

/// A 6DMA decision: what the 6DMA actor read and proposed, and the shielded pose command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseDecision {
    /// o_6DMA as the actor read it (after any tap).
    pub observation: [f32; OBS_SIXDMA],
    /// What the actor proposed (after any tap), before the shield.
    pub action: [f32; ACT_SIXDMA],
    /// How the action was obtained (after any tap).
    pub status: InferenceStatus,
    /// The shielded command for the positioner.
    pub command: SixDmaCommand,
    /// Where the UAV positions came from; whether the encoder disagreed with the last command.
    pub input: InputReport,
    /// Whether the command is the mission's pose plan's ([`crate::pose_plan`]) rather than
    /// the actor's.
    #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
    pub planned: bool,
    /// Whether the command keeps the pose the decision started from (the encoder's reading).
    #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
    pub kept_pose: bool,
}

impl PoseDecision {
    /// Whether the decision kept the mission plan's pose: the shield passed a move of nothing
    /// (the actor's keep is a FALLBACK or a guard's hold).
    pub fn kept_plan(&self) -> bool {
        #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
        return self.planned && self.kept_pose && !self.command.shield.has(ShieldReport::FALLBACK);
        #[cfg(not(all(feature = "uav-stations", feature = "structured-beam-head")))]
        false
    }
}

/// The layer-2 decision of a slot: what the agents read and proposed, and the commands.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Layer2Decision {
    /// The UAV positions the controller decided on (fixes or estimates).
    pub positions_m: [Vec3; UAVS],
    /// Layer-2 observations as the actors read them (after any tap).
    pub observation: Observation,
    /// Actor outputs (after any tap), before the shield.
    pub action: Layer2Action,
    /// How each UAV action was obtained (after any tap).
    pub status_uav: [InferenceStatus; UAVS],
    /// How the beam action was obtained (after any tap).
    pub status_beam: InferenceStatus,
    /// The shielded commands, after the sensing guard: beams and UAV velocities.
    pub command: Layer2Command,
    /// What the controller made of the slot's inputs.
    pub input: InputReport,
    /// What the head search ran within the slot's allowance ([`crate::cost`]).
    pub search: crate::cost::SearchRun,
}

/// Everything the actuators receive for one slot ([`Controller::decide`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlotCommand {
    /// The 6DMA decision, in slots with `k % T_r == 0`: `pose.command.pose` goes to the positioner.
    pub pose: Option<PoseDecision>,
    /// Beams (to the radio) and velocities (to the UAVs).
    pub layer2: Layer2Decision,
}

/// Whether slot `slot` has a 6DMA decision: `k < K` and `k % T_r == 0`.
pub fn sixdma_due(s: &Scenario, slot: usize) -> bool {
    slot < s.slots && slot.is_multiple_of(s.sixdma_period_slots)
}

/// The 6DMA half of a slot ([`Controller::decide_pose`]); `None` is safe mode: no pose commands.
pub fn decide_pose<P: ForwardPass, H: SlotHooks>(
    ctrl: Option<&Controller<'_, P>>,
    s: &Scenario,
    state: &mut ControllerState,
    input: &SlotInput,
    hooks: &mut H,
) -> Option<PoseDecision> {
    let ctrl = ctrl?;
    if !sixdma_due(s, input.slot) {
        return None;
    }
    let slot = input.slot;
    let pose_mismatch = pose_disagrees(state, &input.pose);
    hooks.enter(Stage::SixDmaObserve);
    let telemetry = resolve_telemetry(s, state, input);
    let mut observation = slot::encode_sixdma_observation(s, &telemetry.position_m);
    // Absent UAVs: zeros in o_6DMA (the pose shield sees where they will join or where they
    // left: resolve_telemetry).
    #[cfg(feature = "uav-presence")]
    slot::mask_absent_sixdma(&mut observation, input.active);
    hooks.exit(Stage::SixDmaObserve);
    hooks.tap(slot, Tap::SixDmaObservation(&mut observation));
    hooks.enter(Stage::SixDmaAgent);
    let inference = ctrl.infer_sixdma(&observation);
    hooks.exit(Stage::SixDmaAgent);
    let mut action = inference.action;
    hooks.tap(slot, Tap::SixDmaAction(&mut action));
    hooks.enter(Stage::SixDmaShield);
    // Where UAVs with disputed fixes may be instead: kept in front too.
    let (others, n_others) = telemetry.others();
    let others = &others[..n_others];
    // The encoder off the last command and not explained by a stuck or slipping positioner:
    // a wrong encoder, perhaps with a disobeying positioner; the command must suit them all.
    let hypotheses = hypotheses_for(s, state, &input.pose, &telemetry);
    let poses = hypotheses.poses();
    // Planned from the reading, or from the one pose left when the reading is ruled out.
    let only_other = poses.len() == 1 && !hypotheses.first_is_reading;
    let from = if only_other { &poses[0] } else { &input.pose };
    // The mission's plan, from a trusted reading only (module pose_plan): a decision past it
    // or under another active set is the actor's; an untrusted reading ends it (the hedge
    // decides from then on).
    #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
    let planned = match &state.pose_plan {
        Some(plan) if poses.len() == 1 && hypotheses.first_is_reading => {
            #[cfg(feature = "uav-presence")]
            let active = input.active;
            #[cfg(not(feature = "uav-presence"))]
            let active = ActiveUavs::ALL;
            plan.command(s, slot, &input.pose, active, &telemetry.position_m, others)
        }
        Some(_) => {
            state.pose_plan = None;
            None
        }
        None => None,
    };
    // The actor's command (the plan's, where it has one, skips its shield).
    let actor_command = || {
        let mut command = slot::shield_sixdma_guarding(s, ctrl.scheme(), from, &telemetry.position_m, others, &action);
        if only_other {
            command.shield.set(ShieldReport::ENCODER_UNCONFIRMED);
        } else if poses.len() > 1 {
            command = slot::hedge_pose_among(
                s,
                poses,
                hypotheses.first_is_reading,
                hypotheses.command_index,
                &telemetry.position_m,
                others,
                command,
            );
        }
        command
    };
    #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
    let is_planned = planned.is_some();
    #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
    let mut command = planned.unwrap_or_else(actor_command);
    #[cfg(not(all(feature = "uav-stations", feature = "structured-beam-head")))]
    #[cfg_attr(not(feature = "uav-stations"), allow(unused_mut))]
    let mut command = actor_command();
    // A site controller (layout 4) keeps a pose that reaches Γ_min; only from a trusted
    // reading, where holding it is the shield's own fallback.
    #[cfg(feature = "uav-stations")]
    if ctrl.uav_layout() == UavLayout::Station && poses.len() == 1 && hypotheses.first_is_reading {
        let known = state.pose_capability.filter(|(p, _)| *p == input.pose).map(|(_, c)| c);
        let (guarded, capability) = slot::guard_pose_sensing(s, &input.pose, known, &telemetry.position_m, others, command);
        command = guarded;
        state.pose_capability = capability.map(|c| (command.pose, c));
    }
    hooks.exit(Stage::SixDmaShield);
    #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
    let kept_pose = command.pose == input.pose;
    let resent = state.pose_commanded == Some(command.pose);
    state.pose_expected = Some(command.pose);
    // A hold gives the positioner no new setpoint: the surface stays at one of this
    // decision's hypotheses, which the next decision starts from.
    if !command.hold {
        state.pose_commanded = Some(command.pose);
    }
    // Where the surface was when this command was given: the reading if it was trusted, else
    // the hypotheses it was hedged against (the first ones, if there are more).
    let n_starts = poses.len().min(POSE_STARTS);
    state.pose_starts[..n_starts].copy_from_slice(&poses[..n_starts]);
    state.pose_starts_n = n_starts as u8;
    // A command from a trusted reading is what it is; one that re-sends the last command keeps
    // what was known of that; any other is a kept hypothesis when it equals one that is not the
    // last command.
    state.pose_command_kept_hypothesis = if command.hold {
        // After a hold an encoder that agrees with the last command proves nothing.
        true
    } else if poses.len() == 1 {
        false
    } else if resent {
        state.pose_command_kept_hypothesis
    } else {
        // Within the tolerance: a small move from a wrong reading ends where that reading was.
        poses.iter().enumerate().any(|(i, p)| Some(i) != hypotheses.command_index && !poses_differ(p, &command.pose))
    };
    let input = InputReport { telemetry: telemetry.status, csi: CsiSource::Computed, pose_mismatch };
    let decision = PoseDecision {
        observation,
        action,
        status: status_after_tap(inference.status, &action),
        command,
        input,
        #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
        planned: is_planned,
        #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
        kept_pose,
    };
    let priced = crate::cost::CostModel::CORTEX_M4F.pose_half(
        decision.command.shield,
        decision.kept_plan(),
        ctrl.mode(),
        ctrl.storage()[UAVS + 1],
        ctrl.uav_layout(),
    );
    state.pose_half_insn = Some((slot, priced.iter().sum()));
    Some(decision)
}

/// The layer-2 half of a slot ([`Controller::decide_layer2`]); `None` is safe mode: every
/// agent's action is the safe action (hover unless the destination rule flies the UAV home,
/// MRT beams through the sensing guard).
pub fn decide_layer2<P: ForwardPass, H: SlotHooks>(
    ctrl: Option<&Controller<'_, P>>,
    s: &Scenario,
    state: &mut ControllerState,
    input: &SlotInput,
    hooks: &mut H,
) -> Layer2Decision {
    let slot = input.slot;
    let pose_mismatch = pose_disagrees(state, &input.pose);
    // This slot's pose half, priced (zero in a slot without one).
    let pose_half_insn = state.pose_half_insn.take().filter(|(k, _)| *k == slot).map_or(0, |(_, insn)| insn);
    hooks.enter(Stage::Observe);
    let telemetry = resolve_telemetry(s, state, input);
    let positions_m = telemetry.position_m;
    let array = PlacedArray::new(&input.pose, &s.elements_local_m);
    // The CSI once per slot: for the beam agent's observation and the beam shield's MRT.
    let (mut h_uav, mut h_target) = slot::model_channels(s, &array, &positions_m);
    let mut csi = CsiSource::Computed;
    if let Some(measured) = &input.csi {
        // Row by row: a row with a NaN or infinite entry, or whose power is implausible next
        // to the computed row's ([`csi_row_plausible`]), keeps the computed channel.
        let mut rows = 0u8;
        let uav = h_uav.iter_mut().zip(measured.uav.iter());
        for (h, m) in uav.chain(h_target.iter_mut().zip(measured.target.iter())) {
            if csi_row_plausible(m, h) {
                *h = *m;
            } else {
                rows += 1;
            }
        }
        csi = if rows == 0 { CsiSource::Measured } else { CsiSource::Repaired { rows } };
    }
    hooks.tap(slot, Tap::Channels(&mut h_uav, &mut h_target));
    #[cfg(feature = "uav-presence")]
    let active = input.active;
    #[cfg(not(feature = "uav-presence"))]
    let active = ActiveUavs::ALL;
    // An absent UAV's channel is not known: a zero row, which no beam serves.
    #[cfg(feature = "uav-presence")]
    for (m, h) in h_uav.iter_mut().enumerate() {
        if !active.contains(m) {
            *h = [C32::new(0.0, 0.0); ANTENNAS];
        }
    }
    let mut observation = slot::encode_observation(s, slot, &positions_m, &h_uav, &h_target);
    #[cfg(feature = "uav-stations")]
    if ctrl.is_some_and(|c| c.uav_layout() == UavLayout::Station) {
        slot::write_layout_4(s, &mut observation);
    }
    #[cfg(feature = "uav-presence")]
    slot::mask_absent(&mut observation, active);
    hooks.exit(Stage::Observe);
    hooks.tap(slot, Tap::Observation(&mut observation));
    let mut action = Layer2Action { uav: [[f32::NAN; ACT_UAV]; UAVS], beam: [f32::NAN; ACT_BEAM] };
    let mut status_uav = [InferenceStatus::Unavailable; UAVS];
    let mut beam_status = InferenceStatus::Unavailable;
    let mut head_params: Option<HeadParams> = None;
    if let Some(ctrl) = ctrl {
        for (m, (a, st)) in action.uav.iter_mut().zip(status_uav.iter_mut()).enumerate() {
            if !active.contains(m) {
                *st = InferenceStatus::Absent;
                continue;
            }
            hooks.enter(Stage::UavAgent(m as u8));
            let inference = ctrl.infer_uav_in(m, &observation);
            hooks.exit(Stage::UavAgent(m as u8));
            *a = inference.action;
            *st = inference.status;
        }
        hooks.enter(Stage::BeamAgent);
        let (beam, params) = ctrl.infer_beam_and_head(&observation.beam);
        head_params = params;
        hooks.exit(Stage::BeamAgent);
        action.beam = beam.action;
        beam_status = beam.status;
    }
    // Only the structured head's search reads them.
    #[cfg(not(feature = "structured-beam-head"))]
    let _ = head_params;
    hooks.tap(slot, Tap::Layer2Action(&mut action));
    for (st, a) in status_uav.iter_mut().zip(action.uav.iter()) {
        *st = status_after_tap(*st, a);
    }
    let status_beam = status_after_tap(beam_status, &action.beam);

    hooks.enter(Stage::Shield);
    // A disputed UAV hovers: the one command safe at both of its positions.
    let hold = telemetry.status.map(|t| matches!(t, TelemetryStatus::Held | TelemetryStatus::Disputed));
    let (others, n_others) = telemetry.others();
    // UAVs that will join appear at their starts: the present ones keep d_min from them.
    #[cfg(feature = "uav-presence")]
    let (others, n_others) = {
        let mut all = [Vec3::zeros(); 2 * UAVS];
        all[..n_others].copy_from_slice(&others[..n_others]);
        let (waiting, n_waiting) = slot::waiting_starts(s, slot);
        all[n_others..n_others + n_waiting].copy_from_slice(&waiting[..n_waiting]);
        (all, n_others + n_waiting)
    };
    let others = &others[..n_others];
    // While the encoder is unexplained, UAV moves stay in front of every pose it may hide.
    let hypotheses = hypotheses_for(s, state, &input.pose, &telemetry);
    let poses = hypotheses.poses();
    let mut planes = [FrontPlane::of(&array); POSE_HYPOTHESES];
    for (i, (plane, pose)) in planes.iter_mut().zip(poses.iter()).enumerate() {
        if i > 0 || !hypotheses.first_is_reading {
            *plane = FrontPlane::of_pose(pose);
        }
    }
    // The slot's allowance (crate::cost): the stages whose work the input decides take what
    // the rest leaves of the budget; a pass or a slot whose rest does not fit at its worst (the
    // pose half, the observations, the agents, the shield with the beams' fallback and every
    // plane, the sensing guard) runs every stage in full.
    let absent: [bool; UAVS] = core::array::from_fn(|m| status_uav[m] == InferenceStatus::Absent);
    let second_plane = poses.len() > 1 || !hypotheses.first_is_reading;
    let allowance = ctrl.map(|c| c.allowance(&absent, second_plane, pose_half_insn));
    let max_spacing_rounds = allowance.map_or(usize::MAX, |a| a.max_spacing_rounds);
    let mut command = slot::decode_and_shield_around(
        s,
        slot,
        &planes[..poses.len()],
        &positions_m,
        &action,
        &h_uav,
        &hold,
        others,
        active,
        max_spacing_rounds,
    );
    if poses.len() > 1 || !hypotheses.first_is_reading {
        command.shield_uav.set(ShieldReport::ENCODER_UNCONFIRMED);
    }
    // No UAV to serve: the beams serve sensing alone.
    #[cfg(feature = "uav-presence")]
    if active.count() == 0 {
        command.beams = crate::shield::sensing_only_beams(&h_target, s.limits.tx_power_w_max);
    }
    // The search's sensing direction, reused by the guard (the winner misses Γ_min when even
    // full sensing cannot meet it, and the guard then blends it again).
    let mut direction = None;
    let mut search = crate::cost::SearchRun::default();
    #[cfg(feature = "structured-beam-head")]
    if let (Some(params), true) = (&head_params, active.count() > 0) {
        // The search takes what the slot has left, the guard after it kept in reserve: its
        // starts and as many probes as fit, or nothing (the shield's beams stay).
        let model = crate::cost::CostModel::CORTEX_M4F;
        let allowance = allowance.and_then(|a| a.search(&model, &command, crate::head_search::HEAD_PROBES));
        if let Some(allowed) = allowance {
            let probes = allowed.probes as usize;
            let searched =
                search_command_beams(s, slot, &mut command, params, &observation.beam, &h_uav, &h_target, &mut state.head_search, probes);
            if let Some(searched) = searched {
                direction = searched.direction;
                search = allowed;
            }
        }
    }
    #[cfg(not(feature = "structured-beam-head"))]
    let _ = &mut direction;
    let changed = guard_command_sensing(s, &mut command, &h_uav, &h_target, direction.as_ref());
    search.guarded_after = search.ran && changed;
    hooks.exit(Stage::Shield);

    state.last_slot = Some(slot);
    state.position_m = positions_m;
    state.velocity_mps = command.velocity_mps;
    state.blind_slots = telemetry.blind;
    state.other_m = telemetry.other_m;
    state.pose_expected = Some(input.pose);
    #[cfg(feature = "uav-presence")]
    {
        state.active = active;
    }
    let input = InputReport { telemetry: telemetry.status, csi, pose_mismatch };
    Layer2Decision { positions_m, observation, action, status_uav, status_beam, command, input, search }
}

/// Both halves of a slot in one call ([`Controller::decide`]); layer 2 is planned at the
/// commanded pose, and a CSI estimate is dropped when the pose moves (it was measured at the
/// old pose).
pub fn decide<P: ForwardPass, H: SlotHooks>(
    ctrl: Option<&Controller<'_, P>>,
    s: &Scenario,
    state: &mut ControllerState,
    input: &SlotInput,
    hooks: &mut H,
) -> SlotCommand {
    let pose = decide_pose(ctrl, s, state, input, hooks);
    let layer2 = match &pose {
        Some(d) => {
            let moved = SlotInput { pose: d.command.pose, csi: None, ..*input };
            let mut layer2 = decide_layer2(ctrl, s, state, &moved, hooks);
            layer2.input.pose_mismatch |= d.input.pose_mismatch;
            layer2
        }
        None => decide_layer2(ctrl, s, state, input, hooks),
    };
    SlotCommand { pose, layer2 }
}

impl<P: ForwardPass> Controller<'_, P> {
    /// One slot: the 6DMA decision when due, then layer 2 planned at the commanded pose.
    /// For a positioner that may not reach its command within the slot, call
    /// [`Controller::decide_pose`], move, read the encoder, then [`Controller::decide_layer2`].
    pub fn decide<H: SlotHooks>(&self, scenario: &Scenario, state: &mut ControllerState, input: &SlotInput, hooks: &mut H) -> SlotCommand {
        decide(Some(self), scenario, state, input, hooks)
    }
    /// The 6DMA decision, in slots with `k % T_r == 0` (else `None`): o_6DMA from the
    /// positions, the 6DMA actor, the pose shield from the encoder's pose.
    pub fn decide_pose<H: SlotHooks>(
        &self,
        scenario: &Scenario,
        state: &mut ControllerState,
        input: &SlotInput,
        hooks: &mut H,
    ) -> Option<PoseDecision> {
        decide_pose(Some(self), scenario, state, input, hooks)
    }
    /// Beams and UAV velocities at the pose in force (`input.pose`: the encoder, read after
    /// any move): CSI, observations, the UAV and beam actors, the shield, the sensing guard.
    pub fn decide_layer2<H: SlotHooks>(
        &self,
        scenario: &Scenario,
        state: &mut ControllerState,
        input: &SlotInput,
        hooks: &mut H,
    ) -> Layer2Decision {
        decide_layer2(Some(self), scenario, state, input, hooks)
    }
}

/// Safe mode, for a device whose blobs were refused at boot: [`decide`] with no actors (no
/// pose commands; hover unless the destination rule flies a UAV home; MRT beams through the
/// sensing guard). Never panics; every hard constraint still holds.
pub fn decide_safe_mode<H: SlotHooks>(scenario: &Scenario, state: &mut ControllerState, input: &SlotInput, hooks: &mut H) -> SlotCommand {
    decide(None::<&Controller<'_, InferenceMode>>, scenario, state, input, hooks)
}

/// A structured head's beams searched on the controller's own channels from the head's
/// parameters `params` on the beam observation `obs_beam` ([`crate::head_search`], `probes`
/// probes; the controller runs [`crate::head_search::HEAD_PROBES`]), before the sensing guard.
/// `h_uav` has zero rows for absent UAVs, and at least one is present. Nothing changes in a
/// 6DMA slot (`slot`: the worst slot of the budget already holds the pose's agent and shield,
/// and a pose that moves makes the kept parameters stale) or for fallback beams: then `None`.
/// When it searched, the slot's sensing direction if it exists, for
/// [`guard_command_sensing`].
#[cfg(feature = "structured-beam-head")]
#[allow(clippy::too_many_arguments)]
pub fn search_command_beams(
    s: &Scenario,
    slot: usize,
    command: &mut Layer2Command,
    params: &HeadParams,
    obs_beam: &[f32; OBS_BEAM],
    h_uav: &[[C32; ANTENNAS]; UAVS],
    h_target: &[[C32; ANTENNAS]; TARGETS],
    search: &mut crate::head_search::HeadSearch,
    probes: usize,
) -> Option<Searched> {
    if slot.is_multiple_of(s.sixdma_period_slots) || command.shield_beam.has(ShieldReport::FALLBACK) {
        return None;
    }
    let r = &s.radio;
    let scorer = crate::head_search::HeadScorer::new(h_uav, h_target, r.noise_comm_w, r.noise_sense_w, s.limits.sensing_snr_min);
    let p_max = s.limits.tx_power_w_max;
    let mut best = search.starts(s, params, obs_beam, &command.beams, &scorer);
    if probes > 0 {
        best = search.probe(s, obs_beam, &scorer, best, probes);
    }
    // Verified like any beams (finite, within P_max): the winner goes out as the scorer
    // guarded it (the controller's guard after this then finds Γ_min met). Else the shield's
    // beams stay, and that guard guards them.
    if crate::constraints::check_tx_power(best.beams.as_flattened(), p_max).is_none() {
        command.beams = best.guarded;
        if best.guard_changed {
            command.shield_beam.set(ShieldReport::SENSING_GUARDED);
        }
    }
    Some(Searched { direction: scorer.direction().copied() })
}

/// A head search that ran ([`search_command_beams`]).
#[cfg(feature = "structured-beam-head")]
#[derive(Clone, Copy, Debug)]
pub struct Searched {
    /// The slot's sensing direction (`None`: the targets' Gram matrix is degenerate).
    pub direction: Option<[C32; ANTENNAS]>,
}

/// The controller's sensing guard on shielded layer-2 commands
/// ([`crate::shield::guard_sensing_serving`] with the scenario's Γ_min and sensing noise, on the
/// controller's channels: absent UAVs' rows zero): blended beams are flagged
/// [`ShieldReport::SENSING_GUARDED`] in `command.shield_beam`. `direction`: the slot's sensing
/// direction when at hand ([`search_command_beams`] returns it), else computed when needed.
/// Returns whether the guard changed the beams.
pub fn guard_command_sensing(
    scenario: &crate::scenario::Scenario,
    command: &mut Layer2Command,
    h_uav: &[[C32; ANTENNAS]; UAVS],
    h_target: &[[C32; ANTENNAS]; TARGETS],
    direction: Option<&[C32; ANTENNAS]>,
) -> bool {
    let changed = crate::shield::guard_sensing_serving(
        &mut command.beams,
        h_uav,
        h_target,
        direction,
        scenario.radio.noise_sense_w,
        scenario.limits.sensing_snr_min,
    );
    if changed {
        command.shield_beam.set(ShieldReport::SENSING_GUARDED);
    }
    changed
}

/// A tap may have replaced a finite output with NaN: say so.
fn status_after_tap(status: InferenceStatus, action: &[f32]) -> InferenceStatus {
    if status == InferenceStatus::Ok && !action.iter().all(|x| x.is_finite()) { InferenceStatus::NonFiniteOutput } else { status }
}
