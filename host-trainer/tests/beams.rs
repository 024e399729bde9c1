//! `sixdma beams` (issue 7): the binary end to end, and the optimiser against baselines and a
//! brute-force multistart computed here with independent f64 formulas.
mod common;
use common::run;
use std::process::Command;

use serde_json::{Value, json};
use sixdma_host::slot::beams::{self, BeamsReport, C64};
use sixdma_host::slot::state::{self, Geometry};

fn example() -> Value {
    common::example()
}

/// The example with the two keys `beams` needs.
fn example_beams(p_max_w: f64, gamma_min_db: f64) -> Value {
    let mut s = example();
    s["p_max_w"] = json!(p_max_w);
    s["gamma_min_db"] = json!(gamma_min_db);
    s
}

fn geometry_of(s: &Value) -> Geometry {
    state::geometry(&state::parse(&s.to_string()).unwrap()).unwrap()
}

fn db_to_lin(db: f64) -> f64 {
    10f64.powf(db / 10.0)
}

// ---- independent f64 reference of the model (no conjugate: amplitude = Σ_n h_n w_n) ----

struct Model {
    m: usize,
    n: usize,
    h_uav: Vec<C64>,
    h_target: Vec<C64>,
    noise_comm_w: f64,
    noise_sense_w: f64,
}

impl Model {
    fn new(geo: &Geometry) -> Model {
        let c = |z: &sixdma_core::C32| C64::new(z.re as f64, z.im as f64);
        Model {
            m: geo.uavs_m.len(),
            n: geo.antennas(),
            h_uav: geo.h_uav.iter().map(c).collect(),
            h_target: geo.h_target.iter().map(c).collect(),
            noise_comm_w: geo.radio.noise_comm_w as f64,
            noise_sense_w: geo.radio.noise_sense_w as f64,
        }
    }

    fn amp(h: &[C64], w: &[C64]) -> C64 {
        h.iter().zip(w).fold(C64::new(0.0, 0.0), |acc, (a, b)| acc + a * b)
    }

    fn sum_rate(&self, w: &[C64]) -> f64 {
        let n = self.n;
        (0..self.m)
            .map(|k| {
                let h = &self.h_uav[k * n..(k + 1) * n];
                let p: Vec<f64> = w.chunks_exact(n).map(|wi| Self::amp(h, wi).norm_sqr()).collect();
                let interference: f64 = p.iter().sum::<f64>() - p[k];
                (1.0 + p[k] / (interference + self.noise_comm_w)).log2()
            })
            .sum()
    }

    fn mean_snr(&self, w: &[C64]) -> f64 {
        let n = self.n;
        let j = self.h_target.len() / n;
        let total: f64 = self.h_target.chunks_exact(n).map(|h| w.chunks_exact(n).map(|wi| Self::amp(h, wi).norm_sqr()).sum::<f64>()).sum();
        total / (j as f64 * self.noise_sense_w)
    }

    /// `A x` for `A = Σ_j h̄_j h_jᵀ`, so that `|h_j·w|² = wᴴ (h̄_j h_jᵀ) w`.
    fn apply_a(&self, x: &[C64]) -> Vec<C64> {
        let n = self.n;
        let mut out = vec![C64::new(0.0, 0.0); n];
        for h in self.h_target.chunks_exact(n) {
            let a = Self::amp(h, x);
            out.iter_mut().zip(h).for_each(|(o, hz)| *o += hz.conj() * a);
        }
        out
    }

    /// Top eigenvector of `A` by power iteration, and the largest mean SNR at power `p_w`.
    fn sensing_optimum(&self, p_w: f64) -> (f64, Vec<C64>) {
        let n = self.n;
        let mut x: Vec<C64> = (0..n).map(|i| C64::new(1.0 + 0.1 * i as f64, 0.3 - 0.05 * i as f64)).collect();
        let mut lambda = 0.0;
        for _ in 0..5000 {
            let y = self.apply_a(&x);
            let norm = y.iter().map(|z| z.norm_sqr()).sum::<f64>().sqrt();
            lambda = norm / x.iter().map(|z| z.norm_sqr()).sum::<f64>().sqrt();
            x = y.iter().map(|z| z / norm).collect();
        }
        let j = self.h_target.len() / n;
        (p_w * lambda / (j as f64 * self.noise_sense_w), x)
    }

