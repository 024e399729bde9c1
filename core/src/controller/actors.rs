//! The loaded controller: weight blobs → checked actors, and one forward pass per actor
//! and pass. Owns [`Controller`] and its loading errors; knows nothing of a slot's inputs or
//! state.

use core::fmt::{self, Write};

use crate::beam_head::BeamHead;
use crate::blob::{self, AgentKind, BlobError, Scheme};
use crate::mlp::{Actor, Numeric, WeightLengthError};
use crate::scenario::*;
use crate::slot::Observation;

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
    /// This UAV blob carries other hover stations than the first one ([`blob::BlobMeta::stations_m`]).
    StationsMismatch,
}

/// Why a controller cannot play a scenario's mission ([`Controller::mission`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MissionError {
    /// The scenario is not one the controller can play (a site controller whose blobs carry no
    /// stations, on a scenario without them; or stations outside the flight area).
    Scenario(crate::scenario::ScenarioError),
    /// The scenario's hover layout is not the one the UAV blobs were trained with.
    StationsDiffer {
        /// The stations the blobs carry (m).
        blobs_m: [crate::geometry::Vec3; UAVS],
        /// The scenario's `uav.hover_layout_m` (m).
        scenario_m: [crate::geometry::Vec3; UAVS],
    },
}

impl fmt::Display for MissionError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let list = |f: &mut fmt::Formatter<'_>, s: &[crate::geometry::Vec3; UAVS]| -> fmt::Result {
            f.write_char('[')?;
            for (i, p) in s.iter().enumerate() {
                write!(f, "{}[{:.3}, {:.3}, {:.3}]", if i > 0 { ", " } else { "" }, p.x, p.y, p.z)?;
            }
            f.write_char(']')
        };
        match self {
            MissionError::Scenario(e) => write!(f, "{e}"),
            MissionError::StationsDiffer { blobs_m, scenario_m } => {
                f.write_str("`uav.hover_layout_m` is ")?;
                list(f, scenario_m)?;
                f.write_str(", but the controller's UAV agents were trained with the stations ")?;
                list(f, blobs_m)?;
                f.write_str(": play the site they were trained for, or leave the line out to use theirs")
            }
        }
    }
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
            LoadErrorKind::StationsMismatch => f.write_str("carries other hover stations than UAV agent 0's blob"),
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
        BlobError::NonFiniteStation { station } => write!(f, "hover station {station} is NaN or infinite"),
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
    /// The slot's budget had no room for the actor (a slot with a pose decision whose worst
    /// case does not fit, [`crate::cost`]): a UAV agent's last action is reused, the beam
    /// agent's action is all NaN (the shield's MRT).
    OverBudget,
    /// The mission's pose plan decided the 6DMA command ([`crate::pose_plan`]): the 6DMA
    /// actor, whose action it does not read, did not run; the action is all NaN.
    Planned,
}

