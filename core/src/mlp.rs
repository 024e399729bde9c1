//! Fixed-size MLP inference on weights read straight from a blob (flash), in f32 or Q16.16.
//!
//! The actor shape of TD3: `I → H1 (ReLU) → H2 (ReLU) → O (tanh)`, sizes as const generics.
//! Weights are little-endian 4-byte words in the blob, layer by layer, each layer its weight
//! matrix row-major (`outputs × inputs`) then its bias. Nothing is copied into RAM, so a
//! 35 k-parameter controller fits a 64 KiB-RAM part with its weights in flash.
//!
//! f32: each dot product has 4 partial sums (product `c` goes to sum `c mod 4`), summed in
//! one fixed order ([`dot_f32`]). On the Cortex-M4F an assembly kernel (`dense_m4`, the
//! core's one `unsafe` module) computes 4 rows at a time with multi-register loads; no fused
//! operations anywhere, so the host and the M4 compute the same bits.
//!
//! Fixed point: Q16.16 (`I16F16`) weights and activations, exact products accumulated in
//! Q32.32 with saturation, rounded to nearest on the way back; tanh from a 193-entry table on
//! [0, 6] with linear interpolation (error < 1.2e-4, ±tanh(6) beyond). When no partial sum
//! can leave the i64 range (`NI·max|w|·max|x| ≤ 2^62`, checked per layer call from a bound
//! taken at load), the sum is a plain i32×i32→i64 multiply-accumulate with one rounding
//! shift per row: the same bits as saturating every partial sum, at a third of the cost.

use fixed::types::{I16F16, I32F32};
use serde::{Deserialize, Serialize};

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
    /// Per layer, the largest |weight| in Q16.16 bits (the fixed pass's overflow bound).
    max_abs_weight: [u32; 3],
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
        let layers = [Words::new(l0), Words::new(l1), Words::new(l2)];
        let mut max_abs_weight = [0u32; 3];
        for ((m, words), shape) in max_abs_weight.iter_mut().zip(&layers).zip(Self::SHAPES) {
            *m = max_abs_weight_q16(words, shape.inputs as usize * shape.outputs as usize, numeric);
        }
        Ok(Self { numeric, layers, max_abs_weight })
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
        let m = &self.max_abs_weight;
        dense_fixed(&self.layers[0], self.numeric, m[0], input, &mut h1, Activation::Relu);
        dense_fixed(&self.layers[1], self.numeric, m[1], &h1, &mut h2, Activation::Relu);
        dense_fixed(&self.layers[2], self.numeric, m[2], &h2, &mut out, Activation::Tanh);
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
            *f = from_q16(*q);
        }
        Ok(out)
    }
}

/// f32 → Q16.16, rounded to nearest (ties to even) and saturating; NaN maps to 0 (callers
/// reject NaN before this). The `fixed` crate's `saturating_from_num` bit for bit (a test
/// holds them equal), in a few FPU instructions instead of its generic conversion (62
/// instructions on the Cortex-M4F).
#[inline]
pub fn to_q16(x: f32) -> I16F16 {
    const TWO_23: f32 = 8_388_608.0;
    // ×2^16 is exact (a power of two), or ±inf, which the cast saturates.
    let t = x * 65_536.0;
    // Below 2^23 adding and taking away 2^23 rounds t to an integer, ties to even (IEEE's
    // default rounding, on the host and the M4 alike); from 2^23 on t is an integer already.
    let r = if libm::fabsf(t) < TWO_23 {
        let m = libm::copysignf(TWO_23, t);
        (t + m) - m
    } else {
        t
    };
    // `as` saturates and maps NaN to 0.
    I16F16::from_bits(r as i32)
}

/// Q16.16 → f32, rounded to nearest (ties to even): `to_num::<f32>` bit for bit (the i32's
/// own rounding to f32, then an exact scale by 2^-16).
#[inline]
pub fn from_q16(q: I16F16) -> f32 {
    q.to_bits() as f32 * (1.0 / 65_536.0)
}

/// Partial sums per dot product in the f32 path.
const LANES: usize = 4;
// `dot_f32` ends in a fixed pairwise reduction of exactly four partial sums, and the M4
// kernel keeps four per row.
const _: () = assert!(LANES == 4);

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

