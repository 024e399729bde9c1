//! Fixed-size MLP inference on weights read straight from a blob (flash), in f32 or Q16.16.
//!
//! The actor shape of TD3: `I → H1 (ReLU) → H2 (ReLU) → O (tanh)`, sizes as const generics.
//! Weights are little-endian 4-byte words in the blob, layer by layer, each layer its weight
//! matrix row-major (`outputs × inputs`) then its bias. Nothing is copied into RAM, so a
//! 35 k-parameter controller fits a 64 KiB-RAM part with its weights in flash.
//!
//! Fixed point: Q16.16 (`I16F16`) weights and activations, exact products accumulated in
//! Q32.32 with saturation, rounded to nearest on the way back; tanh from a 193-entry table on
//! [0, 6] with linear interpolation (error < 1.2e-4, ±tanh(6) beyond).

use fixed::types::{I16F16, I32F32};
use serde::{Deserialize, Serialize};

/// Activation after a dense layer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u8)]
pub enum Activation {
    /// `max(0, x)`.
    Relu = 0,
    /// `tanh(x)`.
    Tanh = 1,
    /// `x` unchanged.
    Identity = 2,
}

/// How weights are stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u8)]
pub enum Numeric {
    /// IEEE-754 single precision bits.
    F32 = 0,
    /// Q16.16 two's complement (`fixed::types::I16F16` bits).
    Q16_16 = 1,
}

/// One dense layer's shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LayerShape {
    /// Input width.
    pub inputs: u16,
    /// Output width (neurons).
    pub outputs: u16,
    /// Activation applied to the outputs.
    pub activation: Activation,
}

impl LayerShape {
    /// Words (4 bytes each) of this layer: weights then biases.
    pub const fn words(&self) -> usize {
        self.inputs as usize * self.outputs as usize + self.outputs as usize
    }
}

/// Why inference refused an input.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InferenceError {
    /// Observation entry `index` is NaN or infinite.
    NonFiniteInput {
        /// Index of the first such entry.
        index: usize,
    },
}

/// The weights did not fit the actor's shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WeightLengthError {
    /// Bytes the actor's shape needs (4 per word).
    pub expected_bytes: usize,
    /// Bytes given.
    pub found_bytes: usize,
}

/// A two-hidden-layer actor whose weights live in `weights` (e.g. a `static` blob in flash).
#[derive(Clone, Copy, Debug)]
pub struct Actor<'a, const I: usize, const H1: usize, const H2: usize, const O: usize> {
    numeric: Numeric,
    layers: [Words<'a>; 3],
}

