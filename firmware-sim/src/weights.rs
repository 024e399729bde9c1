//! Weight blob sets: the directory layout the trainer writes (docs/weight-blob.md,
//! "Weight directory"), and a deterministic random generator so the simulation and the
//! firmware run before any training.

use std::fmt;
use std::path::{Path, PathBuf};

use sixdma_core::beam_head::BeamHead;
use sixdma_core::blob::{self, AgentKind, BlobMeta, Scheme};
use sixdma_core::controller::{Controller, InferenceMode, LoadError, WeightBlobs};
use sixdma_core::mlp::{LayerShape, Numeric};
use sixdma_core::rng::SplitMix64;
use sixdma_core::scenario::{FINGERPRINT, SixDmaActor, UAVS, UavActor, UavLayout};

/// Largest blob file accepted: the biggest actor is ~40 KB; anything far larger is not ours.
pub const BLOB_BYTES_MAX: u64 = 1 << 20;

/// File name of each controller slot in a weight directory, in load order.
pub fn blob_file_names() -> [String; UAVS + 2] {
    core::array::from_fn(|i| match i {
        i if i < UAVS => format!("uav{i}.blob"),
        i if i == UAVS => "beam.blob".to_string(),
        _ => "sixdma.blob".to_string(),
    })
}

/// Position of a load error's slot in [`blob_file_names`].
fn slot_of(e: &LoadError) -> usize {
    match e.agent {
        AgentKind::Uav => (e.index as usize).min(UAVS - 1),
        AgentKind::Beam => UAVS,
        AgentKind::SixDma => UAVS + 1,
    }
}

/// Blob bytes in `u32` storage, so that they start on a 4-byte boundary (the fast path).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AlignedBlob {
    words: Vec<u32>,
    len: usize,
}

impl AlignedBlob {
    pub fn from_bytes(bytes: &[u8]) -> Self {
        let mut words = vec![0u32; bytes.len().div_ceil(4)];
        bytemuck::cast_slice_mut::<u32, u8>(&mut words)[..bytes.len()].copy_from_slice(bytes);
        Self { words, len: bytes.len() }
    }
    pub fn bytes(&self) -> &[u8] {
        &bytemuck::cast_slice::<u32, u8>(&self.words)[..self.len]
    }
}

/// Why a weight set could not be used.
#[derive(Debug)]
pub enum WeightsError {
    /// The file could not be read (missing, unreadable, too large).
    Io { path: PathBuf, reason: String },
    /// The blob was read but the controller refused it.
    Blob { path: PathBuf, error: LoadError },
}

impl fmt::Display for WeightsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            WeightsError::Io { path, reason } => write!(f, "{}: {reason}", path.display()),
            WeightsError::Blob { path, error } => write!(f, "{}: {error}", path.display()),
        }
    }
}

impl std::error::Error for WeightsError {}

/// Six blobs, UAV agents first, then beam, then 6DMA, and where they came from.
#[derive(Clone, Debug)]
pub struct WeightSet {
    pub blobs: [AlignedBlob; UAVS + 2],
    /// Per blob, what error messages call it (a path, or `random:<name>`).
    pub origins: [PathBuf; UAVS + 2],
    /// One line for reports: the directory, or the generator and its seed.
    pub description: String,
}

/// He-uniform bound `sqrt(6 / fan_in)`: keeps ReLU activations O(1) layer after layer.
fn he_bound(fan_in: u16) -> f32 {
    (6.0 / fan_in.max(1) as f32).sqrt()
}

/// Bias bound of the random generator: small but non-zero, so every weight word matters.
const BIAS_BOUND: f32 = 0.1;

/// How the words of a generated weight set are drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum WordDraw {
    /// He-uniform weights and small biases ([`WeightSet::random`]).
    HeUniform,
    /// Every word ±this magnitude, the sign seeded: finite extremes that saturate every
    /// output (Q16.16 storage saturates at ±32768).
    Extreme(f32),
}