#[inline(always)]
fn word_at(words: &Words<'_>, i: usize) -> u32 {
    match words {
        Words::Aligned(w) => w.get(i).copied().unwrap_or(0),
        Words::Bytes(b) => b.get(4 * i..4 * i + 4).map(word).unwrap_or(0),
    }
}

/// The layer's words when they are aligned and exactly `NI·NO` weights then `NO` biases.
#[inline(always)]
fn aligned_layer<'w, const NI: usize, const NO: usize>(layer: &Words<'w>) -> Option<(&'w [[u32; NI]], &'w [u32])> {
    match layer {
        Words::Aligned(w) if w.len() == NI * NO + NO => {
            let (weights, bias) = w.split_at(NI * NO);
            Some((weights.as_chunks::<NI>().0, bias))
        }
        _ => None,
    }
}

#[inline(always)]
fn load_f32(bits: u32, numeric: Numeric) -> f32 {
    match numeric {
        Numeric::F32 => f32::from_bits(bits),
        Numeric::Q16_16 => from_q16(I16F16::from_bits(bits as i32)),
    }
}

/// The f32 dot product's one summation order, which every path reproduces bit for bit:
/// partial sum `j` (of `LANES`) adds `w[c]·x[c]` for `c ≡ j (mod LANES)` in increasing `c`
/// over the whole chunks, the `NI mod LANES` leftover products go to a tail sum in order,
/// then `((s0 + s1) + (s2 + s3)) + tail` ([`with_tail`]: no `+ tail` when nothing is left
/// over). Independent partial sums break the add-latency chain (the M4's FPU pipeline, the
/// host's vector units); no fused operations, so every target gets the same bits.
#[inline(always)]
fn dot_f32<const NI: usize>(row: &[u32; NI], x: &[f32; NI]) -> f32 {
    let (wc, wt) = row.as_chunks::<LANES>();
    let (xc, xt) = x.as_chunks::<LANES>();
    let mut s = [0.0f32; LANES];
    for (w, x) in wc.iter().zip(xc) {
        for j in 0..LANES {
            s[j] += f32::from_bits(w[j]) * x[j];
        }
    }
    with_tail((s[0] + s[1]) + (s[2] + s[3]), wt, xt)
}

/// `reduced + tail`, the tail being the `NI mod LANES` leftover products summed in order; with
/// no leftover, `reduced` itself (not `reduced + 0`, which differs only at −0).
#[inline(always)]
fn with_tail(reduced: f32, wt: &[u32], xt: &[f32]) -> f32 {
    if wt.is_empty() {
        return reduced;
    }
    let mut tail = 0.0f32;
    for (w, x) in wt.iter().zip(xt) {
        tail += f32::from_bits(*w) * *x;
    }
    reduced + tail
}

/// The aligned f32 layer off the M4: 8 rows at a time, each row's 4 partial sums one vector
/// (one SSE register on x86-64), each input chunk loaded once for the 8 rows; then each row
/// is reduced and finished as in [`dot_f32`], so the bits are the same.
#[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
#[inline(always)]
fn dense_f32_host<const NI: usize>(rows: &[[u32; NI]], bias: &[u32], x: &[f32; NI], output: &mut [f32], act: Activation) {
    const ROWS: usize = 8;
    let (xc, xt) = x.as_chunks::<LANES>();
    let (blocks, rest) = rows.as_chunks::<ROWS>();
    let (out_blocks, out_rest) = output.as_chunks_mut::<ROWS>();
    let (bias_blocks, bias_rest) = bias.as_chunks::<ROWS>();
    for ((block, y), b) in blocks.iter().zip(out_blocks).zip(bias_blocks) {
        let w: [&[[f32; LANES]]; ROWS] = core::array::from_fn(|r| bytemuck::cast_slice::<u32, f32>(&block[r]).as_chunks::<LANES>().0);
        let mut s = [[0.0f32; LANES]; ROWS];
        for (c, x) in xc.iter().enumerate() {
            for (s, w) in s.iter_mut().zip(&w) {
                for j in 0..LANES {
                    s[j] += w[c][j] * x[j];
                }
            }
        }
        // An optimisation barrier, not a semantic one: seeing the reduction, LLVM's SLP
        // vectoriser splits each row's sums over two registers with shuffles (2.5× slower,
        // measured on x86-64).
        let s = core::hint::black_box(s);
        for r in 0..ROWS {
            let reduced = (s[r][0] + s[r][1]) + (s[r][2] + s[r][3]);
            let dot = with_tail(reduced, block[r].as_chunks::<LANES>().1, xt);
            y[r] = activate_f32(f32::from_bits(b[r]) + dot, act);
        }
    }
    for ((row, y), b) in rest.iter().zip(out_rest).zip(bias_rest) {
        *y = activate_f32(f32::from_bits(*b) + dot_f32(row, x), act);
    }
}

