//! The structured beam head (issue 12 §3): the beam actor predicts 2M numbers, and the beams
//! follow in closed form from the CSI the actor sees.
//!
//! Form: the optimal structure of multi-user downlink beams (Björnson, Bengtsson, Ottersten,
//! IEEE SP Magazine 2014, eq. 14): `w_k ∝ (I + Σ_i λ_i g_i g_iᴴ)⁻¹ g_k`, with `g_i = conj(h_i)`
//! in this crate's amplitude convention (`h·w`, no conjugate), and a power share per UAV.
//! λ → 0 is MRT, λ → ∞ zero-forcing; a UAV whose λ is small is served without being nulled, one
//! whose share is small is switched off. The parameters, each in [-1, 1] (the actor's tanh):
//! - `a[k]`, k < M: power share `q_k = e^{κ a_k} / Σ_i e^{κ a_i}` with [`POWER_SHARE_SPAN`] κ;
//! - `a[M + i]`: `λ_i = 10^{Λ a_{M+i}} / ρ²` with [`LAMBDA_DECADES`] Λ, where `ρ²` is the mean
//!   squared norm of the non-zero rows (the UAVs present), so λ is relative to the channels' scale.
//!
//! The sensing constraint is left to the controller's sensing guard
//! ([`crate::shield::guard_sensing`]), which blends the beams towards the targets by just enough.
//!
//! Runs in f32 in both inference modes, like the shield (the Cortex-M4F has an FPU); only the
//! actor's forward pass differs between them. The output is a beam action (entries in [-1, 1],
//! unit Frobenius norm) that [`crate::env::Env::beams_from_action`] scales to full power, so
//! everything downstream of the actor is the same for both heads.

use crate::channel::C32;
use crate::mlp::LayerShape;
use crate::scenario::{BeamActor, HeadActor};
use crate::sizes::{ACT_BEAM, ANTENNAS, OBS_BEAM, TARGETS, UAVS};

pub use crate::sizes::HEAD_PARAMS;

/// κ: `a = ±1` gives a power ratio of `e^{2κ}` between two UAVs (about 3000:1 at 4), enough
/// to switch a UAV off.
pub const POWER_SHARE_SPAN: f32 = 4.0;
/// Λ: λ spans `10^{±Λ}` around `1/ρ²`, from MRT to zero-forcing.
pub const LAMBDA_DECADES: f32 = 3.0;

/// Which head a beam actor has, read from its output width.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BeamHead {
    /// The actor outputs the beams themselves (`ACT_BEAM` numbers), the paper's design.
    Direct,
    /// The actor outputs [`HEAD_PARAMS`] numbers; [`structured_beam_action`] makes the beams.
    Structured,
}

impl BeamHead {
    /// Output width of a beam actor with this head.
    pub const fn outputs(self) -> usize {
        match self {
            BeamHead::Direct => ACT_BEAM,
            BeamHead::Structured => HEAD_PARAMS,
        }
    }
    /// Layer shapes of a beam actor with this head (what its blob declares).
    pub const fn shapes(self) -> [LayerShape; 3] {
        match self {
            BeamHead::Direct => BeamActor::SHAPES,
            BeamHead::Structured => HeadActor::SHAPES,
        }
    }
    /// Multiply-accumulates of one forward pass of that actor.
    pub const fn macs(self) -> usize {
        match self {
            BeamHead::Direct => BeamActor::MACS,
            BeamHead::Structured => HeadActor::MACS,
        }
    }
    /// The head whose actor has `outputs` outputs, if any.
    pub const fn from_outputs(outputs: usize) -> Option<BeamHead> {
        match outputs {
            ACT_BEAM => Some(BeamHead::Direct),
            HEAD_PARAMS => Some(BeamHead::Structured),
            _ => None,
        }
    }
    /// Lower-case name, for reports and logs.
    pub const fn name(self) -> &'static str {
        match self {
            BeamHead::Direct => "direct",
            BeamHead::Structured => "structured",
        }
    }
}

