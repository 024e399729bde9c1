//! `sixdma beams`: the per-slot beam optimiser (issue 7).
//!
//! Problem: maximise `Σ_m log2(1 + SINR_m)` subject to `Σ_m ‖w_m‖² ≤ P` and the linear mean
//! of the per-target sensing SNR `≥ Γ_min`, on the core's model (amplitude `h·w` without
//! conjugate, NOTES §1).
//!
//! Method: full power is optimal (scaling every beam up raises every SINR and every SNR), so
//! the beams live on the sphere `‖W‖_F² = P`. The local method repairs a start onto the
//! feasible side, then runs an augmented Lagrangian for the sensing constraint whose inner
//! problems Riemannian L-BFGS solves on the sphere; a final repair blends each beam toward the
//! sensing-optimal direction until the constraint holds with a small margin, so that the f32
//! re-evaluation by the core's formulas still meets it. The optima of a tight constraint
//! differ mainly in whom they serve, and a zero beam is stationary (ascent never switches a
//! UAV back on), so the starts are MRT, regularised and plain ZF, plus regularised ZF for
//! every proper subset of the UAVs (M ≤ 4); for larger M, single-UAV and pair seeds and a
//! search that switches UAVs on, off or swaps them. The best feasible result wins. All of it
//! is deterministic.
//!
//! With `|h·w|² = wᴴ (h̄ hᵀ) w`, the mean SNR is `P/(J σ_s²) · Σ_m v_mᴴ A v_m` for
//! `A = Σ_j h̄_j h_jᵀ` and unit-norm `V`: its maximum is `P λ_max(A)/(J σ_s²)`, reached by any
//! beams along A's top eigenvector.

use std::time::Instant;

use serde::{Deserialize, Serialize};
use sixdma_core::channel::{C32, Complex};

use crate::slot::state::{self, ChannelReport, Geometry};

/// Complex double, the optimiser's working type.
pub type C64 = Complex<f64>;

/// Relative margin kept above Γ_min so the f32 re-evaluation stays feasible (f32 rounding
/// is ~1e-7 relative); larger ones are tried if it still fails.
const SENSE_MARGINS: [f64; 3] = [1e-4, 1e-3, 1e-2];
/// Beams are scaled to this fraction of `p_max_w` so f32 rounding cannot exceed the budget.
const POWER_FRACTION: f64 = 1.0 - 1e-5;
/// Every proper subset of the UAVs gets its own start while there are at most this many
/// (M ≤ 4); beyond, an add/remove search explores whom to serve.
const SUBSET_STARTS_MAX: usize = 14;
/// Up to this many UAVs, every pair seeds a start too (28 at most).
const PAIR_SEEDS_UAVS_MAX: usize = 8;

/// What the optimiser returns.
#[derive(Debug, Clone)]
pub struct BeamSolution {
    /// `M × N` row-major, √W, exactly what is printed.
    pub beams: Vec<C32>,
    /// The core's evaluation of `beams`.
    pub report: ChannelReport,
    /// Mean sensing SNR ≥ Γ_min by the f32 evaluation (true without targets: nothing to sense).
    pub feasible: bool,
    /// Largest mean sensing SNR (linear) any beams reach at full power; `None` without targets.
    pub sensing_snr_mean_max: Option<f64>,
}

/// What `sixdma beams` prints.
#[derive(Debug, Serialize, Deserialize, Clone, PartialEq)]
pub struct BeamsReport {
    #[serde(flatten)]
    pub metrics: ChannelReport,
    /// One beam per UAV, N `[re, im]` values each, in √W (the `channel` input layout).
    pub beamforming: Vec<Vec<[f32; 2]>>,
    pub feasible: bool,
    /// Wall time of the optimisation, milliseconds.
    pub solve_ms: f64,
}

fn dot(h: &[C64], v: &[C64]) -> C64 {
    h.iter().zip(v).fold(C64::new(0.0, 0.0), |acc, (a, b)| acc + a * b)
}

/// `Re⟨x, y⟩`: the real inner product of the beams seen as real vectors.
fn inner_re(x: &[C64], y: &[C64]) -> f64 {
    x.iter().zip(y).map(|(a, b)| a.re * b.re + a.im * b.im).sum()
}

fn norm2(x: &[C64]) -> f64 {
    x.iter().map(|z| z.norm_sqr()).sum()
}

fn normalise(x: &mut [C64]) {
    let norm = norm2(x).sqrt();
    if norm > 0.0 {
        x.iter_mut().for_each(|z| *z /= norm);
    }
}