/// The aligned f32 layer on the Cortex-M4F: [`crate::dense_m4`] computes the dot products of
/// every whole 4-row block over the whole chunks of inputs; each row gets its tail, bias and
/// activation here, in [`dot_f32`]'s order, so the bits are the host's.
#[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
#[inline(always)]
fn dense_f32_m4<const NI: usize>(rows: &[[u32; NI]], bias: &[u32], x: &[f32; NI], output: &mut [f32], act: Activation) {
    use crate::dense_m4::{BLOCK_ROWS, block_dots};
    let blocked = if NI >= LANES { output.len() / BLOCK_ROWS * BLOCK_ROWS } else { 0 };
    block_dots(rows, x, output);
    let (_, xt) = x.as_chunks::<LANES>();
    for (r, ((row, y), b)) in rows.iter().zip(output.iter_mut()).zip(bias).enumerate() {
        let dot = if r < blocked { with_tail(*y, row.as_chunks::<LANES>().1, xt) } else { dot_f32(row, x) };
        *y = activate_f32(f32::from_bits(*b) + dot, act);
    }
}

#[inline(always)]
fn activate_f32(acc: f32, act: Activation) -> f32 {
    match act {
        // Not `f32::max`: without VMAXNM (Armv8) that is a call to `fmaxf`. Same result,
        // NaN included (→ 0).
        Activation::Relu => {
            if acc > 0.0 {
                acc
            } else {
                0.0
            }
        }
        Activation::Tanh => crate::trig::tanhf(acc),
        Activation::Identity => acc,
    }
}

/// f32 layer. The fast path (aligned f32 words: a blob placed on a 4-byte boundary) is
/// monomorphised per shape; every other case takes one shared runtime-size loop with the
/// same summation order, so the results are the same bits and the flash holds it once.
fn dense_f32<const NI: usize, const NO: usize>(
    layer: &Words<'_>,
    numeric: Numeric,
    input: &[f32; NI],
    output: &mut [f32; NO],
    act: Activation,
) {
    if numeric == Numeric::F32
        && let Some((rows, bias)) = aligned_layer::<NI, NO>(layer)
    {
        #[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
        dense_f32_m4(rows, bias, input, output, act);
        #[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
        dense_f32_host(rows, bias, input, output, act);
        return;
    }
    dense_f32_dyn(layer, numeric, input, output, act);
}

/// [`dense_f32`] for any words and storage, sizes at run time (not inlined: one copy).
#[inline(never)]
fn dense_f32_dyn(layer: &Words<'_>, numeric: Numeric, input: &[f32], output: &mut [f32], act: Activation) {
    let ni = input.len();
    let main = ni / LANES * LANES;
    let bias_at = ni * output.len();
    for (r, y) in output.iter_mut().enumerate() {
        let w = |c: usize| load_f32(word_at(layer, r * ni + c), numeric);
        let mut s = [0.0f32; LANES];
        for k in (0..main).step_by(LANES) {
            for (j, s) in s.iter_mut().enumerate() {
                *s += w(k + j) * input[k + j];
            }
        }
        let mut dot = (s[0] + s[1]) + (s[2] + s[3]);
        if main < ni {
            let mut tail = 0.0f32;
            for (c, x) in input.iter().enumerate().skip(main) {
                tail += w(c) * *x;
            }
            dot += tail;
        }
        *y = activate_f32(load_f32(word_at(layer, bias_at + r), numeric) + dot, act);
    }
}