/// Generated weights of one actor, as 4-byte little-endian words in `storage`.
fn random_weights(rng: &mut SplitMix64, shapes: &[LayerShape], storage: Numeric, how: WordDraw) -> Vec<u8> {
    let mut out = Vec::new();
    for s in shapes {
        let bound = he_bound(s.inputs);
        let n_weights = s.inputs as usize * s.outputs as usize;
        for i in 0..s.words() {
            let x = match how {
                WordDraw::HeUniform => rng.symmetric_f32() * if i < n_weights { bound } else { BIAS_BOUND },
                WordDraw::Extreme(a) => {
                    if rng.unit_f32() < 0.5 {
                        -a
                    } else {
                        a
                    }
                }
            };
            let bits = match storage {
                Numeric::F32 => x.to_bits(),
                // Round to the nearest Q16.16 value; `as` saturates (He-uniform: |x| < 1).
                Numeric::Q16_16 => ((x as f64 * 65536.0).round() as i32) as u32,
            };
            out.extend_from_slice(&bits.to_le_bytes());
        }
    }
    out
}

/// A complete blob for one controller slot.
pub fn encode_blob(agent: AgentKind, index: u8, scheme: Scheme, storage: Numeric, shapes: &[LayerShape], weights: &[u8]) -> Vec<u8> {
    encode_blob_on(agent, index, scheme, storage, shapes, weights, FINGERPRINT)
}

/// [`encode_blob`] for the observation layout whose fingerprint is `fingerprint`
/// (`UavLayout::fingerprint`).
pub fn encode_blob_on(
    agent: AgentKind,
    index: u8,
    scheme: Scheme,
    storage: Numeric,
    shapes: &[LayerShape],
    weights: &[u8],
    fingerprint: u64,
) -> Vec<u8> {
    let mut layers = heapless::Vec::new();
    for s in shapes {
        // At most 3 layers per actor, MAX_LAYERS is 4.
        let _ = layers.push(*s);
    }
    let meta =
        BlobMeta { agent, agent_index: index, scheme, numeric: storage, fingerprint, layers, stations_m: None, padding: &[], weights };
    let mut buf = vec![0u8; blob::encoded_len_max(weights.len())];
    match blob::encode(&meta, &mut buf) {
        Ok(n) => buf.truncate(n),
        // encoded_len_max bounds the size, and the metadata is plain data: unreachable.
        Err(e) => unreachable!("encoding a well-formed blob failed: {e:?}"),
    }
    buf
}

impl WeightSet {
    /// Deterministic random weights (He-uniform, SplitMix64 seeded per agent from `seed`),
    /// stored as `storage` words.
    pub fn random(seed: u64, storage: Numeric, scheme: Scheme) -> Self {
        Self::random_with_head(seed, storage, scheme, BeamHead::Direct)
    }

    /// [`WeightSet::random`] with a beam actor of either head (the structured one has
    /// [`HeadActor`]'s shapes: 2M outputs).
    pub fn random_with_head(seed: u64, storage: Numeric, scheme: Scheme, head: BeamHead) -> Self {
        Self::generated(seed, storage, scheme, head, WordDraw::HeUniform)
    }

    /// A generated set: every word drawn as `how` says, SplitMix64 seeded per agent from `seed`.
    pub fn generated(seed: u64, storage: Numeric, scheme: Scheme, head: BeamHead, how: WordDraw) -> Self {
        Self::generated_with(seed, storage, scheme, head, how, false, UavLayout::Plain)
    }

    /// [`WeightSet::random_with_head`] with one shared UAV actor: UAV 0's weights in every UAV
    /// slot, agent index [`sixdma_core::blob::SHARED_UAV_INDEX`], byte-identical blobs (what
    /// `sixdma export` writes for `--shared-uav-actor`; the firmware embeds it once).
    pub fn random_shared_uav(seed: u64, storage: Numeric, scheme: Scheme, head: BeamHead) -> Self {
        Self::generated_with(seed, storage, scheme, head, WordDraw::HeUniform, true, UavLayout::Plain)
    }

    /// [`WeightSet::random_shared_uav`] on observation layout 4 (the hover stations,
    /// `UavLayout::Station`): the kind of set the main job exports, for an image built with
    /// the `uav-stations` feature.
    pub fn random_stations(seed: u64, storage: Numeric, scheme: Scheme, head: BeamHead) -> Self {
        Self::generated_with(seed, storage, scheme, head, WordDraw::HeUniform, true, UavLayout::Station)
    }