    /// Scales `w` to power `p_w`, then blends each beam toward the sensing-optimal direction
    /// (phase-aligned, its power kept) by the smallest weight on a 1e-4 grid that meets `gamma`.
    fn full_power_repaired(&self, w: &[C64], p_w: f64, gamma: f64) -> Option<Vec<C64>> {
        let n = self.n;
        let scale = |v: &[C64]| {
            let norm = v.iter().map(|z| z.norm_sqr()).sum::<f64>().sqrt();
            v.iter().map(|z| z * (p_w.sqrt() / norm)).collect::<Vec<_>>()
        };
        let w = scale(w);
        let (_, u) = self.sensing_optimum(p_w);
        let mut aligned = w.clone();
        for (beam, out) in w.chunks_exact(n).zip(aligned.chunks_exact_mut(n)) {
            let proj = u.iter().zip(beam).fold(C64::new(0.0, 0.0), |acc, (a, b)| acc + a.conj() * b);
            let phase = if proj.norm_sqr() > 0.0 { proj / proj.norm_sqr().sqrt() } else { C64::new(1.0, 0.0) };
            let power = beam.iter().map(|z| z.norm_sqr()).sum::<f64>().sqrt();
            out.iter_mut().zip(&u).for_each(|(o, uz)| *o = uz * phase * power);
        }
        (0..=10_000).map(|i| i as f64 * 1e-4).find_map(|t| {
            let v = scale(&w.iter().zip(&aligned).map(|(a, b)| a * (1.0 - t) + b * t).collect::<Vec<_>>());
            (self.mean_snr(&v) >= gamma).then_some(v)
        })
    }

    fn mrt(&self) -> Vec<C64> {
        self.h_uav.iter().map(|z| z.conj()).collect()
    }

    /// Zero forcing: `w_i = Σ_l h̄_l X[l][i]` with `X = K⁻¹`, `K[k][l] = h_k·h̄_l`, so that
    /// `h_k·w_i = δ_ki` (Gauss–Jordan).
    fn zf(&self) -> Option<Vec<C64>> {
        let (m, n) = (self.m, self.n);
        if m > n {
            return None;
        }
        // Gram matrix K[k][i] = h_k · conj(h_i); beams w_i = Σ_l conj(h_l) X[l][i] give h_k·w_i = (K X)[k][i] = δ.
        let mut k = vec![C64::new(0.0, 0.0); m * m];
        for a in 0..m {
            for b in 0..m {
                k[a * m + b] = Model::amp(
                    &self.h_uav[a * n..(a + 1) * n],
                    &self.h_uav[b * n..(b + 1) * n].iter().map(|z| z.conj()).collect::<Vec<_>>(),
                );
            }
        }
        let mut x = vec![C64::new(0.0, 0.0); m * m];
        (0..m).for_each(|i| x[i * m + i] = C64::new(1.0, 0.0));
        for col in 0..m {
            let piv = (col..m).max_by(|p, q| k[p * m + col].norm_sqr().total_cmp(&k[q * m + col].norm_sqr()))?;
            for c in 0..m {
                k.swap(col * m + c, piv * m + c);
                x.swap(col * m + c, piv * m + c);
            }
            let d = k[col * m + col];
            if d.norm_sqr() < 1e-300 {
                return None;
            }
            for c in 0..m {
                k[col * m + c] /= d;
                x[col * m + c] /= d;
            }
            for r in 0..m {
                if r != col {
                    let f = k[r * m + col];
                    for c in 0..m {
                        let (kc, xc) = (k[col * m + c], x[col * m + c]);
                        k[r * m + c] -= f * kc;
                        x[r * m + c] -= f * xc;
                    }
                }
            }
        }
        let mut w = vec![C64::new(0.0, 0.0); m * n];
        for i in 0..m {
            for l in 0..m {
                for e in 0..n {
                    w[i * n + e] += self.h_uav[l * n + e].conj() * x[l * m + i];
                }
            }
        }
        Some(w)
    }
}

fn report_of(out: &str) -> BeamsReport {
    serde_json::from_str(out).unwrap()
}

fn beams_f64(r: &BeamsReport) -> Vec<C64> {
    r.beamforming.iter().flatten().map(|z| C64::new(z[0] as f64, z[1] as f64)).collect()
}

fn mean_snr_of(r: &BeamsReport) -> f64 {
    r.metrics.sensing_snr.iter().map(|s| *s as f64).sum::<f64>() / r.metrics.sensing_snr.len() as f64
}