/// Largest `|w|` (Q16.16 bits) of a layer's weights (not its biases), for the fixed pass's
/// overflow bound; `u32::MAX` (never the exact path) when the words are not Q16.16.
fn max_abs_weight_q16(words: &Words<'_>, weights: usize, numeric: Numeric) -> u32 {
    if numeric != Numeric::Q16_16 {
        return u32::MAX;
    }
    (0..weights).map(|i| (word_at(words, i) as i32).unsigned_abs()).max().unwrap_or(0)
}

#[inline(always)]
fn activate_q16(z: I16F16, act: Activation) -> I16F16 {
    match act {
        Activation::Relu => z.max(I16F16::ZERO),
        Activation::Tanh => tanh_q16(z),
        Activation::Identity => z,
    }
}

/// Q32.32 sum → Q16.16, rounded to nearest (half up) and saturated.
#[inline(always)]
fn round_q32_to_q16(acc: i64) -> I16F16 {
    let z = acc.wrapping_add(1 << 15) >> 16;
    I16F16::from_bits(z.clamp(i32::MIN as i64, i32::MAX as i64) as i32)
}

/// Two rows of the fixed pass without intermediate saturation: exact i32×i32→i64 products
/// summed in Q32.32 (one rounding shift per row, by the caller). Only called when no partial
/// sum can leave the i64 range, so it equals the saturating sum bit for bit, in any order.
/// Each input word is loaded once for both rows.
#[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
#[inline(always)]
fn rows2_q16<const NI: usize>(rows: &[[u32; NI]; 2], bias_bits: [u32; 2], input: &[I16F16; NI]) -> [i64; 2] {
    let mut acc = bias_bits.map(|b| ((b as i32) as i64) << 16);
    let mac = |acc: i64, w: u32, x: i32| acc.wrapping_add(((w as i32) as i64) * (x as i64));
    // Chunks of 2 (word pairs: LDRD), then single products. Wider chunks make LLVM hoist
    // every load of the chunk and spill the accumulators on the M4's 13 free registers.
    let (xc, xt) = input.as_chunks::<2>();
    let (w0c, w0t) = rows[0].as_chunks::<2>();
    let (w1c, w1t) = rows[1].as_chunks::<2>();
    for ((x, w0), w1) in xc.iter().zip(w0c).zip(w1c) {
        for j in 0..2 {
            let xj = x[j].to_bits();
            acc[0] = mac(acc[0], w0[j], xj);
            acc[1] = mac(acc[1], w1[j], xj);
        }
    }
    for ((x, w0), w1) in xt.iter().zip(w0t).zip(w1t) {
        acc[0] = mac(acc[0], *w0, x.to_bits());
        acc[1] = mac(acc[1], *w1, x.to_bits());
    }
    acc
}

/// [`rows2_q16`] for one row (an odd layer's last).
#[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
#[inline(always)]
fn row_q16<const NI: usize>(row: &[u32; NI], bias_bits: u32, input: &[I16F16; NI]) -> i64 {
    let mut acc = ((bias_bits as i32) as i64) << 16;
    for (w, x) in row.iter().zip(input) {
        acc = acc.wrapping_add(((*w as i32) as i64) * (x.to_bits() as i64));
    }
    acc
}

/// The exact fixed layer off the M4: two rows at a time ([`rows2_q16`]), then an odd last row.
#[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
#[inline(always)]
fn dense_fixed_exact_host<const NI: usize, const NO: usize>(
    rows: &[[u32; NI]],
    bias: &[u32],
    input: &[I16F16; NI],
    output: &mut [I16F16; NO],
    act: Activation,
) {
    let (pairs, rest) = rows.as_chunks::<2>();
    let (out_pairs, out_rest) = output.as_chunks_mut::<2>();
    let (bias_pairs, bias_rest) = bias.as_chunks::<2>();
    for ((pair, b), y) in pairs.iter().zip(bias_pairs).zip(out_pairs) {
        let acc = rows2_q16(pair, *b, input);
        y[0] = activate_q16(round_q32_to_q16(acc[0]), act);
        y[1] = activate_q16(round_q32_to_q16(acc[1]), act);
    }
    for ((row, b), y) in rest.iter().zip(bias_rest).zip(out_rest) {
        *y = activate_q16(round_q32_to_q16(row_q16(row, *b, input)), act);
    }
}