/// Largest eigenvalue and a unit eigenvector of a Hermitian `n × n` matrix (row-major), by
/// cyclic Jacobi on its real `2n × 2n` embedding `[[Re, −Im], [Im, Re]]`.
fn top_eigen(a: &[C64], n: usize) -> (f64, Vec<C64>) {
    let k = 2 * n;
    let mut s = vec![0.0f64; k * k];
    for r in 0..n {
        for c in 0..n {
            let z = a[r * n + c];
            s[r * k + c] = z.re;
            s[r * k + c + n] = -z.im;
            s[(r + n) * k + c] = z.im;
            s[(r + n) * k + c + n] = z.re;
        }
    }
    let mut vecs = vec![0.0f64; k * k];
    (0..k).for_each(|i| vecs[i * k + i] = 1.0);
    let scale: f64 = s.iter().map(|x| x * x).sum();
    for _sweep in 0..64 {
        let off: f64 = (0..k).flat_map(|p| (0..k).filter(move |q| *q != p).map(move |q| (p, q))).map(|(p, q)| s[p * k + q].powi(2)).sum();
        if off <= 1e-30 * scale {
            break;
        }
        for p in 0..k {
            for q in p + 1..k {
                let apq = s[p * k + q];
                if apq.abs() <= 1e-300 {
                    continue;
                }
                let theta = (s[q * k + q] - s[p * k + p]) / (2.0 * apq);
                let t = if theta.abs() > 1e150 { 0.5 / theta } else { theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt()) };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let sn = t * c;
                for r in 0..k {
                    let (x, y) = (s[r * k + p], s[r * k + q]);
                    s[r * k + p] = c * x - sn * y;
                    s[r * k + q] = sn * x + c * y;
                }
                for r in 0..k {
                    let (x, y) = (s[p * k + r], s[q * k + r]);
                    s[p * k + r] = c * x - sn * y;
                    s[q * k + r] = sn * x + c * y;
                }
                for r in 0..k {
                    let (x, y) = (vecs[r * k + p], vecs[r * k + q]);
                    vecs[r * k + p] = c * x - sn * y;
                    vecs[r * k + q] = sn * x + c * y;
                }
            }
        }
    }
    // Each eigenvalue appears twice; the first index wins ties, so the result is deterministic.
    let best = (0..k).fold(0, |b, i| if s[i * k + i] > s[b * k + b] { i } else { b });
    let mut u: Vec<C64> = (0..n).map(|r| C64::new(vecs[r * k + best], vecs[(r + n) * k + best])).collect();
    normalise(&mut u);
    (s[best * k + best], u)
}

/// Solves `a x = b` for `b` with `cols` columns (row-major), Gaussian elimination with partial
/// pivoting; `None` when singular.
fn solve(mut a: Vec<C64>, n: usize, mut b: Vec<C64>, cols: usize) -> Option<Vec<C64>> {
    for col in 0..n {
        let pivot = (col..n).max_by(|x, y| a[x * n + col].norm_sqr().total_cmp(&a[y * n + col].norm_sqr()))?;
        if a[pivot * n + col].norm_sqr() == 0.0 {
            return None;
        }
        for c in 0..n {
            a.swap(col * n + c, pivot * n + c);
        }
        for c in 0..cols {
            b.swap(col * cols + c, pivot * cols + c);
        }
        let d = a[col * n + col];
        for r in col + 1..n {
            let f = a[r * n + col] / d;
            for c in col..n {
                let x = a[col * n + c];
                a[r * n + c] -= f * x;
            }
            for c in 0..cols {
                let x = b[col * cols + c];
                b[r * cols + c] -= f * x;
            }
        }
    }
    for r in (0..n).rev() {
        for c in 0..cols {
            let mut acc = b[r * cols + c];
            for k in r + 1..n {
                acc -= a[r * n + k] * b[k * cols + c];
            }
            b[r * cols + c] = acc / a[r * n + r];
        }
    }
    Some(b)
}

/// Largest eigenvalue and unit eigenvector of `A = Σ_j h̄_j h_jᵀ` (`|h_j·w|² = wᴴ (h̄_j h_jᵀ) w`);
/// zero and zeros without targets.
fn sensing_eigen(geo: &Geometry) -> (f64, Vec<C64>) {
    let n = geo.antennas();
    if geo.targets_m.is_empty() {
        return (0.0, vec![C64::new(0.0, 0.0); n]);
    }
    let mut a = vec![C64::new(0.0, 0.0); n * n];
    for row in geo.h_target.chunks_exact(n) {
        for r in 0..n {
            for c in 0..n {
                let (x, y) = (row[r], row[c]);
                a[r * n + c] += C64::new(x.re as f64, -x.im as f64) * C64::new(y.re as f64, y.im as f64);
            }
        }
    }
    // Scale to O(1) so that Jacobi's squared entries cannot underflow for weak channels.
    let peak = a.iter().map(|z| z.norm_sqr()).fold(0.0f64, f64::max).sqrt();
    if !(peak > 0.0 && peak.is_finite()) {
        return (0.0, vec![C64::new(0.0, 0.0); n]);
    }
    a.iter_mut().for_each(|z| *z /= peak);
    let (lambda, u) = top_eigen(&a, n);
    (lambda * peak, u)
}

/// Augmented-Lagrangian state for `s(V) ≥ target`.
#[derive(Clone, Copy)]
struct Multiplier {
    mu: f64,
    rho: f64,
    target: f64,
}

/// The problem in normalised units: `‖V‖_F = 1` stands for full power.
struct Problem {
    m: usize,
    n: usize,
    /// `h_m·√(P/σ_c²)`, `M × N`: `|h_k·v_i|²` is beam i's power at UAV k over the noise.
    h: Vec<C64>,
    /// `h_j / √λ_max(A)`, `J × N`: `s(V) = Σ_j Σ_i |h_j·v_i|²` lies in `[0, 1]`.
    ht: Vec<C64>,
    /// Top eigenvector of `A`, unit norm.
    u: Vec<C64>,
    /// Mean sensing SNR (linear) at `s = 1`, i.e. its maximum.
    snr_mean_max: f64,
    /// Inner stopping threshold on the tangent gradient, relative to MRT's rate (the rate and
    /// its gradient scale together in the low-SNR regime).
    grad_tol: f64,
    /// Constraint `s(V) ≥ tau`; `None` when vacuous (no targets, `Γ_min ≤ 0`) or out of reach
    /// of any beam (zero channels).
    tau: Option<f64>,
    amp: Vec<C64>,
}

