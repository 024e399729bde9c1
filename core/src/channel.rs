//! LoS channel, SINR, rates and sensing SNR (paper eqs. 10–20).
//!
//! Conventions (shared/NOTES.md §1): the pointing vector `f` is the unit vector from the
//! surface centre to the point; the array phase uses `f·(p_n − p_a)` (a common per-link
//! phase only, metrics unchanged); the amplitude of beam `w_i` at a receiver is `h·w_i`
//! without conjugate, consistent with `y = h x`; noise figures are noise *powers*.
//! The sensing SNR is the paper's one-way model, eq. (20).
//!
//! Primitives work on flat row-major slices so the host can use runtime sizes; the typed
//! `[[C32; N]; M]` wrappers are what the controller uses.

use crate::geometry::{PlacedArray, Vec3};
pub use nalgebra::Complex;

/// Complex baseband value in single precision.
pub type C32 = Complex<f32>;

/// Receivers closer than this to the surface centre are rejected: the far-field model is
/// meaningless there and `1/d` would blow up.
pub const DISTANCE_M_MIN: f32 = 1e-3;

/// Element radiation pattern.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum ElementPattern {
    /// The paper's model: unit field gain in every direction.
    #[default]
    Isotropic,
    /// Rotationally symmetric 3GPP TR 38.901 form (NOTES §3):
    /// `A(ψ) = 8 − min(12 (ψ/65°)², 30)` dBi, `ψ` = angle off the normal.
    ThreeGpp,
}

impl ElementPattern {
    /// Field (amplitude) gain for a direction whose cosine with the outward normal is `cos_psi`.
    pub fn field_gain(self, cos_psi: f32) -> f32 {
        match self {
            ElementPattern::Isotropic => 1.0,
            ElementPattern::ThreeGpp => {
                let psi_deg = libm::acosf(cos_psi.clamp(-1.0, 1.0)).to_degrees();
                let ratio = psi_deg / 65.0;
                let gain_dbi = 8.0 - crate::float::min_f32(12.0 * ratio * ratio, 30.0);
                libm::powf(10.0, gain_dbi / 20.0)
            }
        }
    }
}

/// Radio parameters of a scenario.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct RadioParams {
    /// Carrier wavelength λ in metres.
    pub wavelength_m: f32,
    /// Noise power at each UAV receiver, σ_c² in watts.
    pub noise_comm_w: f32,
    /// Noise power at the BS sensing receiver, σ_s² in watts.
    pub noise_sense_w: f32,
    /// Radiation pattern of every element.
    pub pattern: ElementPattern,
}

/// dBm → W.
pub fn dbm_to_w(power_dbm: f32) -> f32 {
    libm::powf(10.0, (power_dbm - 30.0) / 10.0)
}

/// Linear ratio → dB.
pub fn lin_to_db(ratio: f32) -> f32 {
    10.0 * libm::log10f(ratio)
}

/// dB → linear ratio.
pub fn db_to_lin(ratio_db: f32) -> f32 {
    libm::powf(10.0, ratio_db / 10.0)
}

/// Why a channel could not be computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChannelError {
    /// A position or parameter is NaN or infinite.
    NonFinite,
    /// The receiver is closer than [`DISTANCE_M_MIN`] to the surface centre.
    ZeroDistance,
    /// Slice lengths disagree with the stated sizes.
    LengthMismatch,
    /// The wavelength is not positive.
    BadWavelength,
}

/// `e^{jφ}`.
#[inline]
fn cis(phase_rad: f32) -> C32 {
    let (s, c) = crate::trig::sincosf(phase_rad);
    C32::new(c, s)
}

/// Channel vector from the surface to `point_m` (eq. 13):
/// `h_n = g(ψ) · λ/(4πd) · e^{−j2πd/λ} · e^{j2π/λ · f·(p_n − p_a)}`.
pub fn channel_into(
    center_m: &Vec3,
    normal: &Vec3,
    offsets_m: &[Vec3],
    radio: &RadioParams,
    point_m: &Vec3,
    out: &mut [C32],
) -> Result<(), ChannelError> {
    if offsets_m.len() != out.len() {
        return Err(ChannelError::LengthMismatch);
    }
    if !(radio.wavelength_m > 0.0) || !radio.wavelength_m.is_finite() {
        return Err(ChannelError::BadWavelength);
    }
    let diff = point_m - center_m;
    let distance_m = crate::geometry::norm(&diff);
    if !distance_m.is_finite() || !normal.iter().all(|v| v.is_finite()) {
        return Err(ChannelError::NonFinite);
    }
    if distance_m < DISTANCE_M_MIN {
        return Err(ChannelError::ZeroDistance);
    }
    let f = diff / distance_m;
    let gain = radio.wavelength_m / (4.0 * core::f32::consts::PI * distance_m) * radio.pattern.field_gain(f.dot(normal));
    // Reduce d/λ to its fractional part first: 2πd/λ is ~10⁴ rad and f32 would lose the phase.
    let cycles = distance_m / radio.wavelength_m;
    let common = -core::f32::consts::TAU * (cycles - libm::floorf(cycles));
    let k = core::f32::consts::TAU / radio.wavelength_m;
    for (h, o) in out.iter_mut().zip(offsets_m.iter()) {
        if !o.iter().all(|v| v.is_finite()) {
            return Err(ChannelError::NonFinite);
        }
        *h = cis(common + k * f.dot(o)) * gain;
    }
    Ok(())
}