impl InferenceStatus {
    /// One character in the trace: `.` ok, `i` input refused, `o` output refused, `s` safe
    /// mode, `a` absent, `b` over budget, `p` the plan decided.
    pub fn code(self) -> char {
        match self {
            InferenceStatus::Ok => '.',
            InferenceStatus::NonFiniteInput => 'i',
            InferenceStatus::NonFiniteOutput => 'o',
            InferenceStatus::Unavailable => 's',
            InferenceStatus::Absent => 'a',
            InferenceStatus::OverBudget => 'b',
            InferenceStatus::Planned => 'p',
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
    /// The hover stations the UAV blobs were trained with (observation layout 4, blob format
    /// 2); `None` otherwise.
    stations_m: Option<[crate::geometry::Vec3; UAVS]>,
}

/// The hover stations a blob carries ([`blob::BlobMeta::stations_m`]).
type BlobStations = Option<[[f32; 3]; UAVS]>;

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
) -> Result<(Actor<'a, I, H1, H2, O>, Scheme, BlobStations), LoadError> {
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
    Ok((actor, meta.scheme, meta.stations_m))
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
    fn load(bytes: &'a [u8], index: u8, layout: UavLayout) -> Result<(Self, Scheme, BlobStations), LoadError> {
        match layout {
            #[cfg(feature = "uav-neighbours")]
            UavLayout::Neighbours => load_actor(bytes, AgentKind::Uav, index, layout).map(|(a, s, st)| (UavNet::Neighbours(a), s, st)),
            // One call for both layout-2-shaped nets: each call site of `load_actor` is a copy
            // of the blob decoder in the image.
            // The correlation layout's UAV actors are layout 2's (Controller::correlation).
            _ => load_actor(bytes, AgentKind::Uav, index, layout)
                .map(|(a, s, st)| (if layout == UavLayout::Station { UavNet::Station(a) } else { UavNet::Plain(a) }, s, st)),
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
        Ok((a, s, _)) => return Ok((BeamNet::Direct(a), s)),
        Err(e) if e.kind == LoadErrorKind::Blob(BlobError::ShapeMismatch) => e,
        Err(e) => return Err(e),
    };
    #[cfg(feature = "structured-beam-head")]
    {
        let second =
            load_actor::<OBS_BEAM, ACTOR_HIDDEN, ACTOR_HIDDEN, { crate::beam_head::HEAD_PARAMS }>(bytes, AgentKind::Beam, 0, layout);
        #[cfg(feature = "direct-beam-head")]
        return second.map(|(a, s, _)| (BeamNet::Structured(a), s)).map_err(|_| first);
        #[cfg(not(feature = "direct-beam-head"))]
        return second.map(|(a, s, _)| (BeamNet::Structured(a), s));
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
        let (u0, scheme, stations) = UavNet::load(blobs.uav[0], 0, layout)?;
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
            let (actor, s, st) = UavNet::load(bytes, m as u8, layout)?;
            same_scheme(s, AgentKind::Uav, m as u8)?;
            // A site controller's UAV blobs all carry the stations of UAV agent 0's.
            if layout == UavLayout::Station && st != stations {
                return Err(LoadError { agent: AgentKind::Uav, index: m as u8, kind: LoadErrorKind::StationsMismatch });
            }
            *slot = actor;
            crc[m] = blob_crc(bytes);
        }
        let (beam, s) = load_beam(blobs.beam, layout)?;
        same_scheme(s, AgentKind::Beam, 0)?;
        let (sixdma, s, _) = load_actor(blobs.sixdma, AgentKind::SixDma, 0, layout)?;
        same_scheme(s, AgentKind::SixDma, 0)?;
        crc[UAVS] = blob_crc(blobs.beam);
        crc[UAVS + 1] = blob_crc(blobs.sixdma);
        let correlation = cfg!(feature = "beam-correlation") && layout == UavLayout::Correlation;
        let stations_m =
            if layout == UavLayout::Station { stations.map(|s| s.map(|p| crate::geometry::Vec3::new(p[0], p[1], p[2]))) } else { None };
        Ok(Self { pass, scheme, uav, beam, sixdma, crc, correlation, slot_budget_insn: crate::cost::SLOT_BUDGET_INSN, stations_m })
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
    /// Whether this controller can serve the mission in `s` ([`Controller::mission`]): a
    /// controller whose UAV agents read hover stations (observation layout 4) needs the site's
    /// stations, from its blobs or the scenario, and the two must agree.
    pub fn check_mission(&self, s: &Scenario) -> Result<(), MissionError> {
        self.mission(s).map(|_| ())
    }
    /// The scenario this controller plays for `s`: `s` itself, or, for a site controller whose
    /// blobs carry the site's stations ([`Controller::stations_m`]) and a scenario without a
    /// hover layout, `s` with the blobs' stations. A scenario whose stations differ from the
    /// blobs' is refused, naming both; a site controller with neither is refused too.
    pub fn mission(&self, s: &Scenario) -> Result<Scenario, MissionError> {
        if self.uav_layout() != UavLayout::Station {
            return Ok(*s);
        }
        match (self.stations_m, s.hover_layout_m) {
            (Some(blobs_m), Some(scenario_m)) if blobs_m != scenario_m => Err(MissionError::StationsDiffer { blobs_m, scenario_m }),
            (_, Some(_)) => Ok(*s),
            (Some(blobs_m), None) => {
                let filled = Scenario { hover_layout_m: Some(blobs_m), ..*s };
                filled.validate().map_err(MissionError::Scenario)?;
                Ok(filled)
            }
            (None, None) => Err(MissionError::Scenario(crate::scenario::ScenarioError {
                key: "uav.hover_layout_m",
                reason: "is missing, and the controller's UAV agents read hover stations (observation layout 4) that their blobs do not carry: add the site's line (`sixdma scenario layout` prints one)",
            })),
        }
    }
    /// The hover stations the UAV blobs were trained with (a site controller's, blob format 2).
    pub fn stations_m(&self) -> Option<&[crate::geometry::Vec3; UAVS]> {
        self.stations_m.as_ref()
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
        self.allowance_running(absent, true, second_plane, pose_half_insn)
    }
    /// [`Controller::allowance`] with the UAV agents of `idle` (absent, or holding their last
    /// action) and, unless `beam`, the beam agent left out.
    pub fn allowance_running(&self, idle: &[bool; UAVS], beam: bool, second_plane: bool, pose_half_insn: u64) -> crate::cost::Allowance {
        let m = crate::cost::CostModel::CORTEX_M4F;
        let before = pose_half_insn
            + m.observe(self.uav_layout() == UavLayout::Station)
            + m.layer2_agents_running(idle, beam, self.mode(), &self.storage(), self.beam_head());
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
    /// UAVs' positions: [`crate::slot::uav_observation_with_neighbours`]) from `observation`.
    pub fn infer_uav_in(&self, m: usize, observation: &Observation) -> Inference<ACT_UAV> {
        match (self.uav.get(m), observation.uav.get(m)) {
            (Some(UavNet::Plain(_) | UavNet::Station(_)), Some(o)) => self.infer_uav(m, o),
            #[cfg(feature = "uav-neighbours")]
            (Some(UavNet::Neighbours(_)), Some(_)) => match crate::slot::uav_observation_with_neighbours(observation, m) {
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