impl Problem {
    fn new(geo: &Geometry, p_max_w: f64, gamma_min: f64) -> Problem {
        let (m, n, j) = (geo.uavs_m.len(), geo.antennas(), geo.targets_m.len());
        let rate_scale = (p_max_w / geo.radio.noise_comm_w as f64).sqrt();
        let h = geo.h_uav.iter().map(|z| C64::new(z.re as f64, z.im as f64) * rate_scale).collect();
        let ht0: Vec<C64> = geo.h_target.iter().map(|z| C64::new(z.re as f64, z.im as f64)).collect();
        let (lambda_max, u) = sensing_eigen(geo);
        let snr_mean_max = if j == 0 { 0.0 } else { p_max_w * lambda_max / (j as f64 * geo.radio.noise_sense_w as f64) };
        let usable = lambda_max > 0.0 && snr_mean_max > 0.0 && snr_mean_max.is_finite();
        let ht = if usable { ht0.iter().map(|z| z / lambda_max.sqrt()).collect() } else { ht0 };
        let tau = (j > 0 && gamma_min > 0.0 && usable).then(|| gamma_min / snr_mean_max);
        let mut prob = Problem { m, n, h, ht, u, snr_mean_max, grad_tol: 0.0, tau, amp: vec![C64::new(0.0, 0.0); m * m] };
        let mrt = prob.mrt();
        prob.grad_tol = 1e-5 * prob.rate(&mrt, None).clamp(1e-200, 1.0);
        prob
    }

    /// Sum rate in nats; writes `∂R/∂v̄` into `grad` when given.
    fn rate(&mut self, v: &[C64], grad: Option<&mut [C64]>) -> f64 {
        let (m, n) = (self.m, self.n);
        for k in 0..m {
            for i in 0..m {
                self.amp[k * m + i] = dot(&self.h[k * n..(k + 1) * n], &v[i * n..(i + 1) * n]);
            }
        }
        let mut rate = 0.0;
        let mut grad = grad;
        if let Some(g) = grad.as_deref_mut() {
            g.iter_mut().for_each(|z| *z = C64::new(0.0, 0.0));
        }
        for k in 0..m {
            // Summed apart rather than as total − signal, which cancels at high SINR.
            let signal = self.amp[k * m + k].norm_sqr();
            let interference: f64 =
                1.0 + self.amp[k * m..(k + 1) * m].iter().enumerate().filter(|(i, _)| *i != k).map(|(_, a)| a.norm_sqr()).sum::<f64>();
            let total = interference + signal;
            rate += total.ln() - interference.ln();
            if let Some(g) = grad.as_deref_mut() {
                let hk = &self.h[k * n..(k + 1) * n];
                for i in 0..m {
                    let weight = if i == k { 1.0 / total } else { 1.0 / total - 1.0 / interference };
                    let coef = self.amp[k * m + i] * weight;
                    for (gz, hz) in g[i * n..(i + 1) * n].iter_mut().zip(hk) {
                        *gz += hz.conj() * coef;
                    }
                }
            }
        }
        rate
    }

    /// `s(V)`; adds `scale · ∂s/∂v̄` to `grad` when given.
    fn sense(&self, v: &[C64], grad: Option<(&mut [C64], f64)>) -> f64 {
        let n = self.n;
        let mut s = 0.0;
        let mut grad = grad;
        for row in self.ht.chunks_exact(n) {
            for (i, beam) in v.chunks_exact(n).enumerate() {
                let a = dot(row, beam);
                s += a.norm_sqr();
                if let Some((g, scale)) = grad.as_mut() {
                    for (gz, hz) in g[i * n..(i + 1) * n].iter_mut().zip(row) {
                        *gz += hz.conj() * a * *scale;
                    }
                }
            }
        }
        s
    }

    /// Augmented Lagrangian `R + ψ(s − target)`, `ψ(c) = (μ² − max(0, μ − ρc)²)/(2ρ)`.
    fn objective(&mut self, v: &[C64], al: Option<Multiplier>, mut grad: Option<&mut [C64]>) -> f64 {
        let rate = self.rate(v, grad.as_deref_mut());
        let Some(al) = al else { return rate };
        let s = self.sense(v, None);
        let q = (al.mu - al.rho * (s - al.target)).max(0.0);
        if q > 0.0
            && let Some(g) = grad
        {
            self.sense(v, Some((g, q)));
        }
        rate + (al.mu * al.mu - q * q) / (2.0 * al.rho)
    }