impl<const N: usize> PlacedArray<N> {
    /// Channel vector of one receiver.
    pub fn channel(&self, radio: &RadioParams, point_m: &Vec3) -> Result<[C32; N], ChannelError> {
        let mut h = [C32::new(0.0, 0.0); N];
        channel_into(&self.center_m, &self.normal, &self.offsets_m, radio, point_m, &mut h)?;
        Ok(h)
    }

    /// Channel vectors of `K` receivers, one row each.
    pub fn channels<const K: usize>(&self, radio: &RadioParams, points_m: &[Vec3; K]) -> Result<[[C32; N]; K], ChannelError> {
        let mut h = [[C32::new(0.0, 0.0); N]; K];
        for (row, p) in h.iter_mut().zip(points_m.iter()) {
            *row = self.channel(radio, p)?;
        }
        Ok(h)
    }
}

/// Received amplitude `h·w = Σ_n h_n w_n` (no conjugate, NOTES §1).
#[inline]
pub fn amplitude(h: &[C32], w: &[C32]) -> C32 {
    let mut acc = C32::new(0.0, 0.0);
    for (a, b) in h.iter().zip(w.iter()) {
        acc += a * b;
    }
    acc
}

/// Total transmit power `Σ_m ‖w_m‖²` in watts (beams are in √W).
pub fn tx_power_w(beams: &[C32]) -> f32 {
    beams.iter().map(|w| w.norm_sqr()).sum()
}

/// Per-UAV SINR (eq. 15). `h_uav` and `beams` are `M` rows of `n` values; `out` has `M`.
pub fn sinr_into(h_uav: &[C32], beams: &[C32], n: usize, noise_w: f32, out: &mut [f32]) -> Result<(), ChannelError> {
    let m = out.len();
    if n == 0 || h_uav.len() != m * n || beams.len() != m * n {
        return Err(ChannelError::LengthMismatch);
    }
    for (k, (h, slot)) in h_uav.chunks_exact(n).zip(out.iter_mut()).enumerate() {
        let mut signal_w = 0.0;
        let mut interference_w = 0.0;
        for (i, w) in beams.chunks_exact(n).enumerate() {
            let p = amplitude(h, w).norm_sqr();
            if i == k {
                signal_w = p;
            } else {
                interference_w += p;
            }
        }
        *slot = signal_w / (interference_w + noise_w);
    }
    Ok(())
}

/// Per-target sensing SNR (eq. 20): `Σ_m |h_j·w_m|² / σ_s²`. `h_target` is `J` rows.
pub fn sensing_snr_into(h_target: &[C32], beams: &[C32], n: usize, noise_w: f32, out: &mut [f32]) -> Result<(), ChannelError> {
    let j = out.len();
    if n == 0 || h_target.len() != j * n || !beams.len().is_multiple_of(n) {
        return Err(ChannelError::LengthMismatch);
    }
    for (h, slot) in h_target.chunks_exact(n).zip(out.iter_mut()) {
        let power_w: f32 = beams.chunks_exact(n).map(|w| amplitude(h, w).norm_sqr()).sum();
        *slot = power_w / noise_w;
    }
    Ok(())
}

/// Achievable rate `log2(1 + SINR)` in bit/s/Hz, as `log1p(SINR) · log2(e)`: forming `1 + SINR`
/// in f32 first would round away all but a few bits of a low SINR (at 1.4e-5 the rate came
/// out 0.4 % high); `log1pf` keeps the full relative precision down to the smallest SINR.
#[inline]
pub fn rate_bps_hz(sinr: f32) -> f32 {
    libm::log1pf(sinr) * core::f32::consts::LOG2_E
}

/// Everything the channel yields for one slot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlotMetrics<const M: usize, const J: usize> {
    /// Linear SINR per UAV (eq. 15).
    pub sinr: [f32; M],
    /// Rate per UAV, `log2(1 + SINR)` in bit/s/Hz.
    pub rate_bps_hz: [f32; M],
    /// R_total: sum of the UAV rates, in bit/s/Hz.
    pub sum_rate_bps_hz: f32,
    /// Linear SNR per target.
    pub sensing_snr: [f32; J],
    /// Linear mean over targets (the quantity constraint P1f bounds).
    pub sensing_snr_mean: f32,
    /// Total transmit power `Σ_m ‖w_m‖²` in watts.
    pub tx_power_w: f32,
}

/// Metrics of one slot from the channels and the beams.
pub fn slot_metrics<const N: usize, const M: usize, const J: usize>(
    h_uav: &[[C32; N]; M],
    h_target: &[[C32; N]; J],
    beams: &[[C32; N]; M],
    radio: &RadioParams,
) -> SlotMetrics<M, J> {
    let mut sinr = [0.0; M];
    let mut sensing_snr = [0.0; J];
    // Sizes are consistent by construction, so these cannot fail.
    let _ = sinr_into(h_uav.as_flattened(), beams.as_flattened(), N, radio.noise_comm_w, &mut sinr);
    let _ = sensing_snr_into(h_target.as_flattened(), beams.as_flattened(), N, radio.noise_sense_w, &mut sensing_snr);
    let mut rate = [0.0; M];
    for (r, s) in rate.iter_mut().zip(sinr.iter()) {
        *r = rate_bps_hz(*s);
    }
    let sensing_snr_mean = if J == 0 { 0.0 } else { sensing_snr.iter().sum::<f32>() / J as f32 };
    SlotMetrics {
        sinr,
        rate_bps_hz: rate,
        sum_rate_bps_hz: rate.iter().sum(),
        sensing_snr,
        sensing_snr_mean,
        tx_power_w: tx_power_w(beams.as_flattened()),
    }
}