/// A layer's 4-byte words: read directly when 4-aligned (blobs pad their weights to a
/// 4-byte offset; place the blob on a 4-byte boundary to get this path), else decoded.
#[derive(Clone, Copy, Debug)]
enum Words<'a> {
    Aligned(&'a [u32]),
    Bytes(&'a [u8]),
}

impl<'a> Words<'a> {
    fn new(bytes: &'a [u8]) -> Self {
        // Little-endian words can be reinterpreted only on a little-endian target.
        #[cfg(target_endian = "little")]
        if let Ok(words) = bytemuck::try_cast_slice::<u8, u32>(bytes) {
            return Words::Aligned(words);
        }
        Words::Bytes(bytes)
    }
}

impl<'a, const I: usize, const H1: usize, const H2: usize, const O: usize> Actor<'a, I, H1, H2, O> {
    /// The layer shapes this actor expects.
    pub const SHAPES: [LayerShape; 3] = [
        LayerShape { inputs: I as u16, outputs: H1 as u16, activation: Activation::Relu },
        LayerShape { inputs: H1 as u16, outputs: H2 as u16, activation: Activation::Relu },
        LayerShape { inputs: H2 as u16, outputs: O as u16, activation: Activation::Tanh },
    ];
    /// Total weight words.
    pub const WORDS: usize = Self::SHAPES[0].words() + Self::SHAPES[1].words() + Self::SHAPES[2].words();
    /// Multiply-accumulates of one forward pass.
    pub const MACS: usize = I * H1 + H1 * H2 + H2 * O;

    /// Wraps raw weight bytes (`4 · WORDS` of them).
    pub fn from_weights(numeric: Numeric, weights: &'a [u8]) -> Result<Self, WeightLengthError> {
        let expected_bytes = 4 * Self::WORDS;
        if weights.len() != expected_bytes {
            return Err(WeightLengthError { expected_bytes, found_bytes: weights.len() });
        }
        let (l0, rest) = weights.split_at(4 * Self::SHAPES[0].words());
        let (l1, l2) = rest.split_at(4 * Self::SHAPES[1].words());
        Ok(Self { numeric, layers: [Words::new(l0), Words::new(l1), Words::new(l2)] })
    }

    /// Whether the weights are read as aligned words (the fast path).
    pub fn is_aligned(&self) -> bool {
        self.layers.iter().all(|l| matches!(l, Words::Aligned(_)))
    }

    /// Storage format of the weights.
    pub fn numeric(&self) -> Numeric {
        self.numeric
    }

    /// f32 forward pass. Q16.16 weights are converted exactly on the fly.
    pub fn forward_f32(&self, input: &[f32; I]) -> Result<[f32; O], InferenceError> {
        if let Some(index) = input.iter().position(|x| !x.is_finite()) {
            return Err(InferenceError::NonFiniteInput { index });
        }
        let mut h1 = [0.0f32; H1];
        let mut h2 = [0.0f32; H2];
        let mut out = [0.0f32; O];
        dense_f32(&self.layers[0], self.numeric, input, &mut h1, Activation::Relu);
        dense_f32(&self.layers[1], self.numeric, &h1, &mut h2, Activation::Relu);
        dense_f32(&self.layers[2], self.numeric, &h2, &mut out, Activation::Tanh);
        Ok(out)
    }

    /// Fixed-point forward pass. f32 weights are converted (saturating) on the fly; export
    /// Q16.16 blobs to skip that.
    pub fn forward_fixed(&self, input: &[I16F16; I]) -> [I16F16; O] {
        let mut h1 = [I16F16::ZERO; H1];
        let mut h2 = [I16F16::ZERO; H2];
        let mut out = [I16F16::ZERO; O];
        dense_fixed(&self.layers[0], self.numeric, input, &mut h1, Activation::Relu);
        dense_fixed(&self.layers[1], self.numeric, &h1, &mut h2, Activation::Relu);
        dense_fixed(&self.layers[2], self.numeric, &h2, &mut out, Activation::Tanh);
        out
    }

    /// Fixed-point forward pass with f32 at the boundary (inputs saturate to ±32768).
    pub fn forward_fixed_f32(&self, input: &[f32; I]) -> Result<[f32; O], InferenceError> {
        if let Some(index) = input.iter().position(|x| !x.is_finite()) {
            return Err(InferenceError::NonFiniteInput { index });
        }
        let mut x = [I16F16::ZERO; I];
        for (q, f) in x.iter_mut().zip(input.iter()) {
            *q = to_q16(*f);
        }
        let y = self.forward_fixed(&x);
        let mut out = [0.0f32; O];
        for (f, q) in out.iter_mut().zip(y.iter()) {
            *f = q.to_num::<f32>();
        }
        Ok(out)
    }
}

/// f32 → Q16.16, saturating; NaN maps to 0 (callers reject NaN before this).
pub fn to_q16(x: f32) -> I16F16 {
    if x.is_nan() { I16F16::ZERO } else { I16F16::saturating_from_num(x) }
}

/// Partial sums per dot product in the f32 path.
const LANES: usize = 8;
// `dot_f32` ends in a fixed pairwise reduction of exactly eight partial sums.
const _: () = assert!(LANES == 8);

#[inline(always)]
fn word(bytes: &[u8]) -> u32 {
    let mut b = [0u8; 4];
    b.copy_from_slice(&bytes[..4]);
    u32::from_le_bytes(b)
}

#[inline(always)]
fn weight_q16(bits: u32, numeric: Numeric) -> I16F16 {
    match numeric {
        Numeric::F32 => to_q16(f32::from_bits(bits)),
        Numeric::Q16_16 => I16F16::from_bits(bits as i32),
    }
}

/// Row `r` of a layer with `NI` inputs, as a fixed-size view (aligned) or decoded copy.
#[inline(always)]
fn with_row<const NI: usize, T>(words: &Words<'_>, r: usize, f: impl FnOnce(&[u32; NI]) -> T) -> Option<T> {
    match words {
        Words::Aligned(w) => {
            let row = w.get(r * NI..(r + 1) * NI)?;
            <&[u32; NI]>::try_from(row).ok().map(f)
        }
        Words::Bytes(b) => {
            let row = b.get(4 * r * NI..4 * (r + 1) * NI)?;
            let mut buf = [0u32; NI];
            for (v, c) in buf.iter_mut().zip(row.chunks_exact(4)) {
                *v = word(c);
            }
            Some(f(&buf))
        }
    }
}

#[inline(always)]
fn word_at(words: &Words<'_>, i: usize) -> u32 {
    match words {
        Words::Aligned(w) => w.get(i).copied().unwrap_or(0),
        Words::Bytes(b) => b.get(4 * i..4 * i + 4).map(word).unwrap_or(0),
    }
}

/// `Σ w·x` with LANES independent partial sums: breaks the add-latency chain and lets the
/// compiler vectorise; the summation order is fixed, so every target gets the same bits.
#[inline(always)]
fn dot_f32<const NI: usize>(row: &[u32; NI], x: &[f32; NI], load: &impl Fn(u32) -> f32) -> f32 {
    let mut lanes = [0.0f32; LANES];
    let main = NI / LANES * LANES;
    let mut k = 0;
    while k < main {
        for j in 0..LANES {
            lanes[j] += load(row[k + j]) * x[k + j];
        }
        k += LANES;
    }
    let mut tail = 0.0f32;
    for c in main..NI {
        tail += load(row[c]) * x[c];
    }
    (((lanes[0] + lanes[1]) + (lanes[2] + lanes[3])) + ((lanes[4] + lanes[5]) + (lanes[6] + lanes[7]))) + tail
}

fn dense_f32<const NI: usize, const NO: usize>(
    layer: &Words<'_>,
    numeric: Numeric,
    input: &[f32; NI],
    output: &mut [f32; NO],
    act: Activation,
) {
    // One monomorphised loop per storage format keeps the branch out of the inner loop.
    match numeric {
        Numeric::F32 => dense_f32_with(layer, input, output, act, f32::from_bits),
        Numeric::Q16_16 => dense_f32_with(layer, input, output, act, |bits| I16F16::from_bits(bits as i32).to_num::<f32>()),
    }
}

#[inline(always)]
fn dense_f32_with<const NI: usize, const NO: usize>(
    layer: &Words<'_>,
    input: &[f32; NI],
    output: &mut [f32; NO],
    act: Activation,
    load: impl Fn(u32) -> f32,
) {
    for (r, y) in output.iter_mut().enumerate() {
        let acc = load(word_at(layer, NI * NO + r)) + with_row(layer, r, |row| dot_f32(row, input, &load)).unwrap_or(0.0);
        *y = match act {
            Activation::Relu => acc.max(0.0),
            Activation::Tanh => libm::tanhf(acc),
            Activation::Identity => acc,
        };
    }
}

fn dense_fixed<const NI: usize, const NO: usize>(
    layer: &Words<'_>,
    numeric: Numeric,
    input: &[I16F16; NI],
    output: &mut [I16F16; NO],
    act: Activation,
) {
    // Half an LSB of Q16.16 in Q32.32, so the final truncation rounds to nearest.
    let half = I32F32::from_bits(1 << 15);
    for (r, y) in output.iter_mut().enumerate() {
        let bias = I32F32::from_num(weight_q16(word_at(layer, NI * NO + r), numeric));
        let acc = with_row(layer, r, |row: &[u32; NI]| {
            let mut acc = bias;
            for (w, x) in row.iter().zip(input.iter()) {
                acc = acc.saturating_add(weight_q16(*w, numeric).wide_mul(*x));
            }
            acc
        })
        .unwrap_or(bias);
        let z = I16F16::saturating_from_num(acc.saturating_add(half));
        *y = match act {
            Activation::Relu => z.max(I16F16::ZERO),
            Activation::Tanh => tanh_q16(z),
            Activation::Identity => z,
        };
    }
}

/// tanh in Q16.16 by table lookup on [0, 6] (step 1/32) with linear interpolation.
pub fn tanh_q16(x: I16F16) -> I16F16 {
    let bits = x.to_bits();
    let neg = bits < 0;
    let mag = (bits as i64).abs();
    // Step 1/32 = 2^11 in Q16.16.
    let idx = (mag >> 11) as usize;
    let y = if idx >= TANH_TABLE_Q16.len() - 1 {
        TANH_TABLE_Q16[TANH_TABLE_Q16.len() - 1] as i64
    } else {
        let frac = mag & 0x7FF;
        let a = TANH_TABLE_Q16[idx] as i64;
        let b = TANH_TABLE_Q16[idx + 1] as i64;
        a + (((b - a) * frac + (1 << 10)) >> 11)
    };
    I16F16::from_bits(if neg { -y } else { y } as i32)
}

/// `round(tanh(i/32) · 65536)` for i = 0..=192 (checked against libm in the tests).
pub const TANH_TABLE_Q16: [i32; 193] = [
    0, 2047, 4091, 6126, 8150, 10157, 12146, 14112, 16051, 17961, 19838, 21681, 23485, 25250, 26973, 28652, 30285, 31873, 33412, 34904,
    36346, 37740, 39084, 40379, 41625, 42823, 43972, 45075, 46131, 47142, 48108, 49031, 49912, 50752, 51552, 52314, 53038, 53727, 54382,
    55003, 55593, 56152, 56683, 57185, 57660, 58110, 58536, 58939, 59320, 59680, 60019, 60340, 60643, 60929, 61199, 61454, 61694, 61920,
    62134, 62335, 62524, 62703, 62871, 63029, 63179, 63319, 63451, 63576, 63693, 63803, 63907, 64004, 64096, 64182, 64263, 64340, 64412,
    64479, 64543, 64603, 64659, 64712, 64761, 64808, 64852, 64893, 64932, 64968, 65003, 65035, 65065, 65093, 65120, 65145, 65169, 65191,
    65212, 65231, 65250, 65267, 65283, 65299, 65313, 65327, 65339, 65351, 65362, 65373, 65383, 65392, 65401, 65409, 65417, 65424, 65431,
    65437, 65443, 65449, 65454, 65459, 65464, 65468, 65472, 65476, 65480, 65483, 65486, 65489, 65492, 65495, 65497, 65500, 65502, 65504,
    65506, 65508, 65509, 65511, 65512, 65514, 65515, 65516, 65518, 65519, 65520, 65521, 65522, 65523, 65523, 65524, 65525, 65526, 65526,
    65527, 65527, 65528, 65528, 65529, 65529, 65530, 65530, 65530, 65531, 65531, 65531, 65532, 65532, 65532, 65532, 65533, 65533, 65533,
    65533, 65533, 65534, 65534, 65534, 65534, 65534, 65534, 65534, 65534, 65534, 65535, 65535, 65535, 65535, 65535, 65535, 65535, 65535,
    65535, 65535,
];