/// The UAV rows of a beam observation (as the environment writes them: scaled and turned
/// by a common phase per row, which changes no `|h·w|`).
pub fn uav_rows(observation: &[f32; OBS_BEAM]) -> [[C32; ANTENNAS]; UAVS] {
    let mut h = [[C32::new(0.0, 0.0); ANTENNAS]; UAVS];
    for (i, c) in h.as_flattened_mut().iter_mut().enumerate() {
        *c = C32::new(observation[2 * i], observation[2 * i + 1]);
    }
    h
}

/// In-place Cholesky `A = L Lᴴ` of a Hermitian positive-definite `A` (lower triangle used
/// and overwritten); false if a pivot is not positive and finite.
fn cholesky<const N: usize>(a: &mut [[C32; N]; N]) -> bool {
    for j in 0..N {
        let mut d = a[j][j].re;
        for k in 0..j {
            d -= a[j][k].norm_sqr();
        }
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let l_jj = crate::fpu::sqrtf(d);
        a[j][j] = C32::new(l_jj, 0.0);
        for i in (j + 1)..N {
            let mut s = a[i][j];
            for k in 0..j {
                s -= a[i][k] * a[j][k].conj();
            }
            a[i][j] = s / l_jj;
        }
    }
    true
}

/// Solves `L Lᴴ x = b` with the factor of [`cholesky`].
fn cholesky_solve<const N: usize>(l: &[[C32; N]; N], b: &[C32; N]) -> [C32; N] {
    let mut y = *b;
    for i in 0..N {
        let mut s = y[i];
        for k in 0..i {
            s -= l[i][k] * y[k];
        }
        y[i] = s / l[i][i].re;
    }
    for i in (0..N).rev() {
        let mut s = y[i];
        for k in (i + 1)..N {
            s -= l[k][i].conj() * y[k];
        }
        y[i] = s / l[i][i].re;
    }
    y
}

/// Unit-Frobenius-norm beams `[M × N]` from head parameters and the UAV rows `h`; NaN beams
/// when the parameters or the rows are unusable (non-finite, all-zero rows), which the beam
/// shield turns into its MRT fallback.
pub fn structured_beams<const N: usize, const M: usize>(params: &[f32], h: &[[C32; N]; M]) -> [[C32; N]; M] {
    // The mean over the UAVs present: an absent UAV's zero row (crate::presence) must not move
    // the λ scale of the others.
    let norms_sq = h.map(|r| r.iter().map(|c| c.norm_sqr()).sum::<f32>());
    let present = norms_sq.iter().filter(|x| **x > 0.0).count().max(1);
    let rho_sq = norms_sq.iter().sum::<f32>() / present as f32;
    structured_beams_around(params, h, rho_sq)
}

/// [`structured_beams`] with λ relative to `1 / scale_sq` (λ_i = 10^{Λ a_{M+i}} / `scale_sq`)
/// instead of `1/ρ²`.
pub fn structured_beams_around<const N: usize, const M: usize>(params: &[f32], h: &[[C32; N]; M], scale_sq: f32) -> [[C32; N]; M] {
    let nan = [[C32::new(f32::NAN, f32::NAN); N]; M];
    if params.len() != 2 * M || !params.iter().all(|x| x.is_finite()) {
        return nan;
    }
    if !(scale_sq > 0.0 && scale_sq.is_finite()) {
        return nan;
    }
    // A = I + Σ_i λ_i g_i g_iᴴ with g = conj(h): A[a][b] = δ_ab + Σ_i λ_i conj(h_ia) h_ib.
    let mut a = [[C32::new(0.0, 0.0); N]; N];
    for (n, row) in a.iter_mut().enumerate() {
        row[n] = C32::new(1.0, 0.0);
    }
    for (i, hi) in h.iter().enumerate() {
        let x = params[M + i].clamp(-1.0, 1.0) * LAMBDA_DECADES * core::f32::consts::LN_10;
        let lambda = libm::expf(x) / scale_sq;
        for r in 0..N {
            for c in 0..N {
                a[r][c] += hi[r].conj() * hi[c] * lambda;
            }
        }
    }
    if !cholesky(&mut a) {
        return nan;
    }
    // Power shares: a softmax, shifted by the largest exponent so that nothing overflows.
    let top = params[..M].iter().fold(-1.0f32, |t, x| crate::float::max_f32(t, x.clamp(-1.0, 1.0)));
    let mut share = [0.0f32; M];
    for (q, x) in share.iter_mut().zip(params[..M].iter()) {
        *q = libm::expf(POWER_SHARE_SPAN * (x.clamp(-1.0, 1.0) - top));
    }
    let total: f32 = share.iter().sum();
    let mut w = [[C32::new(0.0, 0.0); N]; M];
    for (k, (wk, hk)) in w.iter_mut().zip(h.iter()).enumerate() {
        let g: [C32; N] = core::array::from_fn(|n| hk[n].conj());
        let v = cholesky_solve(&a, &g);
        let norm_sq: f32 = v.iter().map(|c| c.norm_sqr()).sum();
        if !(norm_sq > 0.0 && norm_sq.is_finite()) {
            // A zero row gets a zero beam; its share is lost, the others keep theirs.
            continue;
        }
        let scale = crate::fpu::sqrtf(share[k] / total / norm_sq);
        for (x, vn) in wk.iter_mut().zip(v.iter()) {
            *x = *vn * scale;
        }
    }
    if !w.as_flattened().iter().any(|c| c.norm_sqr() > 0.0) {
        return nan;
    }
    w
}

