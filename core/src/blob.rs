//! Weight blob: what the trainer exports and the controller loads from flash.
//! The byte layout is specified in `docs/weight-blob.md`.
//!
//! ```text
//! offset  size  field
//! 0       4     magic "6DMW"
//! 4       2     format version, u16 LE (= FORMAT_VERSION)
//! 6       4     body length B, u32 LE
//! 10      B     body: postcard of `BlobMeta`
//! 10+B    4     CRC-32 (ISO-HDLC, as zlib) of bytes [0, 10+B), u32 LE
//! ```
//! Decoding borrows the weight bytes from the input: no allocator, no copy.

use crate::mlp::{LayerShape, Numeric};
use crate::scenario::UAVS;
use serde::{Deserialize, Serialize};

/// The blob's first four bytes.
pub const MAGIC: [u8; 4] = *b"6DMW";
/// Container format version this build writes (it reads [`FORMAT_VERSION_V1`] too).
pub const FORMAT_VERSION: u16 = 2;
/// The first version, without [`BlobMeta::stations_m`]: still read, as blobs without stations.
pub const FORMAT_VERSION_V1: u16 = 1;
/// Bytes before the body: magic, version, body length.
pub const HEADER_LEN: usize = 10;
/// Bytes of the CRC-32 trailer.
pub const CRC_LEN: usize = 4;
// The header is the magic, the u16 version and the u32 body length; the trailer a u32 CRC.
const _: () = assert!(HEADER_LEN == MAGIC.len() + core::mem::size_of::<u16>() + core::mem::size_of::<u32>());
const _: () = assert!(CRC_LEN == core::mem::size_of::<u32>());
/// Most layers a blob may describe.
pub const MAX_LAYERS: usize = 4;

const CRC32: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

/// CRC-32 (the zlib/PNG polynomial) of `bytes`.
pub fn crc32(bytes: &[u8]) -> u32 {
    CRC32.checksum(bytes)
}

/// Which agent a blob drives.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u8)]
pub enum AgentKind {
    /// A UAV agent (index = UAV).
    Uav = 0,
    /// The beamforming agent.
    Beam = 1,
    /// The 6DMA surface agent.
    SixDma = 2,
}

/// Training scheme of Section V (plus non-learning references).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u8)]
pub enum Scheme {
    /// The paper's scheme: full 6DMA (rod position and rotation), MATD3 in layer 2.
    Proposed = 0,
    /// Full 6DMA as [`Scheme::Proposed`], but each layer-2 agent with its own (decentralised) critics.
    Td3 = 1,
    /// The surface only rotates; its centre stays at the rest position.
    RotationOnly = 2,
    /// The centre moves on a circle (rod at `Scenario::circle_tilt_rad`, shortest length); no rotation.
    CircularOnly = 3,
    /// Fixed-position array: the surface stays at its rest pose.
    Fpa = 4,
}

impl Scheme {
    /// Every scheme, in the paper's order.
    pub const ALL: [Scheme; 5] = [Scheme::Proposed, Scheme::Td3, Scheme::RotationOnly, Scheme::CircularOnly, Scheme::Fpa];

    /// Lower-case name, as the trace, the files and the command lines write it.
    pub const fn name(self) -> &'static str {
        match self {
            Scheme::Proposed => "proposed",
            Scheme::Td3 => "td3",
            Scheme::RotationOnly => "rotation-only",
            Scheme::CircularOnly => "circular-only",
            Scheme::Fpa => "fpa",
        }
    }

    /// The scheme of a [`Scheme::name`].
    pub fn parse(name: &str) -> Option<Scheme> {
        Scheme::ALL.into_iter().find(|s| s.name() == name)
    }
}

/// Decoded blob: metadata and the borrowed weight bytes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BlobMeta<'a> {
    /// Which agent the weights drive.
    pub agent: AgentKind,
    /// UAV index for [`AgentKind::Uav`] ([`SHARED_UAV_INDEX`]: one actor for every UAV), else 0.
    pub agent_index: u8,
    /// Training scheme of the weights.
    pub scheme: Scheme,
    /// Storage format of the weight words.
    pub numeric: Numeric,
    /// [`crate::fingerprint`] of the scenario sizes the weights were trained for.
    pub fingerprint: u64,
    /// Shape of each dense layer, input to output.
    pub layers: heapless::Vec<LayerShape, MAX_LAYERS>,
    /// The site's hover stations (`Scenario::hover_layout_m`, metres) a UAV blob of
    /// observation layout 4 was trained with, so the controller carries them; `None` for every
    /// other blob, and for a version-1 blob.
    pub stations_m: Option<[[f32; 3]; UAVS]>,
    /// 0–3 zero bytes so that `weights` starts at a multiple of 4 from the blob's start:
    /// a blob placed on a 4-byte boundary is then read as aligned words. [`encode`] sets it.
    #[serde(borrow)]
    pub padding: &'a [u8],
    /// Layer words, little-endian, as described in [`crate::mlp`].
    #[serde(borrow)]
    pub weights: &'a [u8],
}