    fn generated_with(
        seed: u64,
        storage: Numeric,
        scheme: Scheme,
        head: BeamHead,
        how: WordDraw,
        shared_uav: bool,
        layout: UavLayout,
    ) -> Self {
        let names = blob_file_names();
        let beam_shapes: &[LayerShape] = &head.shapes();
        let blobs = core::array::from_fn(|i| {
            // A distinct stream per slot: the same seed gives the same blob for a slot
            // whatever the other slots are.
            let stream = if shared_uav && i < UAVS { 0 } else { i as u64 };
            let mut rng = SplitMix64::new(seed ^ (0x9E37_79B9_7F4A_7C15u64.wrapping_mul(stream + 1)));
            let (agent, index, shapes): (AgentKind, u8, &[LayerShape]) = match i {
                i if i < UAVS && shared_uav => (AgentKind::Uav, sixdma_core::blob::SHARED_UAV_INDEX, &UavActor::SHAPES),
                i if i < UAVS => (AgentKind::Uav, i as u8, &UavActor::SHAPES),
                i if i == UAVS => (AgentKind::Beam, 0, beam_shapes),
                _ => (AgentKind::SixDma, 0, &SixDmaActor::SHAPES),
            };
            let words = random_weights(&mut rng, shapes, storage, how);
            AlignedBlob::from_bytes(&encode_blob_on(agent, index, scheme, storage, shapes, &words, layout.fingerprint()))
        });
        let storage_name = match storage {
            Numeric::F32 => "f32",
            Numeric::Q16_16 => "q16.16",
        };
        let head_name = match head {
            BeamHead::Direct => "",
            BeamHead::Structured => ", structured beam head",
        };
        let head_name = if shared_uav { format!("{head_name}, one shared UAV actor") } else { head_name.to_string() };
        let head_name = if layout == UavLayout::Plain { head_name } else { format!("{head_name}, layout {}", layout.version()) };
        let draw_name = match how {
            WordDraw::HeUniform => "random (He-uniform".to_string(),
            WordDraw::Extreme(a) => format!("extreme (every word ±{a:e}"),
        };
        Self {
            blobs,
            origins: names.map(|n| PathBuf::from(format!("random:{n}"))),
            description: format!("{draw_name}, weights seed {seed}, {storage_name} storage{head_name})"),
        }
    }

    /// Reads `DIR/uav0.blob … uav{M-1}.blob, beam.blob, sixdma.blob`. Contents are verified
    /// by [`WeightSet::controller`].
    pub fn load_dir(dir: &Path) -> Result<Self, WeightsError> {
        let names = blob_file_names();
        let mut blobs = Vec::with_capacity(names.len());
        let mut origins = Vec::with_capacity(names.len());
        for name in names.iter() {
            let path = dir.join(name);
            let io = |reason: String| WeightsError::Io { path: path.clone(), reason };
            let len = std::fs::metadata(&path).map_err(|e| io(format!("cannot read weight blob: {e}")))?.len();
            if len > BLOB_BYTES_MAX {
                return Err(io(format!("{len} bytes is larger than any weight blob ({BLOB_BYTES_MAX} at most)")));
            }
            let bytes = std::fs::read(&path).map_err(|e| io(format!("cannot read weight blob: {e}")))?;
            blobs.push(AlignedBlob::from_bytes(&bytes));
            origins.push(path);
        }
        let count = || WeightsError::Io { path: dir.to_path_buf(), reason: "internal: blob count".into() };
        Ok(Self {
            blobs: blobs.try_into().map_err(|_| count())?,
            origins: origins.try_into().map_err(|_| count())?,
            description: format!("directory {}", dir.display()),
        })
    }

    /// Writes the set in the directory layout (creating the directory).
    pub fn write_dir(&self, dir: &Path) -> std::io::Result<()> {
        std::fs::create_dir_all(dir)?;
        for (name, b) in blob_file_names().iter().zip(self.blobs.iter()) {
            std::fs::write(dir.join(name), b.bytes())?;
        }
        Ok(())
    }

    pub fn blobs(&self) -> WeightBlobs<'_> {
        WeightBlobs {
            uav: core::array::from_fn(|m| self.blobs[m].bytes()),
            beam: self.blobs[UAVS].bytes(),
            sixdma: self.blobs[UAVS + 1].bytes(),
        }
    }

    /// Verifies every blob and builds the controller; the error names the file.
    pub fn controller(&self, mode: InferenceMode) -> Result<Controller<'_>, WeightsError> {
        Controller::load(&self.blobs(), mode).map_err(|error| WeightsError::Blob { path: self.origins[slot_of(&error)].clone(), error })
    }
}