    /// Riemannian L-BFGS ascent on the unit sphere (history not transported: the direction is
    /// projected onto the tangent space instead); true when the gradient fell below `tol`.
    fn ascend(&mut self, v: &mut Vec<C64>, al: Option<Multiplier>, max_iter: usize, tol: f64) -> bool {
        const MEMORY: usize = 8;
        let len = v.len();
        let zero = C64::new(0.0, 0.0);
        let project = |v: &[C64], g: &mut [C64]| {
            let radial = inner_re(v, g);
            g.iter_mut().zip(v).for_each(|(gz, vz)| *gz -= vz * radial);
        };
        let mut g = vec![zero; len];
        let mut phi = self.objective(v, al, Some(&mut g));
        project(v, &mut g);
        // Ring buffer of (s, y) pairs; `stored` newest at `(head + MEMORY - 1) % MEMORY`.
        let mut hist_s = vec![zero; MEMORY * len];
        let mut hist_y = vec![zero; MEMORY * len];
        let mut hist_rho = [0.0f64; MEMORY];
        let (mut head, mut stored) = (0usize, 0usize);
        let mut alphas = [0.0f64; MEMORY];
        let mut d = vec![zero; len];
        let mut trial = vec![zero; len];
        let mut g_trial = vec![zero; len];
        let mut g_old = vec![zero; len];
        for _ in 0..max_iter {
            let g_norm = norm2(&g).sqrt();
            if g_norm <= tol {
                return true;
            }
            d.copy_from_slice(&g);
            let slot = |k: usize| (head + MEMORY - 1 - k) % MEMORY;
            for (k, alpha) in alphas.iter_mut().enumerate().take(stored) {
                let i = slot(k);
                let (s, y) = (&hist_s[i * len..(i + 1) * len], &hist_y[i * len..(i + 1) * len]);
                *alpha = hist_rho[i] * inner_re(s, &d);
                d.iter_mut().zip(y).for_each(|(dz, yz)| *dz -= yz * *alpha);
            }
            let gamma = if stored > 0 {
                let i = slot(0);
                1.0 / (hist_rho[i] * norm2(&hist_y[i * len..(i + 1) * len]))
            } else {
                1.0 / g_norm
            };
            d.iter_mut().for_each(|z| *z *= gamma);
            for k in (0..stored).rev() {
                let i = slot(k);
                let (s, y) = (&hist_s[i * len..(i + 1) * len], &hist_y[i * len..(i + 1) * len]);
                let beta = hist_rho[i] * inner_re(y, &d);
                d.iter_mut().zip(s).for_each(|(dz, sz)| *dz += sz * (alphas[k] - beta));
            }
            project(v, &mut d);
            let mut slope = inner_re(&d, &g);
            if slope.is_nan() || slope <= 0.0 {
                stored = 0;
                d.iter_mut().zip(&g).for_each(|(dz, gz)| *dz = gz / g_norm);
                slope = g_norm;
            }
            let mut step = 1.0;
            let mut accepted = false;
            for _ in 0..40 {
                trial.iter_mut().zip(v.iter().zip(&d)).for_each(|(t, (vz, dz))| *t = vz + dz * step);
                normalise(&mut trial);
                let phi_trial = self.objective(&trial, al, Some(&mut g_trial));
                if phi_trial >= phi + 1e-4 * step * slope {
                    phi = phi_trial;
                    accepted = true;
                    break;
                }
                step *= 0.5;
            }
            if !accepted {
                if stored == 0 {
                    return true;
                }
                stored = 0;
                continue;
            }
            project(&trial, &mut g_trial);
            // s = move, y = change of the (minimised) negative gradient, both on trial's tangent space.
            let (s, y) = (&mut hist_s[head * len..(head + 1) * len], &mut hist_y[head * len..(head + 1) * len]);
            s.iter_mut().zip(trial.iter().zip(v.iter())).for_each(|(sz, (a, b))| *sz = a - b);
            project(&trial, s);
            g_old.copy_from_slice(&g);
            project(&trial, &mut g_old);
            y.iter_mut().zip(g_old.iter().zip(&g_trial)).for_each(|(yz, (a, b))| *yz = a - b);
            let sy = inner_re(s, y);
            if sy > 1e-12 * (norm2(s) * norm2(y)).sqrt() {
                hist_rho[head] = 1.0 / sy;
                head = (head + 1) % MEMORY;
                stored = (stored + 1).min(MEMORY);
            } else {
                // The slot written held the oldest pair.
                stored = stored.min(MEMORY - 1);
            }
            std::mem::swap(v, &mut trial);
            std::mem::swap(&mut g, &mut g_trial);
        }
        false
    }

    /// Local optimisation from `start` (any scale), constraint aimed at `target` when given:
    /// repair the start onto the feasible side, estimate the multiplier there, then an
    /// augmented Lagrangian whose inner problems `ascend` solves.
    fn local(&mut self, start: &[C64], target: Option<f64>) -> Vec<C64> {
        let mut v = start.to_vec();
        normalise(&mut v);
        if norm2(&v) == 0.0 {
            v = self.mrt();
        }
        let Some(target) = target else {
            self.ascend(&mut v, None, 3000, self.grad_tol);
            return v;
        };
        v = self.repair(&v, target);
        let mu = self.multiplier_estimate(&v, target);
        // A stiff start (ρ = 100 against s ∈ [0, 1]) keeps the iterates near the boundary the
        // repaired start sits on; ρ grows only while the violation stalls.
        let mut al = Multiplier { mu, rho: 100.0, target };
        let mut prev_violation = f64::INFINITY;
        for _ in 0..40 {
            let converged = self.ascend(&mut v, Some(al), 400, self.grad_tol);
            let c = self.sense(&v, None) - target;
            let violation = (-c).max(0.0);
            let mu = (al.mu - al.rho * c).max(0.0);
            // The final repair absorbs what is left; 1e-7 of the target costs ~1e-7 of rate.
            let settled = (mu - al.mu).abs() <= 1e-4 * (1.0 + al.mu);
            al.mu = mu;
            if converged && violation <= 1e-7 * target && settled {
                break;
            }
            if violation > 0.25 * prev_violation {
                al.rho = (al.rho * 4.0).min(1e9);
            }
            prev_violation = violation;
        }
        v
    }