#[test]
fn example_is_feasible_and_round_trips_through_channel() {
    let (p_max_w, gamma_db) = (0.04, 1.0);
    let s = example_beams(p_max_w, gamma_db);
    let (code, out, err) = run("beams", &s.to_string());
    assert_eq!(code, 0, "{err}");
    let raw: Value = serde_json::from_str(&out).unwrap();
    for key in
        ["sum_rate_bps_hz", "sensing_snr", "sensing_snr_mean_db", "tx_power_w", "half_space_ok", "beamforming", "feasible", "solve_ms"]
    {
        assert!(raw.get(key).is_some(), "missing output key {key}");
    }
    let r = report_of(&out);
    assert!(r.feasible);
    assert!(mean_snr_of(&r) >= db_to_lin(gamma_db), "mean SNR {} below Γ_min", mean_snr_of(&r));
    assert!(r.metrics.sensing_snr_mean_db.unwrap() as f64 >= gamma_db);
    assert!(r.metrics.tx_power_w as f64 <= p_max_w && r.metrics.tx_power_w as f64 > 0.999 * p_max_w);
    assert_eq!(r.beamforming.len(), 4);
    assert!(r.beamforming.iter().all(|b| b.len() == 4));
    assert!(r.solve_ms >= 0.0);

    // The printed beams, fed back into `sixdma channel`, reproduce the metrics exactly.
    let mut back = s.clone();
    back["beamforming"] = raw["beamforming"].clone();
    let (code, out, err) = run("channel", &back.to_string());
    assert_eq!(code, 0, "{err}");
    let ch: Value = serde_json::from_str(&out).unwrap();
    for key in ["sum_rate_bps_hz", "sensing_snr", "sensing_snr_mean_db", "sinr", "tx_power_w"] {
        assert_eq!(ch[key], raw[key], "{key} differs between beams and channel");
    }

    // The rate-only optimum sits near −0.3 dB, so the constraint binds: no slack is wasted.
    assert!(r.metrics.sensing_snr_mean_db.unwrap() as f64 <= gamma_db + 0.01);

    // The input's own beams are ignored, and the answer is deterministic: the same beams from
    // a file without `beamforming`.
    let mut without = s.clone();
    without.as_object_mut().unwrap().remove("beamforming");
    let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("beams_example.json");
    std::fs::write(&path, without.to_string()).unwrap();
    let out2 = Command::new(env!("CARGO_BIN_EXE_sixdma")).args(["beams", "--input"]).arg(&path).output().unwrap();
    assert!(out2.status.success(), "{}", String::from_utf8_lossy(&out2.stderr));
    assert_eq!(report_of(&String::from_utf8_lossy(&out2.stdout)).beamforming, r.beamforming);
}

/// Deterministic xorshift64*, uniform in [0, 1).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

/// A random scenario around the example's surface: UAVs 20–90 m out, targets 8–30 m.
fn random_state(rng: &mut Rng, p_max_w: f64) -> Value {
    random_state_sized(rng, p_max_w, 4, 3)
}

fn random_state_sized(rng: &mut Rng, p_max_w: f64, uav_count: usize, target_count: usize) -> Value {
    let mut s = example();
    let centre = [0.0, 0.0, 200.0];
    let point = |rng: &mut Rng, d_lo: f64, d_hi: f64| {
        // A direction in the front half-space (z > 0.2 keeps it clearly in front).
        let (x, y, z) = loop {
            let (x, y, z) = (rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), rng.range(0.2, 1.0));
            let r = (x * x + y * y + z * z).sqrt();
            if r <= 1.0 {
                break (x / r, y / r, z / r);
            }
        };
        let d = rng.range(d_lo, d_hi);
        json!([centre[0] + d * x, centre[1] + d * y, centre[2] + d * z])
    };
    let uavs: Vec<Value> = (0..uav_count).map(|_| point(rng, 20.0, 90.0)).collect();
    let targets: Vec<Value> = (0..target_count).map(|_| point(rng, 8.0, 30.0)).collect();
    s["uavs"] = json!(uavs);
    s["targets"] = json!(targets);
    s["p_max_w"] = json!(p_max_w);
    s.as_object_mut().unwrap().remove("beamforming");
    s
}