/// The exact fixed layer on the Cortex-M4F: [`crate::dense_m4::row_sums_q16`] sums every row
/// by `SMLAL`; the bias is added after the sum (an exact integer sum: the same bits as
/// [`rows2_q16`]'s order), then rounded and activated as off the M4.
#[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
#[inline(always)]
fn dense_fixed_exact_m4<const NI: usize, const NO: usize>(
    rows: &[[u32; NI]],
    bias: &[u32],
    input: &[I16F16; NI],
    output: &mut [I16F16; NO],
    act: Activation,
) {
    let mut sums = [0i64; NO];
    crate::dense_m4::row_sums_q16(rows, input, &mut sums);
    for ((y, sum), b) in output.iter_mut().zip(sums).zip(bias) {
        *y = activate_q16(round_q32_to_q16(sum.wrapping_add(((*b as i32) as i64) << 16)), act);
    }
}

/// Fixed-point layer. The fast path (aligned Q16.16 words, and a proof that no partial sum
/// can overflow) is monomorphised per shape; every other case takes one shared runtime-size
/// loop that saturates every partial sum. Both give the same bits whenever the fast one runs.
fn dense_fixed<const NI: usize, const NO: usize>(
    layer: &Words<'_>,
    numeric: Numeric,
    max_abs_weight: u32,
    input: &[I16F16; NI],
    output: &mut [I16F16; NO],
    act: Activation,
) {
    // The exact path needs every partial sum inside i64: |Σ w·x| ≤ NI·max|w|·max|x| ≤ 2^62
    // (Q32.32 bits), plus the bias (< 2^47) and the rounding half. Any sane net is far below
    // that (NI·|w|·|x| ≈ 2^6·2^16·2^20); inputs near saturation go the saturating way.
    let max_abs_input = input.iter().map(|x| x.to_bits().unsigned_abs()).max().unwrap_or(0);
    let exact = numeric == Numeric::Q16_16
        && (NI as u64).checked_mul(max_abs_weight as u64).and_then(|s| s.checked_mul(max_abs_input as u64)).is_some_and(|s| s <= 1 << 62);
    if exact && let Some((rows, bias)) = aligned_layer::<NI, NO>(layer) {
        #[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
        dense_fixed_exact_m4(rows, bias, input, output, act);
        #[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
        dense_fixed_exact_host(rows, bias, input, output, act);
        return;
    }
    dense_fixed_dyn(layer, numeric, input, output, act);
}

