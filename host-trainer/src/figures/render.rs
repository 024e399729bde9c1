//! `sixdma figures render`: the jobs' outputs → CSVs, PNG/SVG figures and RESULTS.md.

use std::path::{Path, PathBuf};

use plotters::chart::SeriesLabelPosition;
use sixdma_core::blob::Scheme;
use sixdma_core::scenario::UAVS;

use super::manifest::{CSV_FILES, DRAWS_FILES};
use super::outputs::{ONE_CONTROLLER, TrajectoryOutput};
use super::plan::{ERROR_LEVELS, Job, Method, SCHEMES};
use super::results_md::results_md;
use super::tables::{
    ConvergenceRow, ErrorCsvRow, LatencyCsvRow, PAPER_TABLE_III_MS, SweepRow, TeacherRoundRow, ValueRow, error_label, error_rows,
    fractions, load, rows_at, smooth, smoothing_window, sweep_row, trajectory_rows, values, write_csv,
};
use crate::learn::hdrl::{scheme_name, write_atomic};
use crate::plots::{self, MarkerShape, Pt, Spread, XyPlot, color_of};
use crate::scenario::file::ScenarioFile;

/// A series' colour: each scheme's own (its ceiling too), the baselines' and the paper's line's.
fn series_color(r: &SweepRow) -> plotters::style::RGBColor {
    match r.method.as_str() {
        "reward" => color_of("algorithm-1"),
        "baseline" if r.policy == "optimizer" || r.policy.starts_with("optimizer,") => color_of(&r.scheme),
        "baseline" => color_of(&r.policy),
        ONE_CONTROLLER => color_of("one-controller"),
        _ => color_of(&r.scheme),
    }
}

fn convergence_series(rows: &[ConvergenceRow], seeds: u64, w: usize, metric: fn(&ConvergenceRow) -> f32) -> Vec<plots::Series> {
    let mut out = Vec::new();
    for scheme in SCHEMES {
        let name = scheme_name(scheme);
        let per_seed: Vec<Vec<f64>> = (0..seeds)
            .map(|s| smooth(&rows.iter().filter(|r| r.scheme == name && r.seed == s).map(|r| metric(r) as f64).collect::<Vec<_>>(), w))
            .filter(|v| !v.is_empty())
            .collect();
        let n = per_seed.iter().map(Vec::len).min().unwrap_or(0);
        if n == 0 {
            continue;
        }
        let points = (0..n)
            .map(|i| {
                let vals: Vec<f64> = per_seed.iter().map(|v| v[i]).collect();
                let mean = vals.iter().sum::<f64>() / vals.len() as f64;
                let lo = vals.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                Pt { x: (i + 1) as f64, y: mean, lo, hi }
            })
            .collect();
        out.push(plots::Series { name: name.into(), color: color_of(name), points, spread: Spread::Band, dashed: false });
    }
    out
}

fn sweep_series(rows: &[SweepRow], x: fn(&SweepRow) -> f64, y: fn(&SweepRow) -> (f64, f64)) -> Vec<plots::Series> {
    let mut names: Vec<String> = Vec::new();
    for r in rows {
        if !names.contains(&r.policy) {
            names.push(r.policy.clone());
        }
    }
    names
        .iter()
        .map(|name| {
            let points = rows
                .iter()
                .filter(|r| &r.policy == name)
                .map(|r| {
                    let (m, s) = y(r);
                    Pt { x: x(r), y: m, lo: m - s, hi: m + s }
                })
                .collect();
            let first = rows.iter().find(|r| &r.policy == name).expect("a name comes from a row");
            let legend = if first.learned {
                name.clone()
            } else if first.policy.starts_with("optimizer") {
                format!("{} ceiling (optimizer)", first.scheme)
            } else {
                format!("{name} (baseline)")
            };
            plots::Series { name: legend, color: series_color(first), points, spread: Spread::ErrorBars, dashed: !first.learned }
        })
        .collect()
}