/// [`BlobMeta`] of a version-1 blob: the same fields but the stations.
#[derive(Deserialize)]
struct BlobMetaV1<'a> {
    agent: AgentKind,
    agent_index: u8,
    scheme: Scheme,
    numeric: Numeric,
    fingerprint: u64,
    layers: heapless::Vec<LayerShape, MAX_LAYERS>,
    #[serde(borrow)]
    padding: &'a [u8],
    #[serde(borrow)]
    weights: &'a [u8],
}

impl<'a> From<BlobMetaV1<'a>> for BlobMeta<'a> {
    fn from(v: BlobMetaV1<'a>) -> Self {
        let BlobMetaV1 { agent, agent_index, scheme, numeric, fingerprint, layers, padding, weights } = v;
        BlobMeta { agent, agent_index, scheme, numeric, fingerprint, layers, stations_m: None, padding, weights }
    }
}

/// Every way a blob can be wrong. Each malformation has its own value.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BlobError {
    /// Shorter than its header, or than its header says.
    Truncated {
        /// Bytes the header, or the length it declares, requires.
        needed: usize,
        /// Bytes present.
        found: usize,
    },
    /// Does not start with "6DMW".
    BadMagic,
    /// A format version this build does not read.
    UnsupportedVersion {
        /// The version the blob declares.
        found: u16,
    },
    /// Longer than its header says.
    TrailingBytes {
        /// Bytes past the declared end.
        extra: usize,
    },
    /// The checksum does not match.
    CrcMismatch {
        /// The CRC in the blob's trailer.
        stored: u32,
        /// The CRC of the bytes before it.
        computed: u32,
    },
    /// The body is not valid postcard for `BlobMeta`.
    MalformedBody,
    /// The body decodes but leaves bytes unread.
    BodyTrailingBytes {
        /// Body bytes left after `BlobMeta`.
        extra: usize,
    },
    /// Declared layer shapes disagree with what the controller is built for.
    ShapeMismatch,
    /// The weight bytes disagree with the declared layer shapes.
    WeightLength {
        /// Bytes the declared layers need (4 per word).
        expected: usize,
        /// Weight bytes present.
        found: usize,
    },
    /// The blob was trained for another scenario size.
    FingerprintMismatch {
        /// The fingerprint the caller expects (the controller's: this build's sizes).
        expected: u64,
        /// The blob's fingerprint.
        found: u64,
    },
    /// The blob is for another agent.
    WrongAgent,
    /// An f32 weight is NaN or infinite.
    NonFiniteWeight {
        /// Index of the first such weight word.
        word: usize,
    },
    /// A hover station's coordinate is NaN or infinite.
    NonFiniteStation {
        /// The first such station.
        station: usize,
    },
    /// The output buffer of `encode` is too small.
    BufferTooSmall {
        /// An upper bound on the bytes needed ([`encoded_len_max`]).
        needed: usize,
    },
    /// The metadata could not be serialised.
    Encode,
}