    /// [`Problem::local`] and the final repair: feasible whenever `target ≤ 1`.
    fn run(&mut self, start: &[C64], target: Option<f64>) -> Vec<C64> {
        let v = self.local(start, target);
        match target {
            Some(t) => self.repair(&v, t),
            None => v,
        }
    }

    /// Least-squares multiplier of the sensing constraint at `v` (zero where it is slack):
    /// `∇R + μ∇s ≈ 0` on the sphere's tangent space.
    fn multiplier_estimate(&mut self, v: &[C64], target: f64) -> f64 {
        if self.sense(v, None) > target * (1.0 + 1e-6) {
            return 0.0;
        }
        let mut g_rate = vec![C64::new(0.0, 0.0); v.len()];
        self.rate(v, Some(&mut g_rate));
        let mut g_sense = vec![C64::new(0.0, 0.0); v.len()];
        self.sense(v, Some((&mut g_sense, 1.0)));
        for g in [&mut g_rate, &mut g_sense] {
            let radial = inner_re(v, g);
            g.iter_mut().zip(v).for_each(|(gz, vz)| *gz -= vz * radial);
        }
        let denom = norm2(&g_sense);
        if denom > 0.0 { (-inner_re(&g_rate, &g_sense) / denom).max(0.0) } else { 0.0 }
    }