/// [`dense_fixed`] for any words and storage, sizes at run time, every partial sum
/// saturated in Q32.32 (not inlined: one copy).
#[inline(never)]
fn dense_fixed_dyn(layer: &Words<'_>, numeric: Numeric, input: &[I16F16], output: &mut [I16F16], act: Activation) {
    let ni = input.len();
    let bias_at = ni * output.len();
    // Half an LSB of Q16.16 in Q32.32, so the final truncation rounds to nearest.
    let half = I32F32::from_bits(1 << 15);
    for (r, y) in output.iter_mut().enumerate() {
        let mut acc = I32F32::from_num(weight_q16(word_at(layer, bias_at + r), numeric));
        for (c, x) in input.iter().enumerate() {
            acc = acc.saturating_add(weight_q16(word_at(layer, r * ni + c), numeric).wide_mul(*x));
        }
        let z = I16F16::saturating_from_num(acc.saturating_add(half));
        *y = activate_q16(z, act);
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The fast conversions equal the `fixed` crate's on the values that matter (every
    /// tie, both saturations, the edges of the 2^23 branch, subnormals, infinities, NaN) and
    /// on a spread of random bit patterns.
    #[test]
    fn the_conversions_are_the_fixed_crates() {
        let reference = |x: f32| if x.is_nan() { I16F16::ZERO } else { I16F16::saturating_from_num(x) };
        let mut values = [
            0.0f32,
            -0.0,
            1.0,
            -1.0,
            0.5,
            -0.5,
            32767.0,
            32768.0,
            -32768.0,
            -32769.0,
            1e9,
            -1e9,
            127.99998,
            128.0,
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE,
            1e-40,
            -1e-40,
            f32::MAX,
            f32::MIN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
        ]
        .to_vec();
        // Half-LSB ties (even and odd neighbours), and the 2^23 edge of ×2^16.
        for k in [0i32, 1, 2, 3, 1000, 1001, 65_535, -7, -8, 8_388_606, 8_388_607] {
            let tie = (k as f32 + 0.5) / 65_536.0;
            values.extend([tie, -tie, f32::from_bits(tie.to_bits() + 1), f32::from_bits(tie.to_bits() - 1)]);
        }
        for bits in [0x4B00_0000u32 - 1, 0x4B00_0000, 0x4B00_0001] {
            let t = f32::from_bits(bits) / 65_536.0;
            values.extend([t, -t]);
        }
        let mut s = 0x2545_F491_4F6C_DD1Du64;
        for _ in 0..200_000 {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            let x = f32::from_bits((s >> 32) as u32);
            // Mostly |x| below 2^16, where the rounding is.
            values.extend([x, x / 2f32.powi(((s & 0x3f) as i32) - 16).max(f32::MIN_POSITIVE)]);
        }
        for x in values {
            assert_eq!(to_q16(x).to_bits(), reference(x).to_bits(), "to_q16({x:e}) ({:#010x})", x.to_bits());
            let q = I16F16::from_bits((x.to_bits() as i32).wrapping_mul(0x9E37_79B9u32 as i32));
            assert_eq!(from_q16(q).to_bits(), q.to_num::<f32>().to_bits(), "from_q16({:#010x})", q.to_bits());
        }
    }

    fn words(n: usize, seed: u64, scale: i64) -> [u32; 16 * 16 + 16] {
        let mut s = seed;
        let mut w = [0u32; 16 * 16 + 16];
        for v in w.iter_mut().take(n) {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            *v = (((s >> 33) as i64 % (2 * scale + 1)) - scale) as i32 as u32;
        }
        w
    }

    /// The exact (one rounding per row) path equals the per-product saturating path
    /// whenever the overflow bound lets it run, and the bound sends near-saturated inputs
    /// the saturating way.
    #[test]
    fn exact_fixed_rows_equal_the_saturating_sum() {
        const NI: usize = 16;
        const NO: usize = 8;
        for seed in 0..200u64 {
            let scale = [1 << 10, 1 << 16, 1 << 20, 1 << 30][seed as usize % 4];
            let w = words(NI * NO + NO, seed, scale);
            let layer = Words::Aligned(&w[..NI * NO + NO]);
            let m = max_abs_weight_q16(&layer, NI * NO, Numeric::Q16_16);
            let x: [I16F16; NI] = core::array::from_fn(|i| I16F16::from_bits(words(NI, seed ^ 0xABCD, scale)[i] as i32));
            let (mut fast, mut slow) = ([I16F16::ZERO; NO], [I16F16::ZERO; NO]);
            dense_fixed(&layer, Numeric::Q16_16, m, &x, &mut fast, Activation::Identity);
            dense_fixed_dyn(&layer, Numeric::Q16_16, &x, &mut slow, Activation::Identity);
            assert_eq!(fast, slow, "seed {seed} scale {scale}");
        }
    }

    /// Blocked f32 rows (the aligned path: blocks of rows, then single rows) and the runtime-size
    /// path give the same bits, with and without a tail of `NI mod 4` inputs.
    #[test]
    fn blocked_f32_rows_equal_single_rows() {
        fn check<const NI: usize, const NO: usize>(seed: u64) {
            let w = words(NI * NO + NO, seed, 1 << 20);
            let wf: [u32; 16 * 16 + 16] = core::array::from_fn(|i| ((w[i] as i32) as f32 * 1e-6).to_bits());
            let layer = Words::Aligned(&wf[..NI * NO + NO]);
            let x: [f32; NI] = core::array::from_fn(|i| (i as f32 * 0.37 + seed as f32).sin() * 3.0);
            let (mut fast, mut slow) = ([0.0f32; NO], [0.0f32; NO]);
            dense_f32(&layer, Numeric::F32, &x, &mut fast, Activation::Identity);
            dense_f32_dyn(&layer, Numeric::F32, &x, &mut slow, Activation::Identity);
            assert_eq!(fast.map(f32::to_bits), slow.map(f32::to_bits), "{NI}x{NO}, seed {seed}");
        }
        for seed in 0..20 {
            check::<15, 7>(seed);
            check::<15, 11>(seed);
            check::<16, 13>(seed);
            check::<10, 16>(seed);
            check::<3, 9>(seed);
        }
    }
}