/// Decodes and verifies the container (magic, version, lengths, CRC, body, weight length and
/// finiteness). What the blob must *match* is checked by [`BlobMeta::expect`].
pub fn decode(blob: &[u8]) -> Result<BlobMeta<'_>, BlobError> {
    if blob.len() < HEADER_LEN {
        return Err(BlobError::Truncated { needed: HEADER_LEN, found: blob.len() });
    }
    if blob[0..4] != MAGIC {
        return Err(BlobError::BadMagic);
    }
    let version = u16::from_le_bytes([blob[4], blob[5]]);
    if version != FORMAT_VERSION && version != FORMAT_VERSION_V1 {
        return Err(BlobError::UnsupportedVersion { found: version });
    }
    let body_len = u32::from_le_bytes([blob[6], blob[7], blob[8], blob[9]]) as usize;
    let total = HEADER_LEN.saturating_add(body_len).saturating_add(CRC_LEN);
    if blob.len() < total {
        return Err(BlobError::Truncated { needed: total, found: blob.len() });
    }
    if blob.len() > total {
        return Err(BlobError::TrailingBytes { extra: blob.len() - total });
    }
    let crc_at = HEADER_LEN + body_len;
    let stored = u32::from_le_bytes([blob[crc_at], blob[crc_at + 1], blob[crc_at + 2], blob[crc_at + 3]]);
    let computed = crc32(&blob[..crc_at]);
    if stored != computed {
        return Err(BlobError::CrcMismatch { stored, computed });
    }
    let body = &blob[HEADER_LEN..crc_at];
    let (meta, rest): (BlobMeta<'_>, &[u8]) = if version == FORMAT_VERSION_V1 {
        postcard::take_from_bytes::<BlobMetaV1<'_>>(body).map(|(m, r)| (m.into(), r))
    } else {
        postcard::take_from_bytes(body)
    }
    .map_err(|_| BlobError::MalformedBody)?;
    if !rest.is_empty() {
        return Err(BlobError::BodyTrailingBytes { extra: rest.len() });
    }
    let expected: usize = meta.layers.iter().map(|l| 4 * l.words()).sum();
    if meta.weights.len() != expected {
        return Err(BlobError::WeightLength { expected, found: meta.weights.len() });
    }
    if let Some(station) = meta.stations_m.as_ref().and_then(|s| s.iter().position(|p| !p.iter().all(|x| x.is_finite()))) {
        return Err(BlobError::NonFiniteStation { station });
    }
    if meta.numeric == Numeric::F32 {
        for (i, w) in meta.weights.chunks_exact(4).enumerate() {
            if !f32::from_le_bytes([w[0], w[1], w[2], w[3]]).is_finite() {
                return Err(BlobError::NonFiniteWeight { word: i });
            }
        }
    }
    Ok(meta)
}

/// The `agent_index` of a UAV blob that drives every UAV (a shared actor): the M UAV slots may
/// then hold one and the same blob, so a firmware image stores it once.
pub const SHARED_UAV_INDEX: u8 = u8::MAX;

impl BlobMeta<'_> {
    /// Checks that this blob is the one a controller slot needs (a shared UAV blob fits every
    /// UAV slot).
    pub fn expect(&self, agent: AgentKind, agent_index: u8, fingerprint: u64, shapes: &[LayerShape]) -> Result<(), BlobError> {
        if self.fingerprint != fingerprint {
            return Err(BlobError::FingerprintMismatch { expected: fingerprint, found: self.fingerprint });
        }
        let shared = agent == AgentKind::Uav && self.agent_index == SHARED_UAV_INDEX;
        if self.agent != agent || (self.agent_index != agent_index && !shared) {
            return Err(BlobError::WrongAgent);
        }
        if self.layers.as_slice() != shapes {
            return Err(BlobError::ShapeMismatch);
        }
        Ok(())
    }
}

/// Writes `meta` as a blob into `out`, choosing `padding` so the weights are 4-aligned
/// relative to the blob start; returns the blob length. No allocation.
pub fn encode(meta: &BlobMeta<'_>, out: &mut [u8]) -> Result<usize, BlobError> {
    const ZEROS: [u8; 3] = [0; 3];
    let too_small = BlobError::BufferTooSmall { needed: encoded_len_max(meta.weights.len()) };
    if out.len() < HEADER_LEN + CRC_LEN {
        return Err(too_small);
    }
    let mut body_len = 0;
    // First pass without padding finds the weights' offset; the padding shifts it by its own
    // length (its varint length prefix is one byte either way).
    let mut pad = 0usize;
    for pass in 0..2 {
        let padded = BlobMeta { padding: &ZEROS[..pad], ..meta.clone() };
        let body_end = out.len() - CRC_LEN;
        body_len = match postcard::to_slice(&padded, &mut out[HEADER_LEN..body_end]) {
            Ok(written) => written.len(),
            Err(postcard::Error::SerializeBufferFull) => return Err(too_small),
            Err(_) => return Err(BlobError::Encode),
        };
        if pass == 0 {
            let weights_at = HEADER_LEN + body_len - meta.weights.len();
            pad = (4 - weights_at % 4) % 4;
        }
    }
    out[0..4].copy_from_slice(&MAGIC);
    out[4..6].copy_from_slice(&FORMAT_VERSION.to_le_bytes());
    out[6..10].copy_from_slice(&(body_len as u32).to_le_bytes());
    let crc_at = HEADER_LEN + body_len;
    let crc = crc32(&out[..crc_at]);
    out[crc_at..crc_at + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
    Ok(crc_at + CRC_LEN)
}

/// Upper bound on the encoded size of a blob with `weight_bytes` of weights.
pub const fn encoded_len_max(weight_bytes: usize) -> usize {
    // Fixed fields ≤ 16 bytes, 4 layer shapes ≤ 28, stations ≤ 1 + 4·12, padding ≤ 4, two
    // varint lengths ≤ 10.
    HEADER_LEN + CRC_LEN + weight_bytes + 64 + 1 + 12 * UAVS
}