/// Log scale when the values span more than a factor 30 (the optimiser beats the learned
/// schemes by orders of magnitude).
fn wants_log(rows: &[SweepRow]) -> bool {
    let pos: Vec<f64> = rows.iter().map(|r| r.sum_rate_bps_hz_mean).filter(|v| *v > 0.0).collect();
    let lo = pos.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = pos.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    pos.len() >= 2 && hi / lo > 30.0
}

fn d3(p: &[f32; 3]) -> [f64; 3] {
    [p[0] as f64, p[1] as f64, p[2] as f64]
}

const UAV_COLORS: [plotters::style::RGBColor; 4] = [
    plotters::style::RGBColor(214, 39, 40),
    plotters::style::RGBColor(31, 119, 180),
    plotters::style::RGBColor(44, 160, 44),
    plotters::style::RGBColor(148, 103, 189),
];

/// The trajectory figure: UAVs `uavs` of the learned flight (solid) and the optimiser's
/// (dashed), with start, destination, the surface and the targets marked.
fn trajectory_plot(t: &TrajectoryOutput, uavs: &[usize], title: &str) -> plots::TrajectoryPlot {
    let mut paths = Vec::new();
    let mut markers = Vec::new();
    for (k, f) in t.flights.iter().enumerate() {
        for &m in uavs {
            let color = UAV_COLORS[m % UAV_COLORS.len()];
            let points: Vec<[f64; 3]> = f.slots.iter().filter_map(|s| s.uav_m.get(m)).map(d3).collect();
            if k == 0 {
                if let Some(p) = points.first() {
                    markers.push(plots::Marker3 { label: format!("start {}", m + 1), color, at: *p, shape: MarkerShape::Circle });
                }
                if let Some(p) = points.last() {
                    markers.push(plots::Marker3 { label: format!("end {}", m + 1), color, at: *p, shape: MarkerShape::Circle });
                }
                if let Some(p) = t.uav_end_m.get(m) {
                    markers.push(plots::Marker3 {
                        label: format!("destination {}", m + 1),
                        color,
                        at: d3(p),
                        shape: MarkerShape::Triangle,
                    });
                }
            }
            let color = if k == 0 { color } else { plotters::style::RGBColor(color.0 / 2, color.1 / 2, color.2 / 2) };
            let policy = f.policy.split(' ').next().unwrap_or_default();
            paths.push(plots::Path3 { name: format!("UAV {} {policy}", m + 1), color, points, dashed: k > 0 });
        }
    }
    if let Some(s) = t.flights.first().and_then(|f| f.slots.first()) {
        markers.push(plots::Marker3 {
            label: "6DMA surface".into(),
            color: plotters::style::RGBColor(0, 0, 0),
            at: d3(&s.surface_center_m),
            shape: MarkerShape::Square,
        });
    }
    for (j, p) in t.targets_m.iter().enumerate() {
        markers.push(plots::Marker3 {
            label: format!("target {}", j + 1),
            color: plotters::style::RGBColor(255, 127, 14),
            at: d3(p),
            shape: MarkerShape::Cross,
        });
    }
    plots::TrajectoryPlot {
        title: title.into(),
        subtitle: format!(
            "evaluation seed {}; solid: learned (proposed, training seed 0), dashed: optimiser baseline; metres",
            t.eval_seed
        ),
        paths,
        markers,
    }
}