#[test]
fn beats_baselines_and_brute_force_multistart() {
    let mut rng = Rng(0x5eed_6d4a_15c0_ffee);
    let mut checked = 0;
    // (power, Γ_min relative to the best reachable mean SNR, dB): high power puts several UAVs
    // in play; a Γ_min just below the maximum makes the constraint bind hard.
    let cases = [(0.04, -3.0), (1.0, -0.5), (1.0, -3.0), (10.0, -1.0), (10.0, -6.0)];
    for (case, &(p_max_w, below_max_db)) in cases.iter().enumerate() {
        let mut s = random_state(&mut rng, p_max_w);
        let geo = geometry_of(&s);
        let model = Model::new(&geo);
        let (snr_max, _) = model.sensing_optimum(p_max_w);
        let gamma_db = 10.0 * snr_max.log10() + below_max_db;
        s["gamma_min_db"] = json!(gamma_db);
        let gamma = db_to_lin(gamma_db);

        let r = beams::beams_command(&s.to_string()).unwrap();
        assert!(r.feasible, "case {case}: feasible state reported infeasible");
        assert!(mean_snr_of(&r) >= gamma && r.metrics.tx_power_w as f64 <= p_max_w, "case {case}");
        let rate = r.metrics.sum_rate_bps_hz as f64;
        // The test's own f64 evaluation of the printed beams agrees with the core's.
        assert!((model.sum_rate(&beams_f64(&r)) - rate).abs() <= 1e-4 * rate.max(1.0), "case {case}");

        let baselines: Vec<f64> = [Some(model.mrt()), model.zf()]
            .into_iter()
            .flatten()
            .filter_map(|w| model.full_power_repaired(&w, p_max_w, gamma))
            .map(|w| model.sum_rate(&w))
            .collect();
        let best_baseline = baselines.iter().cloned().fold(0.0, f64::max);

        let (m, n) = (geo.uavs_m.len(), geo.antennas());
        let mut best_multistart = 0.0f64;
        for _ in 0..50 {
            let start: Vec<C64> = (0..m * n).map(|_| C64::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0))).collect();
            let sol = beams::refine(&geo, p_max_w, gamma, &start).unwrap();
            if sol.feasible {
                best_multistart = best_multistart.max(sol.report.sum_rate_bps_hz as f64);
            }
        }
        println!(
            "case {case}: P = {p_max_w} W, Γ = {gamma_db:.2} dB: rate {rate:.5}, baselines {baselines:?}, multistart {best_multistart:.5}, {:.2} ms",
            r.solve_ms
        );
        assert!(rate >= best_baseline * (1.0 - 1e-4), "case {case}: {rate} below baseline {best_baseline}");
        assert!(rate >= 0.97 * best_multistart, "case {case}: {rate} below 0.97 × multistart {best_multistart}");
        checked += 1;
    }
    assert_eq!(checked, cases.len());
}

#[test]
fn infeasible_state_gets_the_closest_beams() {
    let mut s = example_beams(0.04, 1.0);
    // 70–80 m away: the best mean SNR is about −6 dB (NOTES §2).
    s["targets"] = json!([[40.0, 50.0, 250.0], [-45.0, 40.0, 255.0], [30.0, -60.0, 240.0]]);
    let geo = geometry_of(&s);
    let (snr_max, _) = Model::new(&geo).sensing_optimum(0.04);
    assert!(snr_max < db_to_lin(1.0), "scenario meant to be infeasible");
    let (code, out, err) = run("beams", &s.to_string());
    assert_eq!(code, 0, "{err}");
    let r = report_of(&out);
    assert!(!r.feasible);
    let mean = mean_snr_of(&r);
    assert!((10.0 * (mean / snr_max).log10()).abs() < 1e-3, "mean SNR {mean} vs analytic max {snr_max}");
    assert!(r.metrics.tx_power_w as f64 <= 0.04);
}

#[test]
fn without_targets_only_the_rate_counts() {
    let mut s = example_beams(0.04, 1.0);
    s["targets"] = json!([]);
    let r = beams::beams_command(&s.to_string()).unwrap();
    assert!(r.feasible && r.metrics.sensing_snr_mean_db.is_none());
    assert!(r.metrics.sum_rate_bps_hz > 0.0);
}