    /// Blends every beam toward the sensing-optimal direction (phase-aligned, per-beam power
    /// kept) just enough to reach `s ≥ target`; bisection on the blend weight.
    fn repair(&self, v: &[C64], target: f64) -> Vec<C64> {
        if self.sense(v, None) >= target {
            return v.to_vec();
        }
        let n = self.n;
        let mut aligned = vec![C64::new(0.0, 0.0); v.len()];
        for (beam, out) in v.chunks_exact(n).zip(aligned.chunks_exact_mut(n)) {
            let proj = self.u.iter().zip(beam).fold(C64::new(0.0, 0.0), |acc, (u, b)| acc + u.conj() * b);
            let phase = if proj.norm_sqr() > 0.0 { proj / proj.norm_sqr().sqrt() } else { C64::new(1.0, 0.0) };
            let power = norm2(beam).sqrt();
            out.iter_mut().zip(&self.u).for_each(|(o, u)| *o = u * phase * power);
        }
        let blend = |t: f64| {
            let mut w: Vec<C64> = v.iter().zip(&aligned).map(|(a, b)| a * (1.0 - t) + b * t).collect();
            normalise(&mut w);
            w
        };
        // Along x(t) = v + t(U − v), s·‖x‖² and ‖x‖² are quadratics in t, so the smallest
        // feasible t is a root of f(t) = s‖x‖² − target‖x‖²; f(0) < 0 ≤ f(1).
        let d: Vec<C64> = aligned.iter().zip(v).map(|(a, b)| a - b).collect();
        let (mut c0, mut c1, mut c2) = (0.0, 0.0, 0.0);
        for row in self.ht.chunks_exact(n) {
            for (vb, db) in v.chunks_exact(n).zip(d.chunks_exact(n)) {
                let (a, b) = (dot(row, vb), dot(row, db));
                c0 += a.norm_sqr();
                c1 += 2.0 * (a.conj() * b).re;
                c2 += b.norm_sqr();
            }
        }
        c0 -= target * norm2(v);
        c1 -= target * 2.0 * inner_re(v, &d);
        c2 -= target * norm2(&d);
        let root = if c2.abs() <= 1e-14 * (c0.abs() + c1.abs()) {
            -c0 / c1
        } else {
            let q = -0.5 * (c1 + c1.signum() * (c1 * c1 - 4.0 * c2 * c0).max(0.0).sqrt());
            [q / c2, c0 / q].into_iter().filter(|r| (0.0..=1.0).contains(r)).fold(1.0, f64::min)
        };
        let mut lo = if root.is_finite() { root.clamp(0.0, 1.0) } else { 0.0 };
        let nudged = (lo * (1.0 + 1e-12) + 1e-15).min(1.0);
        let w = blend(nudged);
        if self.sense(&w, None) >= target {
            return w;
        }
        // Rounding defeated the root: bisect what is left.
        let mut hi = 1.0;
        for _ in 0..50 {
            let mid = 0.5 * (lo + hi);
            if self.sense(&blend(mid), None) >= target {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        blend(hi)
    }

    fn mrt(&self) -> Vec<C64> {
        let n = self.n;
        let mut v: Vec<C64> = self.h.iter().map(|z| z.conj()).collect();
        for beam in v.chunks_exact_mut(n) {
            normalise(beam);
        }
        normalise(&mut v);
        v
    }

    /// Regularised ZF `(Σ_{k∈S} h̄_k h_kᵀ + αI)⁻¹ [h̄_k]_{k∈S}` for the UAVs in `served`
    /// (the others' beams zero); α = |S| is the MMSE choice.
    fn rzf(&self, alpha: f64, served: &[bool]) -> Option<Vec<C64>> {
        let (m, n) = (self.m, self.n);
        let mut a = vec![C64::new(0.0, 0.0); n * n];
        for row in self.h.chunks_exact(n).zip(served).filter(|(_, s)| **s).map(|(row, _)| row) {
            for r in 0..n {
                for c in 0..n {
                    a[r * n + c] += row[r].conj() * row[c];
                }
            }
        }
        (0..n).for_each(|i| a[i * n + i] += alpha);
        let mut b = vec![C64::new(0.0, 0.0); n * m];
        for k in (0..m).filter(|k| served[*k]) {
            for r in 0..n {
                b[r * m + k] = self.h[k * n + r].conj();
            }
        }
        let x = solve(a, n, b, m)?;
        let mut v: Vec<C64> = (0..m * n).map(|idx| x[(idx % n) * m + idx / n]).collect();
        normalise(&mut v);
        (norm2(&v) > 0.0 && v.iter().all(|z| z.re.is_finite() && z.im.is_finite())).then_some(v)
    }

    /// Every beam but the best one off; the best along the sensing-optimal direction. Of all
    /// beams along that direction, one user alone has the highest sum rate (the others would
    /// only interfere).
    fn sensing_optimal(&mut self) -> Vec<C64> {
        let (m, n) = (self.m, self.n);
        let mut best = (f64::NEG_INFINITY, vec![C64::new(0.0, 0.0); m * n]);
        for k in 0..m {
            let mut v = vec![C64::new(0.0, 0.0); m * n];
            v[k * n..(k + 1) * n].copy_from_slice(&self.u);
            let r = self.rate(&v, None);
            if r > best.0 {
                best = (r, v);
            }
        }
        best.1
    }

    /// Whether [`Problem::starts`] includes one start per proper subset of the UAVs.
    fn subsets_enumerated(&self) -> bool {
        self.m < usize::BITS as usize && (1usize << self.m) - 2 <= SUBSET_STARTS_MAX
    }

    /// MRT, MMSE-regularised and near-plain ZF; then regularised ZF for every proper subset of
    /// the UAVs where there are few, else (constrained) the first three blended half-way toward
    /// the sensing direction and each UAV served alone.
    fn starts(&self) -> Vec<Vec<C64>> {
        let m = self.m;
        let all = vec![true; m];
        let mut starts = vec![self.mrt()];
        starts.extend(self.rzf(m as f64, &all));
        starts.extend(self.rzf(1e-3 * m as f64, &all));
        if self.subsets_enumerated() {
            for mask in 1..(1usize << m) - 1 {
                let served: Vec<bool> = (0..m).map(|k| mask >> k & 1 == 1).collect();
                starts.extend(self.rzf(mask.count_ones() as f64, &served));
            }
        } else {
            if self.tau.is_some() {
                let mixes: Vec<Vec<C64>> = starts.iter().map(|s| self.half_way_to_sensing(s)).collect();
                starts.extend(mixes);
            }
            // Each UAV alone and each pair, as seeds for the search over whom to serve.
            for k in 0..m {
                starts.extend(self.rzf(1.0, &(0..m).map(|i| i == k).collect::<Vec<_>>()));
            }
            if m <= PAIR_SEEDS_UAVS_MAX {
                for k in 0..m {
                    for l in k + 1..m {
                        starts.extend(self.rzf(2.0, &(0..m).map(|i| i == k || i == l).collect::<Vec<_>>()));
                    }
                }
            }
        }
        starts
    }

    /// `v` with beam `off` zeroed and beam `on` switched on as MRT at an equal share of power.
    fn switched(&self, v: &[C64], off: Option<usize>, on: Option<usize>) -> Vec<C64> {
        let n = self.n;
        let mut out = v.to_vec();
        if let Some(i) = off {
            out[i * n..(i + 1) * n].iter_mut().for_each(|z| *z = C64::new(0.0, 0.0));
        }
        normalise(&mut out);
        if let Some(k) = on {
            let count = out.chunks_exact(n).filter(|b| norm2(b) > 1e-6).count() + 1;
            let share = (1.0 / count as f64).sqrt();
            let rest = (1.0 - share * share).sqrt();
            out.iter_mut().for_each(|z| *z *= rest);
            let hk = &self.h[k * n..(k + 1) * n];
            let norm = norm2(hk).sqrt().max(f64::MIN_POSITIVE);
            out[k * n..(k + 1) * n].iter_mut().zip(hk).for_each(|(b, h)| *b = h.conj() * (share / norm));
        }
        out
    }

    fn half_way_to_sensing(&self, v: &[C64]) -> Vec<C64> {
        let n = self.n;
        let mut out = v.to_vec();
        for beam in out.chunks_exact_mut(n) {
            let proj = self.u.iter().zip(beam.iter()).fold(C64::new(0.0, 0.0), |acc, (u, b)| acc + u.conj() * b);
            let phase = if proj.norm_sqr() > 0.0 { proj / proj.norm_sqr().sqrt() } else { C64::new(1.0, 0.0) };
            let power = norm2(beam).sqrt();
            beam.iter_mut().zip(&self.u).for_each(|(b, u)| *b = *b * 0.5 + u * phase * power * 0.5);
        }
        normalise(&mut out);
        out
    }
}

/// Scales unit-norm beams to full power, rounds to f32 and evaluates them with the core.
fn finish(geo: &Geometry, p_max_w: f64, gamma_min: f64, v: &[C64], snr_max: Option<f64>) -> Result<BeamSolution, String> {
    let amplitude = (p_max_w * POWER_FRACTION).sqrt();
    let beams: Vec<C32> = v.iter().map(|z| C32::new((z.re * amplitude) as f32, (z.im * amplitude) as f32)).collect();
    let report = state::evaluate(geo, &beams)?;
    let feasible = sensing_met(&report, gamma_min);
    Ok(BeamSolution { beams, report, feasible, sensing_snr_mean_max: snr_max })
}

/// The mean-SNR constraint, judged on the f32 evaluation exactly as `evaluate` averages.
fn sensing_met(report: &ChannelReport, gamma_min: f64) -> bool {
    let j = report.sensing_snr.len();
    j == 0 || (report.sensing_snr.iter().sum::<f32>() / j as f32) as f64 >= gamma_min
}

/// Optimises one slot's beams: max sum rate s.t. `Σ‖w_m‖² ≤ p_max_w` and mean sensing SNR
/// (linear) `≥ gamma_min`. Where no beams reach `gamma_min`, returns the ones closest to it.
pub fn optimise(geo: &Geometry, p_max_w: f64, gamma_min: f64) -> Result<BeamSolution, String> {
    let mut prob = Problem::new(geo, p_max_w, gamma_min);
    let snr_max = (!geo.targets_m.is_empty()).then_some(prob.snr_mean_max);
    let Some(tau) = prob.tau else {
        let best = best_of(&mut prob, None);
        return finish(geo, p_max_w, gamma_min, &best, snr_max);
    };
    if tau * (1.0 + SENSE_MARGINS[0]) >= 1.0 {
        // Out of reach, or within the margin of the maximum: only beams along the sensing
        // direction come that close.
        let v = prob.sensing_optimal();
        return finish(geo, p_max_w, gamma_min, &v, snr_max);
    }
    let mut best = best_of(&mut prob, Some(tau * (1.0 + SENSE_MARGINS[0])));
    let mut solution = finish(geo, p_max_w, gamma_min, &best, snr_max)?;
    for margin in &SENSE_MARGINS[1..] {
        if solution.feasible {
            break;
        }
        best = prob.repair(&best, (tau * (1.0 + margin)).min(1.0));
        solution = finish(geo, p_max_w, gamma_min, &best, snr_max)?;
    }
    Ok(solution)
}

/// The best feasible result over the deterministic starts (and their plain repairs), then,
/// where the subsets were not all started, the search over whom to serve.
fn best_of(prob: &mut Problem, target: Option<f64>) -> Vec<C64> {
    let mut best = (f64::NEG_INFINITY, prob.mrt());
    let consider = |prob: &mut Problem, best: &mut (f64, Vec<C64>), v: Vec<C64>| {
        let r = prob.rate(&v, None);
        if r > best.0 {
            *best = (r, v);
        }
    };
    for start in prob.starts() {
        let v = prob.run(&start, target);
        consider(prob, &mut best, v);
        if let Some(t) = target {
            let v = prob.repair(&start, t);
            consider(prob, &mut best, v);
        }
    }
    if !prob.subsets_enumerated() {
        best = serve_search(prob, target, best);
    }
    best.1
}

/// First-improvement local search over whom to serve: switch one UAV on, one off, or swap
/// one for another, re-optimise, keep any gain; stops after a pass without one.
fn serve_search(prob: &mut Problem, target: Option<f64>, mut best: (f64, Vec<C64>)) -> (f64, Vec<C64>) {
    let (m, n) = (prob.m, prob.n);
    for _pass in 0..2 * m {
        let served: Vec<bool> = best.1.chunks_exact(n).map(|b| norm2(b) > 1e-6).collect();
        let count = served.iter().filter(|s| **s).count();
        let on: Vec<usize> = (0..m).filter(|k| !served[*k]).collect();
        let off: Vec<usize> = (0..m).filter(|k| served[*k]).collect();
        let mut moves: Vec<(Option<usize>, Option<usize>)> = on.iter().map(|k| (None, Some(*k))).collect();
        if count > 1 {
            moves.extend(off.iter().map(|i| (Some(*i), None)));
        }
        moves.extend(off.iter().flat_map(|i| on.iter().map(move |k| (Some(*i), Some(*k)))));
        let mut improved = false;
        for (switch_off, switch_on) in moves {
            let start = prob.switched(&best.1, switch_off, switch_on);
            let v = prob.run(&start, target);
            let r = prob.rate(&v, None);
            if r > best.0 * (1.0 + 1e-6) + 1e-12 {
                best = (r, v);
                improved = true;
                break;
            }
        }
        if !improved {
            break;
        }
    }
    best
}

/// One run of the local method (constrained ascent + repair) from `start_beams` (`M × N`,
/// any scale): the building block of [`optimise`], public so that tests can multistart it.
pub fn refine(geo: &Geometry, p_max_w: f64, gamma_min: f64, start_beams: &[C64]) -> Result<BeamSolution, String> {
    let mut prob = Problem::new(geo, p_max_w, gamma_min);
    if start_beams.len() != prob.m * prob.n {
        return Err(format!("start has {} values, {} expected", start_beams.len(), prob.m * prob.n));
    }
    let snr_max = (!geo.targets_m.is_empty()).then_some(prob.snr_mean_max);
    let v = match prob.tau {
        None => prob.run(start_beams, None),
        Some(tau) if tau * (1.0 + SENSE_MARGINS[0]) >= 1.0 => prob.sensing_optimal(),
        Some(tau) => prob.run(start_beams, Some(tau * (1.0 + SENSE_MARGINS[0]))),
    };
    finish(geo, p_max_w, gamma_min, &v, snr_max)
}

/// Unit beam direction that maximises the mean sensing SNR (the top eigenvector of
/// `Σ_j h̄_j h_jᵀ`); zeros without targets. Used by the heuristic baseline.
pub fn sensing_direction(geo: &Geometry) -> Vec<C64> {
    sensing_eigen(geo).1
}

/// `sixdma beams`: JSON text in, optimised beams and their metrics out.
pub fn beams_command(text: &str) -> Result<BeamsReport, String> {
    let state = state::parse(text)?;
    let geo = state::geometry(&state)?;
    let p_max_w = state.p_max_w.ok_or("missing key `p_max_w` (total transmit power budget in W, required by `sixdma beams`)")?;
    if !(p_max_w > 0.0 && p_max_w.is_finite() && (p_max_w as f32) > 0.0 && (p_max_w as f32).is_finite()) {
        return Err(format!("p_max_w must be a positive, finite power in W within f32's range (got {p_max_w})"));
    }
    let gamma_min_db =
        state.gamma_min_db.ok_or("missing key `gamma_min_db` (minimum mean sensing SNR in dB, required by `sixdma beams`)")?;
    if !gamma_min_db.is_finite() {
        return Err(format!("gamma_min_db must be a finite number of dB (got {gamma_min_db})"));
    }
    let gamma_min = 10f64.powf(gamma_min_db / 10.0);
    let started = Instant::now();
    let solution = optimise(&geo, p_max_w, gamma_min)?;
    let solve_ms = started.elapsed().as_secs_f64() * 1e3;
    let n = geo.antennas();
    Ok(BeamsReport {
        metrics: solution.report,
        beamforming: solution.beams.chunks_exact(n).map(|beam| beam.iter().map(|z| [z.re, z.im]).collect()).collect(),
        feasible: solution.feasible,
        solve_ms,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn top_eigen_is_an_eigenpair() {
        let n = 3;
        let rows = [
            [C64::new(0.3, -0.2), C64::new(-1.0, 0.5), C64::new(0.1, 0.9)],
            [C64::new(0.7, 0.1), C64::new(0.2, -0.4), C64::new(-0.5, 0.3)],
        ];
        let mut a = vec![C64::new(0.0, 0.0); n * n];
        for row in &rows {
            for r in 0..n {
                for c in 0..n {
                    a[r * n + c] += row[r].conj() * row[c];
                }
            }
        }
        let (lambda, u) = top_eigen(&a, n);
        for r in 0..n {
            let au = dot(&a[r * n..(r + 1) * n], &u);
            assert!((au - u[r] * lambda).norm_sqr().sqrt() < 1e-12, "row {r}");
        }
        // Rayleigh quotient of any vector is at most λ_max.
        let trace: f64 = (0..n).map(|i| a[i * n + i].re).sum();
        assert!(lambda <= trace + 1e-12 && lambda >= trace / n as f64);
    }

    fn example_geometry() -> Geometry {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/state.json")).unwrap();
        state::geometry(&state::parse(&text).unwrap()).unwrap()
    }

    #[test]
    fn repair_stops_on_the_boundary() {
        let geo = example_geometry();
        let prob = Problem::new(&geo, 0.04, 1.0);
        let tau = prob.tau.unwrap();
        for target in [0.3, 0.9, 0.999] {
            let mrt = prob.mrt();
            assert!(prob.sense(&mrt, None) < target);
            let v = prob.repair(&mrt, target);
            let s = prob.sense(&v, None);
            assert!(s >= target && s <= target * (1.0 + 1e-9), "target {target}: s = {s}");
            assert!((norm2(&v) - 1.0).abs() < 1e-12);
        }
        // Already feasible: unchanged.
        let mut u_beams: Vec<C64> = (0..prob.m).flat_map(|_| prob.u.clone()).collect();
        normalise(&mut u_beams);
        assert_eq!(prob.repair(&u_beams, tau), u_beams);
    }

    #[test]
    fn gradients_match_finite_differences() {
        let geo = example_geometry();
        let mut prob = Problem::new(&geo, 1.0, 1.0);
        let mut v: Vec<C64> = (0..prob.m * prob.n).map(|i| C64::new((i as f64 * 0.7).sin(), (i as f64 * 1.3).cos())).collect();
        normalise(&mut v);
        let al = Some(Multiplier { mu: 0.7, rho: 50.0, target: 0.9 });
        let mut g = vec![C64::new(0.0, 0.0); v.len()];
        prob.objective(&v, al, Some(&mut g));
        let eps = 1e-6;
        for i in [0, 5, 11, 15] {
            for (dir, part) in [(C64::new(1.0, 0.0), g[i].re), (C64::new(0.0, 1.0), g[i].im)] {
                let (mut up, mut down) = (v.clone(), v.clone());
                up[i] += dir * eps;
                down[i] -= dir * eps;
                // d/dx of f along a real or imaginary part is 2·Re/Im of ∂f/∂v̄.
                let numeric = (prob.objective(&up, al, None) - prob.objective(&down, al, None)) / (2.0 * eps);
                assert!((numeric - 2.0 * part).abs() < 1e-5 * (1.0 + numeric.abs()), "v[{i}]: {numeric} vs {}", 2.0 * part);
            }
        }
    }

    #[test]
    fn solve_inverts() {
        let a = vec![C64::new(2.0, 0.0), C64::new(0.0, 1.0), C64::new(0.0, -1.0), C64::new(3.0, 0.0)];
        let b = vec![C64::new(1.0, 0.0), C64::new(0.0, 2.0)];
        let x = solve(a.clone(), 2, b.clone(), 1).unwrap();
        for r in 0..2 {
            let ax = a[r * 2] * x[0] + a[r * 2 + 1] * x[1];
            assert!((ax - b[r]).norm_sqr() < 1e-24);
        }
    }
}