/// The beam action of head parameters `params` on beam observation `observation`: beams of
/// [`structured_beams`] as `re, im` per antenna, UAV by UAV (entries in [-1, 1]).
pub fn structured_beam_action(params: &[f32; HEAD_PARAMS], observation: &[f32; OBS_BEAM]) -> [f32; ACT_BEAM] {
    let w = structured_beams(params, &uav_rows(observation));
    let mut action = [0.0f32; ACT_BEAM];
    for (i, c) in w.as_flattened().iter().enumerate() {
        // Unit Frobenius norm bounds every entry by 1; the clamp only guards rounding.
        action[2 * i] = if c.re.is_finite() { c.re.clamp(-1.0, 1.0) } else { f32::NAN };
        action[2 * i + 1] = if c.im.is_finite() { c.im.clamp(-1.0, 1.0) } else { f32::NAN };
    }
    action
}

/// CSI rows in o_beam: the UAVs, then the targets.
const CSI_ROWS: usize = UAVS + TARGETS;
/// Entries [`correlation_features`] fills: the row norms, the normalised correlations of every
/// pair of rows (real and imaginary parts), the magnitudes of the UAV pairs' correlations, and
/// the share of UAVs present.
pub const CORRELATION_FEATURES: usize = CSI_ROWS + CSI_ROWS * (CSI_ROWS - 1) + UAVS * (UAVS - 1) / 2 + 1;
const _: () = assert!(CORRELATION_FEATURES <= OBS_BEAM, "the correlation features must fit o_beam's width");