#[test]
fn malformed_inputs_exit_2_naming_the_key() {
    let cases: Vec<(Value, &str)> = {
        let mut missing_p = example_beams(0.04, 1.0);
        missing_p.as_object_mut().unwrap().remove("p_max_w");
        let mut missing_gamma = example_beams(0.04, 1.0);
        missing_gamma.as_object_mut().unwrap().remove("gamma_min_db");
        vec![
            (missing_p, "p_max_w"),
            (example_beams(0.0, 1.0), "p_max_w"),
            (example_beams(-0.04, 1.0), "p_max_w"),
            (example_beams(1e300, 1.0), "p_max_w"),
            (missing_gamma, "gamma_min_db"),
        ]
    };
    for (s, key) in cases {
        let (code, out, err) = run("beams", &s.to_string());
        assert_eq!(code, 2, "{s}: {out}");
        assert!(err.contains(key), "message {err:?} should name {key}");
        assert!(out.is_empty());
    }
    let mut bad = example_beams(0.04, 1.0);
    bad["p_max_w"] = json!("lots");
    let (code, _, err) = run("beams", &bad.to_string());
    assert_eq!(code, 2);
    assert!(err.contains("p_max_w"), "{err}");
}

/// Median wall time of the solve for M = 4, N = 4, J = 3 (the example). Run with
/// `cargo test -p sixdma-host --release --test beams -- --ignored --nocapture`.
#[test]
#[ignore]
fn solve_time_median() {
    let text = example_beams(0.04, 1.0).to_string();
    let mut ms: Vec<f64> = (0..200).map(|_| beams::beams_command(&text).unwrap().solve_ms).collect();
    ms.sort_by(f64::total_cmp);
    println!("solve_ms over 200 runs: median {:.3}, min {:.3}, max {:.3}", ms[100], ms[0], ms[199]);
}

/// Survey for tuning: worst ratio to a 100-start multistart over many random scenarios, and
/// solve times. `cargo test -p sixdma-host --release --test beams -- --ignored --nocapture survey`.
#[test]
#[ignore]
fn survey_against_multistart() {
    let mut rng = Rng(0x0123_4567_89ab_cdef);
    let mut worst = (f64::INFINITY, 0);
    let mut times = Vec::new();
    let uav_count: usize = std::env::var("SURVEY_UAVS").ok().and_then(|v| v.parse().ok()).unwrap_or(4);
    let target_count: usize = std::env::var("SURVEY_TARGETS").ok().and_then(|v| v.parse().ok()).unwrap_or(3);
    for case in 0..40 {
        let p_max_w = [0.04, 0.3, 1.0, 10.0][case % 4];
        let mut s = random_state_sized(&mut rng, p_max_w, uav_count, target_count);
        let geo = geometry_of(&s);
        let (snr_max, _) = Model::new(&geo).sensing_optimum(p_max_w);
        let gamma_db = 10.0 * snr_max.log10() - [0.2, 1.0, 3.0, 10.0, 30.0][case % 5];
        s["gamma_min_db"] = json!(gamma_db);
        let gamma = db_to_lin(gamma_db);
        let r = beams::beams_command(&s.to_string()).unwrap();
        times.push(r.solve_ms);
        let mut best = 0.0f64;
        let mut best_rates = vec![];
        for _ in 0..100 {
            let start: Vec<C64> = (0..uav_count * 4).map(|_| C64::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0))).collect();
            let sol = beams::refine(&geo, p_max_w, gamma, &start).unwrap();
            if sol.feasible && sol.report.sum_rate_bps_hz as f64 > best {
                best = sol.report.sum_rate_bps_hz as f64;
                best_rates = sol.report.rate_bps_hz.clone();
            }
        }
        let ratio = r.metrics.sum_rate_bps_hz as f64 / best;
        println!(
            "case {case}: P {p_max_w} Γ {gamma_db:.2} dB rate {:.5} multistart {best:.5} ratio {ratio:.4} {:.2} ms feasible {}",
            r.metrics.sum_rate_bps_hz, r.solve_ms, r.feasible
        );
        if std::env::var("SURVEY_RATES").is_ok() {
            println!("  ours {:?}\n  best {:?}", r.metrics.rate_bps_hz, best_rates);
        }
        if ratio < worst.0 {
            worst = (ratio, case);
        }
    }
    times.sort_by(f64::total_cmp);
    println!(
        "worst ratio {:.4} (case {}), solve_ms median {:.3} max {:.3}",
        worst.0,
        worst.1,
        times[times.len() / 2],
        times[times.len() - 1]
    );
}