/// Reads every job's outputs in `out` and writes the CSVs, the figures and RESULTS.md there.
/// Returns the files written.
pub fn render(out: &Path) -> Result<Vec<PathBuf>, String> {
    let inp = load(out)?;
    let cfg = inp.plan.config.clone();
    let e = cfg.episodes;
    let d = cfg.default_point()?;
    let at_d = format!("P_max {} mW, T_r {}, {}", d.p_max_mw, d.t_r_slots, d.pattern.tag());
    let mut written = Vec::new();

    // Convergence (Figs. 5–7): the paper's method (the proposed scheme) at the scenario's own
    // point, every seed.
    let mut conv = Vec::new();
    for seed in 0..cfg.seeds {
        let scheme = Scheme::Proposed;
        let id = Job::Train { scheme, point: d, seed, method: Method::Reward { episodes: e } }.id();
        let rows = inp.metrics.get(&id).ok_or_else(|| format!("no metrics of job {id}"))?;
        for r in rows {
            conv.push(ConvergenceRow {
                scheme: scheme_name(scheme).into(),
                seed,
                episode: r.episode,
                reward_beam: r.reward_beam,
                reward_sixdma: r.reward_sixdma,
                reward_uav_mean: r.reward_uav_mean,
                sum_rate_bps_hz: r.sum_rate_bps_hz_mean,
                sensing_snr_db: r.sensing_snr_db_mean,
                hard_violations: r.hard_violations,
            });
        }
    }
    let csv_path = |name: &str| out.join(name);
    write_csv(&csv_path("convergence.csv"), &conv)?;
    let w = smoothing_window(e);
    let band = format!("{w}-episode moving average; line: mean over {} seeds, band: min–max", cfg.seeds);
    for (name, title, y_label, metric) in [
        (
            "fig5_reward_beam",
            "Fig. 5: beamforming agent reward (Algorithm 1)",
            "episode reward (beamforming agent)",
            (|r: &ConvergenceRow| r.reward_beam) as fn(&ConvergenceRow) -> f32,
        ),
        ("fig6_reward_sixdma", "Fig. 6: 6DMA agent reward (Algorithm 1)", "episode reward (6DMA agent)", |r: &ConvergenceRow| {
            r.reward_sixdma
        }),
        (
            "fig7_sum_rate_convergence",
            "Fig. 7: sum rate during training (Algorithm 1)",
            "mean sum rate (bit/s/Hz)",
            |r: &ConvergenceRow| r.sum_rate_bps_hz,
        ),
    ] {
        let plot = XyPlot {
            title: title.into(),
            subtitle: format!("proposed scheme, learning from rewards, at {at_d}; {band}"),
            legend: SeriesLabelPosition::LowerRight,
            x_label: "training episode".into(),
            y_label: y_label.into(),
            series: convergence_series(&conv, cfg.seeds, w, metric),
            hline: None,
            log_y: false,
            x_categories: None,
        };
        written.extend(plots::save_xy(out, name, &plot)?);
    }

    // The default method's convergence: validation fraction per DAgger round.
    let mut rounds = Vec::new();
    let mut round_series = Vec::new();
    let runs: Vec<(Scheme, u64)> = SCHEMES.iter().map(|&s| (s, 0)).chain((1..cfg.seeds).map(|seed| (Scheme::Proposed, seed))).collect();
    for (scheme, seed) in runs {
        let id = Job::Train { scheme, point: d, seed, method: cfg.teacher }.id();
        let rows = inp.rounds.get(&id).ok_or_else(|| format!("no teacher rounds of job {id}"))?;
        let mut points = Vec::new();
        for r in rows {
            rounds.push(TeacherRoundRow {
                scheme: scheme_name(scheme).into(),
                seed,
                round: r.round,
                rollout: r.rollout.clone(),
                validation_sum_rate_bps_hz: r.validation_sum_rate_bps_hz,
                validation_fraction: r.validation_fraction,
                kept: r.kept,
                seconds: r.seconds,
            });
            let y = r.validation_fraction as f64;
            points.push(Pt { x: r.round as f64, y, lo: y, hi: y });
        }
        let name = scheme_name(scheme);
        round_series.push(plots::Series {
            name: if seed == 0 { name.into() } else { format!("{name}, seed {seed}") },
            color: color_of(name),
            points,
            spread: Spread::ErrorBars,
            dashed: seed > 0,
        });
    }
    write_csv(&csv_path("teacher_rounds.csv"), &rounds)?;
    written.extend(plots::save_xy(
        out,
        "teacher_rounds",
        &XyPlot {
            title: "The default method's convergence: DAgger rounds from the optimiser".into(),
            subtitle: format!(
                "validation episodes (seeds 2000000…), fraction of the optimiser under the same scheme; at {at_d}; the last round is the polish"
            ),
            legend: SeriesLabelPosition::LowerRight,
            x_label: "teacher round".into(),
            y_label: "validation sum rate / optimiser's".into(),
            series: round_series,
            hline: Some((0.9, "0.9 (issue 12's target)".into())),
            log_y: false,
            x_categories: None,
        },
    )?);

    // Trajectory (Fig. 7's flight figure).
    let traj = &inp.trajectory;
    write_csv(&csv_path("trajectory.csv"), &trajectory_rows(traj))?;
    written.extend(plots::save_trajectory(
        out,
        "fig7_trajectory_uav1",
        &trajectory_plot(traj, &[0], "Fig. 7 (trajectory): the first UAV"),
    )?);
    written.extend(plots::save_trajectory(
        out,
        "trajectory_all_uavs",
        &trajectory_plot(traj, &(0..UAVS).collect::<Vec<_>>(), "Trajectories of all UAVs"),
    )?);

    // P_max sweep (Figs. 8, 9) and T_r sweep (Fig. 10), the paper's line and ceilings included.
    let mut p_rows = rows_at(&inp, &cfg.p_points()?, &SCHEMES)?;
    // Figs. 8–9's one-controller line: the default point's blobs at every P_max.
    p_rows.extend(inp.one_controller.points.iter().map(sweep_row));
    let t_rows = rows_at(&inp, &cfg.t_points()?, &SCHEMES)?;
    write_csv(&csv_path("pmax_sweep.csv"), &p_rows)?;
    write_csv(&csv_path("tr_sweep.csv"), &t_rows)?;
    let gamma_min_db = ScenarioFile::parse(cfg.base_toml())?.sensing.snr_db_min;
    let err = format!("error bars: ±1 std over {} evaluation episodes", cfg.eval_episodes);
    let dashed = "solid: learned (teacher), dashed: each scheme's ceiling (the optimiser under it) and the heuristic";
    let rate = |r: &SweepRow| (r.sum_rate_bps_hz_mean, r.sum_rate_bps_hz_std);
    let snr = |r: &SweepRow| (r.sensing_snr_db_mean, r.sensing_snr_db_std);
    let log_note = |rows: &[SweepRow]| if wants_log(rows) { " (log scale)" } else { "" };
    let sweep_plot = |title: String, legend, x_label: &str, rows: &[SweepRow], x: fn(&SweepRow) -> f64, sum_rate: bool| XyPlot {
        title,
        subtitle: format!("{err}; {dashed}"),
        legend,
        x_label: x_label.into(),
        y_label: if sum_rate { format!("mean sum rate (bit/s/Hz){}", log_note(rows)) } else { "mean sensing SNR (dB)".into() },
        series: sweep_series(rows, x, if sum_rate { rate } else { snr }),
        hline: if sum_rate { None } else { Some((gamma_min_db, format!("Γ_min = {gamma_min_db} dB"))) },
        log_y: sum_rate && wants_log(rows),
        x_categories: None,
    };
    let p_mw = |r: &SweepRow| r.p_max_mw as f64;
    for (name, title, legend, rows, x_label, x, sum_rate) in [
        (
            "fig8_sum_rate_vs_pmax",
            format!("Fig. 8: sum rate versus P_max (T_r = {})", d.t_r_slots),
            SeriesLabelPosition::MiddleRight,
            &p_rows,
            "P_max (mW)",
            p_mw as fn(&SweepRow) -> f64,
            true,
        ),
        (
            "fig9_sensing_snr_vs_pmax",
            format!("Fig. 9: mean sensing SNR versus P_max (T_r = {})", d.t_r_slots),
            SeriesLabelPosition::LowerRight,
            &p_rows,
            "P_max (mW)",
            p_mw,
            false,
        ),
        (
            "fig10_sum_rate_vs_tr",
            format!("Fig. 10: sum rate versus T_r (P_max = {} mW)", d.p_max_mw),
            SeriesLabelPosition::MiddleRight,
            &t_rows,
            "6DMA update period T_r (slots)",
            |r: &SweepRow| r.t_r_slots as f64,
            true,
        ),
    ] {
        written.extend(plots::save_xy(out, name, &sweep_plot(title, legend, x_label, rows, x, sum_rate))?);
    }

    // The 6DMA value at the optimiser over the P_max sweep.
    let mut value = values("p_max", &p_rows);
    value.extend(values("t_r", &t_rows));
    write_csv(&csv_path("sixdma_value.csv"), &value)?;
    let value_series = [
        ("proposed", (|v: &ValueRow| v.proposed_over_fpa) as fn(&ValueRow) -> f64),
        ("rotation-only", |v: &ValueRow| v.rotation_only_over_fpa),
        ("circular-only", |v: &ValueRow| v.circular_only_over_fpa),
    ]
    .into_iter()
    .map(|(name, f)| plots::Series {
        name: format!("{name} / fpa"),
        color: color_of(name),
        points: value.iter().filter(|v| v.sweep == "p_max").map(|v| Pt { x: v.p_max_mw as f64, y: f(v), lo: f(v), hi: f(v) }).collect(),
        spread: Spread::ErrorBars,
        dashed: true,
    })
    .collect();
    written.extend(plots::save_xy(
        out,
        "sixdma_value_pmax",
        &XyPlot {
            title: "The 6DMA value: each scheme's ceiling over the fixed array's".into(),
            subtitle: format!("the optimiser's mean sum rate under each scheme over fpa's, T_r = {}", d.t_r_slots),
            legend: SeriesLabelPosition::UpperRight,
            x_label: "P_max (mW)".into(),
            y_label: "sum rate ratio to fpa (optimiser)".into(),
            series: value_series,
            hline: Some((1.0, "no gain".into())),
            log_y: false,
            x_categories: None,
        },
    )?);

    // Element patterns for the rotation-only scheme (and the baselines) at the default point.
    let pattern_points = [d, cfg.pattern_point()?];
    let pat_rows = rows_at(&inp, &pattern_points, &[Scheme::RotationOnly])?;
    write_csv(&csv_path("patterns.csv"), &pat_rows)?;
    let categories: Vec<String> =
        ["rotation-only", "optimizer, rotation-only", "heuristic", "optimizer"].iter().map(|s| s.to_string()).collect();
    let pattern_series = pattern_points
        .iter()
        .enumerate()
        .map(|(k, point)| {
            let tag = point.pattern.tag();
            let points = categories
                .iter()
                .enumerate()
                .filter_map(|(i, c)| pat_rows.iter().find(|r| &r.policy == c && r.pattern == tag).map(|r| (i, r)))
                .map(|(i, r)| Pt {
                    x: i as f64 + if k == 0 { -0.08 } else { 0.08 },
                    y: r.sum_rate_bps_hz_mean,
                    lo: r.sum_rate_bps_hz_mean - r.sum_rate_bps_hz_std,
                    hi: r.sum_rate_bps_hz_mean + r.sum_rate_bps_hz_std,
                })
                .collect();
            plots::Series {
                name: if tag == "iso" { "isotropic elements".into() } else { "3GPP elements (8 dBi)".into() },
                color: color_of(tag),
                points,
                spread: Spread::ErrorBars,
                dashed: false,
            }
        })
        .collect();
    written.extend(plots::save_xy(
        out,
        "patterns_rotation_only",
        &XyPlot {
            title: "Element patterns: isotropic versus 3GPP".into(),
            subtitle: format!(
                "rotation-only scheme (learned, and its ceiling) and the baselines at P_max {} mW, T_r {}; {err}",
                d.p_max_mw, d.t_r_slots
            ),
            legend: SeriesLabelPosition::UpperLeft,
            x_label: "policy".into(),
            y_label: format!("mean sum rate (bit/s/Hz){}", log_note(&pat_rows)),
            series: pattern_series,
            hline: None,
            log_y: wants_log(&pat_rows),
            x_categories: Some(categories),
        },
    )?);

    // Imperfect information at the default point.
    let err_rows = error_rows(&inp.errors);
    write_csv(&csv_path("imperfect_information.csv"), &err_rows)?;
    let labels: Vec<String> = ERROR_LEVELS.iter().map(|&(c, p)| error_label(c, p)).collect();
    for (name, title, y_label, f) in [
        (
            "imperfect_information_sum_rate",
            "Imperfect information: sum rate",
            "mean sum rate (bit/s/Hz)",
            (|r: &ErrorCsvRow| r.sum_rate_bps_hz_mean as f64) as fn(&ErrorCsvRow) -> f64,
        ),
        (
            "imperfect_information_gamma_met",
            "Imperfect information: slots meeting Γ_min",
            "fraction of slots meeting Γ_min",
            |r: &ErrorCsvRow| r.sensing_met_fraction as f64,
        ),
    ] {
        let mut names: Vec<String> = Vec::new();
        for r in &err_rows {
            if !names.contains(&r.policy) {
                names.push(r.policy.clone());
            }
        }
        let series = names
            .iter()
            .map(|n| plots::Series {
                name: n.clone(),
                color: color_of(if n.starts_with("learned") { "proposed" } else { n }),
                points: err_rows.iter().filter(|r| &r.policy == n).map(|r| Pt { x: r.level as f64, y: f(r), lo: f(r), hi: f(r) }).collect(),
                spread: Spread::ErrorBars,
                dashed: !n.starts_with("learned"),
            })
            .collect();
        written.extend(plots::save_xy(
            out,
            name,
            &XyPlot {
                title: title.into(),
                subtitle: format!(
                    "the deciders see noisy CSI (NMSE) and positions (σ per axis), the plant the truth; {at_d}; {} episodes, noise seed {}",
                    cfg.eval_episodes, inp.errors.error_seed
                ),
                legend: SeriesLabelPosition::LowerLeft,
                x_label: "CSI NMSE, position error".into(),
                y_label: y_label.into(),
                series,
                hline: None,
                log_y: false,
                x_categories: Some(labels.clone()),
            },
        )?);
    }

    // Fraction of the optimiser's sum rate, and of each scheme's own ceiling.
    let mut frac = fractions("p_max", &p_rows);
    frac.extend(fractions("t_r", &t_rows));
    frac.extend(fractions("pattern", &pat_rows));
    write_csv(&csv_path("fraction_of_optimizer.csv"), &frac)?;

    // Table III.
    let lat: Vec<LatencyCsvRow> = inp
        .latency
        .rows
        .iter()
        .map(|r| {
            let paper = PAPER_TABLE_III_MS.iter().find(|p| p.0 == r.agent).copied().unwrap_or(("", f64::NAN, f64::NAN, f64::NAN));
            LatencyCsvRow {
                agent: r.agent.clone(),
                numeric: r.numeric.clone(),
                samples: r.samples,
                latency_us_avg: r.latency_us_avg,
                latency_us_median: r.latency_us_median,
                latency_us_p99: r.latency_us_p99,
                latency_us_max: r.latency_us_max,
                paper_latency_ms_avg: paper.1,
                paper_latency_ms_p99: paper.2,
                paper_latency_ms_max: paper.3,
                weights: inp.latency.weights.clone(),
            }
        })
        .collect();
    write_csv(&csv_path("latency.csv"), &lat)?;
    for name in CSV_FILES {
        written.push(out.join(name));
    }

    // The held-out draws' histogram and rows, from their job's folder.
    if let Some((_, dir)) = &inp.draws {
        for name in DRAWS_FILES {
            let (from, to) = (dir.join(name), out.join(name));
            std::fs::copy(&from, &to).map_err(|e| format!("cannot copy {} to {}: {e}", from.display(), to.display()))?;
            written.push(to);
        }
    }

    let md = results_md(out, &inp, &conv, &rounds, &p_rows, &t_rows, &pat_rows, &frac, &value, &err_rows, &lat)?;
    write_atomic(&out.join("RESULTS.md"), md.as_bytes())?;
    written.push(out.join("RESULTS.md"));
    Ok(written)
}