/// The beam actor's input under observation layout 5 ([`crate::scenario::UavLayout::Correlation`]),
/// from the beam observation `observation` (its CSI rows as the environment writes them),
/// padded with zeros to o_beam's width:
/// - each row's norm ‖r_i‖ (UAVs, then targets; zero for an absent UAV);
/// - for each pair i < j, `r_iᴴ r_j / (‖r_i‖ ‖r_j‖)`, real then imaginary (zero when a row is);
/// - for each pair of UAVs, the magnitude of that correlation;
/// - the share of the M UAVs present.
///
/// What the structured head's parameters depend on is how strong each channel is and how
/// much the channels overlap, which raw CSI gives an MLP only through products it has to learn;
/// these are those products, bounded (|correlation| ≤ 1).
pub fn correlation_features(observation: &[f32; OBS_BEAM]) -> [f32; OBS_BEAM] {
    let mut rows = [[C32::new(0.0, 0.0); ANTENNAS]; CSI_ROWS];
    for (i, c) in rows.as_flattened_mut().iter_mut().enumerate() {
        *c = C32::new(observation[2 * i], observation[2 * i + 1]);
    }
    let norms = rows.map(|r| crate::fpu::sqrtf(r.iter().map(|c| c.norm_sqr()).sum::<f32>()));
    let mut f = [0.0f32; OBS_BEAM];
    f[..CSI_ROWS].copy_from_slice(&norms);
    let mut k = CSI_ROWS;
    let mut m = CSI_ROWS + CSI_ROWS * (CSI_ROWS - 1);
    for i in 0..CSI_ROWS {
        for j in (i + 1)..CSI_ROWS {
            let mut c = C32::new(0.0, 0.0);
            for (a, b) in rows[i].iter().zip(rows[j].iter()) {
                c += a.conj() * b;
            }
            let d = norms[i] * norms[j];
            let c = if d > 0.0 && d.is_finite() { c / d } else { C32::new(0.0, 0.0) };
            f[k] = c.re;
            f[k + 1] = c.im;
            k += 2;
            if j < UAVS {
                f[m] = crate::fpu::sqrtf(c.norm_sqr());
                m += 1;
            }
        }
    }
    f[m] = norms[..UAVS].iter().filter(|n| **n > 0.0).count() as f32 / UAVS as f32;
    f
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::channel::amplitude;

    fn rows() -> [[C32; 4]; 4] {
        core::array::from_fn(|m| {
            core::array::from_fn(|n| {
                let phase = 0.7 * (m * n) as f32 + 0.3 * m as f32;
                C32::new(libm::cosf(phase), libm::sinf(phase)) * (1.0 + m as f32)
            })
        })
    }

    /// The correlation features: the norms, correlations bounded by 1, a row turned by a
    /// common phase changes only its correlations' phases (not their magnitudes), an absent
    /// UAV's zero row gives zeros, and NaN stays visible (the actor refuses it).
    #[test]
    fn correlation_features_are_bounded_and_see_what_matters() {
        let mut obs = [0.0f32; OBS_BEAM];
        for (i, x) in obs.iter_mut().enumerate() {
            *x = libm::sinf(0.37 * i as f32 + 0.1) * (1.0 + (i / 8) as f32);
        }
        let f = correlation_features(&obs);
        let rows = CSI_ROWS;
        for (i, n) in f[..rows].iter().enumerate() {
            let expect = crate::fpu::sqrtf(obs[8 * i..8 * (i + 1)].iter().map(|x| x * x).sum::<f32>());
            assert!((n - expect).abs() < 1e-5, "norm {i}");
        }
        assert!(f[rows..CORRELATION_FEATURES - 1].iter().all(|x| x.abs() <= 1.0 + 1e-5));
        assert!(f[CORRELATION_FEATURES..].iter().all(|x| *x == 0.0));
        assert_eq!(f[CORRELATION_FEATURES - 1], 1.0);
        // Turn UAV 1's row by a common phase: its pairs' magnitudes stay.
        let mut turned = obs;
        for a in 0..ANTENNAS {
            let c = C32::new(obs[8 + 2 * a], obs[8 + 2 * a + 1]) * C32::new(libm::cosf(0.9), libm::sinf(0.9));
            turned[8 + 2 * a] = c.re;
            turned[8 + 2 * a + 1] = c.im;
        }
        let g = correlation_features(&turned);
        let mags = CSI_ROWS + CSI_ROWS * (CSI_ROWS - 1);
        for k in mags..CORRELATION_FEATURES - 1 {
            assert!((f[k] - g[k]).abs() < 1e-5, "magnitude {k}");
        }
        assert!(f[rows..mags].iter().zip(&g[rows..mags]).any(|(a, b)| (a - b).abs() > 1e-3), "phases should move");
        // UAV 2 absent: its norm, its correlations and the present share follow.
        let mut absent = obs;
        absent[16..24].iter_mut().for_each(|x| *x = 0.0);
        let h = correlation_features(&absent);
        assert_eq!(h[2], 0.0);
        assert_eq!(h[CORRELATION_FEATURES - 1], 0.75);
        let mut bad = obs;
        bad[3] = f32::NAN;
        assert!(correlation_features(&bad).iter().any(|x| x.is_nan()));
    }

    fn leakage(w: &[[C32; 4]; 4], h: &[[C32; 4]; 4]) -> f32 {
        let mut off = 0.0;
        for (m, hm) in h.iter().enumerate() {
            for (k, wk) in w.iter().enumerate() {
                if k != m {
                    off += amplitude(hm, wk).norm_sqr();
                }
            }
        }
        off
    }

    #[test]
    fn large_lambda_nulls_interference_and_small_lambda_is_mrt() {
        let h = rows();
        let zf = structured_beams(&[0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0], &h);
        let mrt = structured_beams(&[0.0, 0.0, 0.0, 0.0, -1.0, -1.0, -1.0, -1.0], &h);
        assert!(leakage(&zf, &h) < 1e-2 * leakage(&mrt, &h), "zf {} mrt {}", leakage(&zf, &h), leakage(&mrt, &h));
        // λ → 0: each beam along conj(h_k).
        for (wk, hk) in mrt.iter().zip(h.iter()) {
            let g = crate::fpu::sqrtf(amplitude(hk, wk).norm_sqr());
            let bound = crate::fpu::sqrtf(hk.iter().map(|c| c.norm_sqr()).sum::<f32>() * wk.iter().map(|c| c.norm_sqr()).sum::<f32>());
            assert!(g > 0.99 * bound, "{g} vs Cauchy–Schwarz {bound}");
        }
    }

    #[test]
    fn power_shares_follow_the_softmax_and_sum_to_one() {
        let h = rows();
        let w = structured_beams(&[1.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], &h);
        let p: [f32; 4] = core::array::from_fn(|k| w[k].iter().map(|c| c.norm_sqr()).sum());
        assert!((p.iter().sum::<f32>() - 1.0).abs() < 1e-5, "{p:?}");
        let expected = libm::expf(2.0 * POWER_SHARE_SPAN);
        assert!((p[0] / p[1] / expected - 1.0).abs() < 1e-3, "{p:?}");
        assert!((p[2] / p[3] - 1.0).abs() < 1e-4);
    }

    #[test]
    fn unusable_inputs_give_nan_beams_for_the_shield() {
        let h = rows();
        assert!(structured_beams(&[f32::NAN; 8], &h)[0][0].re.is_nan());
        assert!(structured_beams(&[0.0; 7], &h)[0][0].re.is_nan());
        assert!(structured_beams(&[0.0; 8], &[[C32::new(0.0, 0.0); 4]; 4])[0][0].re.is_nan());
        let inf = [[C32::new(f32::INFINITY, 0.0); 4]; 4];
        assert!(structured_beams(&[0.0; 8], &inf)[0][0].re.is_nan());
        // Out-of-range parameters are clamped, not refused.
        let a = structured_beams(&[9.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -9.0], &h);
        let b = structured_beams(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0], &h);
        assert_eq!(a, b);
    }

    #[test]
    fn a_common_row_scale_changes_no_beam() {
        // Observation layout 4 scales every row by √(P_max / P_ref): the beams stay.
        let h = rows();
        let scaled = h.map(|r| r.map(|c| c * 0.6));
        let params = [0.3, -0.2, 0.1, 0.5, 0.4, -0.3, 0.9, 0.0];
        let (w, v) = (structured_beams(&params, &h), structured_beams(&params, &scaled));
        for (a, b) in w.as_flattened().iter().zip(v.as_flattened().iter()) {
            assert!((*a - *b).norm_sqr() < 1e-10, "{a} vs {b}");
        }
    }

    #[test]
    fn a_common_row_phase_changes_no_gain() {
        let h = rows();
        let turned: [[C32; 4]; 4] = core::array::from_fn(|m| {
            let t = C32::new(libm::cosf(m as f32), libm::sinf(m as f32));
            core::array::from_fn(|n| h[m][n] * t)
        });
        let params = [0.3, -0.2, 0.1, 0.5, 0.4, -0.3, 0.9, 0.0];
        let (w, v) = (structured_beams(&params, &h), structured_beams(&params, &turned));
        for m in 0..4 {
            for k in 0..4 {
                let (a, b) = (amplitude(&h[m], &w[k]).norm_sqr(), amplitude(&h[m], &v[k]).norm_sqr());
                assert!((a - b).abs() <= 1e-4 * (a + b) + 1e-9, "{m} {k}: {a} {b}");
            }
        }
    }
}
