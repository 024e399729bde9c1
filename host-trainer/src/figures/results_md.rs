//! `RESULTS.md`: the reproduction's text, tables and claims, from the rendered rows.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use sixdma_core::blob::Scheme;

use super::outputs::DrawsOutput;
use super::plan::{EVAL_SEED, GridPoint, Job, Method, Pattern, PlanConfig};
use super::tables::{
    ConvergenceRow, ErrorCsvRow, FractionRow, Inputs, LatencyCsvRow, PAPER_TABLE_III_MS, SweepRow, TeacherRoundRow, ValueRow, ceiling_of,
    error_label, mean_std, smoothing_window, sweep_row,
};
use crate::learn::hdrl::scheme_name;
use crate::plots;
use crate::scenario::file::ScenarioFile;

fn pm(m: f64, s: f64) -> String {
    format!("{} ± {}", plots::fmt_num(m), plots::fmt_num(s))
}

/// A markdown table of one metric: rows = points, columns = policies.
fn table(rows: &[SweepRow], key: fn(&SweepRow) -> String, key_name: &str, val: fn(&SweepRow) -> (f64, Option<f64>)) -> String {
    let mut policies: Vec<String> = Vec::new();
    let mut keys: Vec<String> = Vec::new();
    for r in rows {
        if !policies.contains(&r.policy) {
            policies.push(r.policy.clone());
        }
        if !keys.contains(&key(r)) {
            keys.push(key(r));
        }
    }
    let mut s = format!("| {key_name} | {} |\n|---|{}\n", policies.join(" | "), "---|".repeat(policies.len()));
    for k in &keys {
        let cells: Vec<String> = policies
            .iter()
            .map(|p| {
                rows.iter()
                    .find(|r| &r.policy == p && &key(r) == k)
                    .map(|r| match val(r) {
                        (m, Some(sd)) => pm(m, sd),
                        (m, None) => plots::fmt_num(m),
                    })
                    .unwrap_or_default()
            })
            .collect();
        let _ = writeln!(s, "| {k} | {} |", cells.join(" | "));
    }
    s
}

/// "Proposed ≥ X at a of n points": measured, with losses and statistical ties named.
fn wins_and_losses(sweep: &str, rows: &[SweepRow], key: fn(&SweepRow) -> String) -> String {
    let mut s = String::new();
    let proposed: Vec<&SweepRow> = rows.iter().filter(|r| r.policy == "proposed").collect();
    let mut others: Vec<String> = Vec::new();
    for r in rows {
        if r.learned && r.policy != "proposed" && !others.contains(&r.policy) {
            others.push(r.policy.clone());
        }
    }
    for other in &others {
        let (mut wins, mut losses, mut ties) = (Vec::new(), Vec::new(), Vec::new());
        for p in &proposed {
            let Some(o) = rows.iter().find(|r| &r.policy == other && key(r) == key(p)) else { continue };
            // Two standard errors of the difference of the means: below that, a tie.
            let se = ((p.sum_rate_bps_hz_std.powi(2) / p.eval_episodes.max(1) as f64)
                + (o.sum_rate_bps_hz_std.powi(2) / o.eval_episodes.max(1) as f64))
                .sqrt();
            let d = p.sum_rate_bps_hz_mean - o.sum_rate_bps_hz_mean;
            if d.abs() <= 2.0 * se {
                ties.push(key(p));
            } else if d > 0.0 {
                wins.push(key(p));
            } else {
                losses.push(key(p));
            }
        }
        let n = wins.len() + losses.len() + ties.len();
        let list = |v: &[String]| if v.is_empty() { "none".to_string() } else { v.join(", ") };
        let _ = writeln!(
            s,
            "- {sweep}: proposed vs **{other}**: higher sum rate at {} of {n} points ({}), lower at {} ({}), within 2 standard errors at {} ({}).",
            wins.len(),
            list(&wins),
            losses.len(),
            list(&losses),
            ties.len(),
            list(&ties)
        );
    }
    // The paper's claimed order: proposed > TD3 > rotation-only, circular-only > FPA.
    let learned_order = proposed.iter().map(|p| {
        let at = |name: &str| rows.iter().find(|r| r.policy == name && key(r) == key(p)).map(|r| r.sum_rate_bps_hz_mean);
        let holds = match (at("proposed"), at("td3"), at("rotation-only"), at("circular-only"), at("fpa")) {
            (Some(a), Some(b), Some(c1), Some(c2), Some(d)) => Some(a > b && b > c1.max(c2) && c1.min(c2) > d),
            _ => None,
        };
        (key(p), holds)
    });
    s.push_str(&order_line(sweep, "the paper's order proposed > TD3 > rotation-only, circular-only > FPA (on the means)", learned_order));
    // The same order at the ceilings (td3 shares the proposed ceiling, so it drops out).
    let ceiling_order = proposed.iter().map(|p| {
        let at = |scheme: &str| ceiling_of(rows, p, scheme).map(|r| r.sum_rate_bps_hz_mean);
        let holds = match (at("proposed"), at("rotation-only"), at("circular-only"), at("fpa")) {
            (Some(a), Some(c1), Some(c2), Some(f)) => Some(a > c1.max(c2) && c1.min(c2) > f),
            _ => None,
        };
        (key(p), holds)
    });
    s.push_str(&order_line(sweep, "at the ceilings (the optimiser), proposed > rotation-only, circular-only > FPA", ceiling_order));
    s
}

/// "- SWEEP: CLAIM holds at h of n points; not at …" over (point, holds) pairs; a point
/// missing a value (None) is not counted.
fn order_line(sweep: &str, claim: &str, points: impl Iterator<Item = (String, Option<bool>)>) -> String {
    let (mut holds, mut fails) = (Vec::new(), Vec::new());
    for (point, h) in points {
        match h {
            Some(true) => holds.push(point),
            Some(false) => fails.push(point),
            None => {}
        }
    }
    format!(
        "- {sweep}: {claim} holds at {} of {} points{}.\n",
        holds.len(),
        holds.len() + fails.len(),
        if fails.is_empty() { String::new() } else { format!("; not at {}", fails.join(", ")) }
    )
}

fn img(name: &str) -> String {
    format!("![{name}]({name}.png)\n")
}

/// One controller across P_max (issue 22): the default point's blobs at every point, each
/// against that point's proposed ceiling, beside the point's own run.
fn one_controller_section(inp: &Inputs, frac: &[FractionRow], trained_at_mw: u32) -> String {
    let mut s = String::new();
    let weights = &inp.one_controller.weights;
    let trained = if Job::parse(weights).is_ok_and(|j| matches!(j, Job::Site { .. })) {
        "the site controller, what `cargo xtask train` trains: over the scenario's distribution of missions, targets and P_max, \
         on every number of UAVs"
            .to_string()
    } else {
        format!("trained at {trained_at_mw} mW only")
    };
    let _ = writeln!(
        s,
        "\n**One controller across P_max.** `proposed, one controller` is one set of blobs ({weights}, {trained}) \
         evaluated at every P_max on the scenario's own missions, beside each point's own run (`proposed`); fraction of each \
         point's proposed ceiling:\n"
    );
    let _ = writeln!(s, "| P_max (mW) | one controller | per-point run |\n|---|---|---|");
    let at = |policy: &str, p: u32| {
        frac.iter()
            .find(|f| f.sweep == "p_max" && f.policy == policy && f.p_max_mw == p)
            .map_or("—".to_string(), |f| format!("{:.3}", f.fraction_of_optimizer))
    };
    for e in &inp.one_controller.points {
        let p = e.point.p_max_mw;
        let _ = writeln!(s, "| {p} | {} | {} |", at(&format!("{}, one controller", e.scheme), p), at(&e.scheme, p));
    }
    s
}

/// The held-out draws of the base scenario's distribution (issue 22's histogram).
fn draws_section(out: &DrawsOutput) -> String {
    let d = &out.summary;
    let mut s = String::new();
    let _ = writeln!(s, "\n## Held-out draws of the scenario's distribution\n");
    let _ = writeln!(
        s,
        "{} ({}) on {} draws from seed {}, each against its own optimiser (`sixdma eval RUN --draws {} --draw-seed {}`): \
         mean {:.3}, worst {:.3} (draw {}), 10th percentile {:.3}; Γ_min met in {:.1} % of slots; {} hard violations, {} destination misses. \
         Data: `draws.csv`.\n",
        out.weights,
        d.numeric,
        d.draws,
        d.first_draw_seed,
        d.draws,
        d.first_draw_seed,
        d.mean_fraction_of_optimizer,
        d.worst_fraction_of_optimizer,
        d.worst_draw_seed,
        d.p10_fraction_of_optimizer,
        100.0 * d.sensing_met_fraction,
        d.hard_violations,
        d.destination_misses
    );
    s.push_str(&img("draws_fraction"));
    s
}

#[allow(clippy::too_many_arguments)]
pub(super) fn results_md(
    out: &Path,
    inp: &Inputs,
    conv: &[ConvergenceRow],
    rounds: &[TeacherRoundRow],
    p_rows: &[SweepRow],
    t_rows: &[SweepRow],
    pat_rows: &[SweepRow],
    frac: &[FractionRow],
    value: &[ValueRow],
    err_rows: &[ErrorCsvRow],
    lat: &[LatencyCsvRow],
) -> Result<String, String> {
    let cfg = &inp.plan.config;
    let e = cfg.episodes;
    let w = smoothing_window(e);
    let d = cfg.default_point()?;
    let base = ScenarioFile::parse(cfg.base_toml())?;
    let scenario_name = cfg.scenario.as_ref().map_or("scenarios/default.toml (the shipped default)".to_string(), |s| s.file.clone());
    let mut s = String::new();
    let mut command = String::from("cargo xtask figures");
    let default = if cfg.quick { PlanConfig::quick() } else { PlanConfig::full() };
    if cfg.quick {
        command.push_str(" --quick");
    }
    if let Some(b) = &cfg.scenario {
        let _ = write!(command, " --scenario {}", b.file);
    }
    if cfg.episodes != default.episodes {
        let _ = write!(command, " --episodes {}", cfg.episodes);
    }
    if let (Method::Teacher { rounds: a, .. }, Method::Teacher { rounds: b, .. }) = (cfg.teacher, default.teacher)
        && a != b
    {
        let _ = write!(command, " --teacher-rounds {a}");
    }
    if cfg.seeds != default.seeds {
        let _ = write!(command, " --seeds {}", cfg.seeds);
    }
    let join = |v: &[u32]| v.iter().map(u32::to_string).collect::<Vec<_>>().join(",");
    if cfg.p_max_grid_mw != default.p_max_grid_mw {
        let _ = write!(command, " --p-max-grid-mw {}", join(&cfg.p_max_grid_mw));
    }
    if cfg.t_r_grid_slots != default.t_r_grid_slots {
        let _ = write!(command, " --t-r-grid-slots {}", join(&cfg.t_r_grid_slots));
    }
    if out != Path::new("results") {
        let _ = write!(command, " --out {}", out.display());
    }
    let (rounds_n, per_round, steps) = match cfg.teacher {
        Method::Teacher { rounds, episodes, fit_steps } => (rounds, episodes, fit_steps),
        Method::Reward { .. } => (0, 0, 0),
    };
    let _ = writeln!(
        s,
        "# Section V reproduction: {scenario_name}{}\n",
        if cfg.quick { " (QUICK MODE: a pipeline check, not results)" } else { "" }
    );
    let _ = writeln!(s, "Generated by `sixdma figures render` from the job outputs; regenerate with `{command}`. Do not edit by hand.\n");
    let _ = writeln!(s, "| setting | value |\n|---|---|");
    let _ =
        writeln!(s, "| scenario | {scenario_name}; its own point: {} mW, T_r {}, {} elements |", d.p_max_mw, d.t_r_slots, d.pattern.tag());
    let _ = writeln!(
        s,
        "| learned schemes (solid lines) | this project's default method: a teacher phase of {rounds_n} DAgger rounds from the optimiser ({per_round} episodes each, {steps} fit steps), structured beam head, no reward episodes (`cargo xtask train` runs 28 rounds) |"
    );
    let _ = writeln!(
        s,
        "| the paper's method (`proposed, Algorithm 1`) | {e} episodes of learning from rewards (the paper: 1000), with this project's reward beam gradient and UAV shaping, at every P_max point and at the T_r sweep's own point |"
    );
    let _ = writeln!(s, "| training seeds at the scenario's own point | {} (sweeps use seed 0) |", cfg.seeds);
    let _ = writeln!(
        s,
        "| evaluation episodes per point | {} (seeds {EVAL_SEED}…{}; the paper: 20 executions) |",
        cfg.eval_episodes,
        EVAL_SEED + cfg.eval_episodes as u64 - 1
    );
    let _ = writeln!(s, "| P_max grid (T_r = {}) | {} mW |", d.t_r_slots, join(&cfg.p_max_grid_mw).replace(',', ", "));
    let _ = writeln!(s, "| T_r grid (P_max = {} mW) | {} slots |", d.p_max_mw, join(&cfg.t_r_grid_slots).replace(',', ", "));
    let _ = writeln!(s, "| jobs | {} (list: `jobs.txt`) |", inp.plan.jobs.len());
    let _ = writeln!(s, "| latency repeats | {} timed forward passes per agent and numeric mode |\n", cfg.latency_repeats);
    let _ = writeln!(
        s,
        "Every learned point is one trained run (training seed 0) evaluated through the core's controller (`run_slot` on the exported f32 blobs, as the firmware runs it). \
         Each scheme's **ceiling** is the optimiser baseline under that scheme's 6DMA freedom (td3 has the proposed scheme's freedom, so the proposed ceiling); \
         the heuristic acts with the proposed scheme's freedom. \
         Error bars: ±1 sample standard deviation over the {} evaluation episodes (spread of the episodes, not of training). \
         Sum-rate axes switch to log scale when values span more than 30×. The teacher chose its method on validation episodes (seeds 2 000 000 …), never on these.\n",
        cfg.eval_episodes
    );

    // The headline: each learned scheme against its own ceiling at the scenario's own point.
    let _ = writeln!(s, "## Each learned scheme against its own ceiling ({} mW, T_r {}, {})\n", d.p_max_mw, d.t_r_slots, d.pattern.tag());
    let _ = writeln!(
        s,
        "| scheme | learned sum rate (bit/s/Hz) | its ceiling | fraction of its ceiling | fraction of the proposed ceiling | slots meeting Γ_min | hard violations | misses |\n|---|---|---|---|---|---|---|---|"
    );
    for r in p_rows.iter().filter(|r| r.learned && r.p_max_mw == d.p_max_mw) {
        if let Some(f) = frac.iter().find(|f| f.sweep == "p_max" && f.p_max_mw == d.p_max_mw && f.policy == r.policy) {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {:.3} | {:.3} | {:.1} % | {} | {} |",
                r.policy,
                pm(r.sum_rate_bps_hz_mean, r.sum_rate_bps_hz_std),
                plots::fmt_num(f.ceiling_sum_rate_bps_hz_mean),
                f.fraction_of_own_ceiling,
                f.fraction_of_optimizer,
                100.0 * r.sensing_met_fraction,
                r.hard_violations,
                r.destination_misses
            );
        }
    }
    let seeds: Vec<String> = (0..cfg.seeds)
        .filter_map(|seed| inp.evals.get(&Job::Train { scheme: Scheme::Proposed, point: d, seed, method: cfg.teacher }.id()))
        .map(|ev| plots::fmt_num(sweep_row(ev).sum_rate_bps_hz_mean))
        .collect();
    let _ = writeln!(s, "\nThe proposed scheme over its {} training seeds: {} bit/s/Hz.\n", cfg.seeds, seeds.join(", "));

    s.push_str(&bound_section(cfg.base_toml(), cfg.eval_episodes, p_rows.iter().chain(t_rows).chain(pat_rows))?);

    let _ = writeln!(s, "## The 6DMA value at the optimiser\n");
    let _ = writeln!(
        s,
        "What the freedom is worth physically, independent of learning: each scheme's ceiling over the fixed array's, at every point (data: `sixdma_value.csv`).\n"
    );
    s.push_str(&img("sixdma_value_pmax"));
    let _ = writeln!(
        s,
        "\n| sweep | point | fpa ceiling (bit/s/Hz) | proposed / fpa | rotation-only / fpa | circular-only / fpa |\n|---|---|---|---|---|---|"
    );
    for v in value {
        let _ = writeln!(
            s,
            "| {} | {} mW, T_r {}, {} | {} | {:.3} | {:.3} | {:.3} |",
            v.sweep,
            v.p_max_mw,
            v.t_r_slots,
            v.pattern,
            plots::fmt_num(v.fpa_sum_rate_bps_hz_mean),
            v.proposed_over_fpa,
            v.rotation_only_over_fpa,
            v.circular_only_over_fpa
        );
    }

    let _ = writeln!(s, "\n## Figs. 5–7: convergence of the paper's method ({} mW, T_r {})\n", d.p_max_mw, d.t_r_slots);
    let _ = writeln!(
        s,
        "The proposed scheme learning from rewards (Algorithm 1). Smoothed with a {w}-episode trailing moving average; line: mean over the {} training seeds, band: their min–max. Data: `convergence.csv`.\n",
        cfg.seeds
    );
    s.push_str(&img("fig5_reward_beam"));
    s.push_str(&img("fig6_reward_sixdma"));
    s.push_str(&img("fig7_sum_rate_convergence"));
    let _ = writeln!(s, "\nLast {w} training episodes, mean over seeds, and the evaluation (through the core) of every seed's run:\n");
    let _ = writeln!(
        s,
        "| scheme | training sum rate (last {w}) | beam reward | 6DMA reward | evaluated sum rate per seed (bit/s/Hz) |\n|---|---|---|---|---|"
    );
    let name = scheme_name(Scheme::Proposed);
    let tail = |f: fn(&ConvergenceRow) -> f32| {
        let v: Vec<f64> = (0..cfg.seeds)
            .flat_map(|seed| {
                let rows: Vec<&ConvergenceRow> = conv.iter().filter(|r| r.scheme == name && r.seed == seed).collect();
                let skip = rows.len().saturating_sub(w);
                rows.into_iter().skip(skip).map(f).map(f64::from).collect::<Vec<_>>()
            })
            .collect();
        plots::fmt_num(mean_std(&v).0)
    };
    let evals: Vec<String> = (0..cfg.seeds)
        .filter_map(|seed| {
            inp.evals.get(&Job::Train { scheme: Scheme::Proposed, point: d, seed, method: Method::Reward { episodes: e } }.id())
        })
        .map(|ev| {
            let r = sweep_row(ev);
            pm(r.sum_rate_bps_hz_mean, r.sum_rate_bps_hz_std)
        })
        .collect();
    let _ = writeln!(
        s,
        "| {name}, Algorithm 1 | {} | {} | {} | {} |",
        tail(|r| r.sum_rate_bps_hz),
        tail(|r| r.reward_beam),
        tail(|r| r.reward_sixdma),
        evals.join("; ")
    );

    let _ = writeln!(s, "\n## The default method's convergence: teacher rounds\n");
    let _ = writeln!(
        s,
        "Validation sum rate over the optimiser's (validation seeds, not evaluation seeds) after each DAgger round; a round's fit is kept only when it improves validation, the last row is the polish. Data: `teacher_rounds.csv`.\n"
    );
    s.push_str(&img("teacher_rounds"));
    let _ = writeln!(s, "\n| run | best validation fraction | reached 0.9 at round | teacher phase (s) |\n|---|---|---|---|");
    let mut runs: Vec<(String, u64)> = Vec::new();
    for r in rounds {
        if !runs.contains(&(r.scheme.clone(), r.seed)) {
            runs.push((r.scheme.clone(), r.seed));
        }
    }
    for (scheme, seed) in &runs {
        let rs: Vec<&TeacherRoundRow> = rounds.iter().filter(|r| &r.scheme == scheme && r.seed == *seed).collect();
        let best = rs.iter().filter(|r| r.kept).map(|r| r.validation_fraction).fold(f32::NEG_INFINITY, f32::max);
        let reached = rs.iter().find(|r| r.validation_fraction >= 0.9).map_or("not reached".to_string(), |r| r.round.to_string());
        let secs: f32 = rs.iter().map(|r| r.seconds).sum();
        let _ = writeln!(s, "| {scheme}, seed {seed} | {best:.3} | {reached} | {secs:.0} |");
    }

    let _ = writeln!(s, "\n## Fig. 7 (trajectory): the first UAV, and all UAVs\n");
    let _ = writeln!(
        s,
        "The proposed scheme's default-method run (seed 0) through the core on evaluation seed {EVAL_SEED}, solid; the optimiser baseline on the same seed, dashed. Circles: start and end, triangles: destinations, the large dot: the 6DMA surface, crosses: the targets. Data: `trajectory.csv`.\n"
    );
    s.push_str(&img("fig7_trajectory_uav1"));
    s.push_str(&img("trajectory_all_uavs"));

    let _ = writeln!(s, "\n## Figs. 8, 9: sum rate and mean sensing SNR versus P_max (T_r = {})\n", d.t_r_slots);
    let mut feasibility = String::from(
        "| P_max (mW) | best mean sensing SNR at full power, rest pose | Γ_min feasible | comm-only MRT SNR at start |\n|---|---|---|---|\n",
    );
    let (mut feasible, mut infeasible) = (Vec::new(), Vec::new());
    for point in cfg.p_points()? {
        let p = point.p_max_mw;
        let r = crate::scenario::feasibility::check(&point.scenario(cfg.base_toml())?)?;
        if r.feasible {
            feasible.push(p.to_string())
        } else {
            infeasible.push(p.to_string())
        }
        let _ = writeln!(
            feasibility,
            "| {p} | {:+.2} dB | {} | {:+.2} dB |",
            r.mean_snr_db_max,
            if r.feasible { "yes" } else { "no" },
            r.mean_snr_db_comm_only_start
        );
    }
    let or_none = |v: &[String]| if v.is_empty() { "none".to_string() } else { format!("{} mW", v.join(", ")) };
    let _ = writeln!(
        s,
        "With this scenario's targets, Γ_min = {} dB can be met from the rest pose at {} and cannot at {} \
         (`sixdma scenario check` per point; a moving surface or closer UAVs can do better):\n",
        base.sensing.snr_db_min,
        or_none(&feasible),
        or_none(&infeasible)
    );
    s.push_str(&feasibility);
    s.push('\n');
    s.push_str(&img("fig8_sum_rate_vs_pmax"));
    s.push_str(&img("fig9_sensing_snr_vs_pmax"));
    let _ = writeln!(s, "\nSum rate (bit/s/Hz, mean ± std over evaluation episodes; data: `pmax_sweep.csv`):\n");
    s.push_str(&table(p_rows, |r| r.p_max_mw.to_string(), "P_max (mW)", |r| (r.sum_rate_bps_hz_mean, Some(r.sum_rate_bps_hz_std))));
    let _ = writeln!(s, "\nMean sensing SNR (dB):\n");
    s.push_str(&table(p_rows, |r| r.p_max_mw.to_string(), "P_max (mW)", |r| (r.sensing_snr_db_mean, Some(r.sensing_snr_db_std))));
    let _ = writeln!(s, "\nSlots meeting Γ_min (fraction):\n");
    s.push_str(&table(p_rows, |r| r.p_max_mw.to_string(), "P_max (mW)", |r| (r.sensing_met_fraction, None)));
    s.push_str(&one_controller_section(inp, frac, d.p_max_mw));
    if let Some((draws, _)) = &inp.draws {
        s.push_str(&draws_section(draws));
    }

    let _ = writeln!(s, "\n## Fig. 10: sum rate versus T_r (P_max = {} mW)\n", d.p_max_mw);
    s.push_str(&img("fig10_sum_rate_vs_tr"));
    let _ = writeln!(s, "\nSum rate (bit/s/Hz; data: `tr_sweep.csv`):\n");
    s.push_str(&table(t_rows, |r| r.t_r_slots.to_string(), "T_r (slots)", |r| (r.sum_rate_bps_hz_mean, Some(r.sum_rate_bps_hz_std))));

    let _ = writeln!(s, "\n## Table III: inference latency per agent\n");
    let _ = writeln!(
        s,
        "Ours: wall time of one actor forward pass of the core (`Controller::infer_*`, f32 and Q16.16 fixed point) on this CPU, timed call by call with `std::time::Instant` over {} calls on real observations; weights: {}. \
         Paper: RTX 5060 Ti desktop (PyTorch), avg 0.185–0.288 ms, P99 0.365–0.535 ms, max < 0.78 ms. Data: `latency.csv`. \
         Under `cargo xtask figures` the latency job runs alone, after every other job. \
         No sample is dropped: a call that the shared host preempts (milliseconds) stays in the mean and the max, \
         so the mean can exceed the P99; the median is the typical call.\n",
        cfg.latency_repeats, inp.latency.weights
    );
    let _ = writeln!(
        s,
        "| agent | ours f32 avg / median / P99 / max (ms) | ours fixed avg / median / P99 / max (ms) | paper avg / P99 / max (ms) |\n|---|---|---|---|"
    );
    for (agent, pa, pp, px) in PAPER_TABLE_III_MS {
        let ours = |numeric: &str| {
            lat.iter()
                .find(|r| r.agent == agent && r.numeric == numeric)
                .map(|r| {
                    let ms = |us: f64| us / 1e3;
                    format!(
                        "{:.4} / {:.4} / {:.4} / {:.4}",
                        ms(r.latency_us_avg),
                        ms(r.latency_us_median),
                        ms(r.latency_us_p99),
                        ms(r.latency_us_max)
                    )
                })
                .unwrap_or_else(|| "—".into())
        };
        let _ = writeln!(s, "| {agent} | {} | {} | {pa} / {pp} / {px} |", ours("f32"), ours("fixed"));
    }

    let _ = writeln!(s, "\n## Beyond the paper\n");
    let _ = writeln!(
        s,
        "Each learned scheme's sum rate as a fraction of **its own ceiling** (the optimiser under its scheme) at the same point; in brackets, of the proposed ceiling (data: `fraction_of_optimizer.csv`):\n"
    );
    let mut policies: Vec<String> = Vec::new();
    for f in frac {
        if !policies.contains(&f.policy) {
            policies.push(f.policy.clone());
        }
    }
    let _ = writeln!(s, "| sweep | point | {} |\n|---|---|{}", policies.join(" | "), "---|".repeat(policies.len()));
    let mut seen: Vec<(String, u32, u32, String)> = Vec::new();
    for f in frac {
        let key = (f.sweep.clone(), f.p_max_mw, f.t_r_slots, f.pattern.clone());
        if seen.contains(&key) {
            continue;
        }
        seen.push(key.clone());
        let cells: Vec<String> = policies
            .iter()
            .map(|p| {
                frac.iter()
                    .find(|g| (g.sweep.clone(), g.p_max_mw, g.t_r_slots, g.pattern.clone()) == key && &g.policy == p)
                    .map(|g| format!("{:.3} ({:.3})", g.fraction_of_own_ceiling, g.fraction_of_optimizer))
                    .unwrap_or_default()
            })
            .collect();
        let _ = writeln!(s, "| {} | {} mW, T_r {}, {} | {} |", f.sweep, f.p_max_mw, f.t_r_slots, f.pattern, cells.join(" | "));
    }
    let _ = writeln!(
        s,
        "\nElement patterns, rotation-only scheme (learned, and its ceiling) and the baselines, isotropic versus 3GPP (8 dBi, 65°, 30 dB) elements (data: `patterns.csv`):\n"
    );
    s.push_str(&img("patterns_rotation_only"));
    s.push('\n');
    s.push_str(&table(pat_rows, |r| r.pattern.clone(), "pattern", |r| (r.sum_rate_bps_hz_mean, Some(r.sum_rate_bps_hz_std))));

    let _ = writeln!(s, "\n## Imperfect information\n");
    let _ = writeln!(
        s,
        "The proposed scheme's default-method run, the heuristic and the optimiser decide on noisy CSI (complex Gaussian error of the given NMSE per channel row) and noisy UAV positions (the given σ per axis); the plant runs on the truth (`sixdma eval --csi-error-db X --position-error-m Y --error-seed {}`). Data: `imperfect_information.csv`.\n",
        inp.errors.error_seed
    );
    s.push_str(&img("imperfect_information_sum_rate"));
    s.push_str(&img("imperfect_information_gamma_met"));
    let _ = writeln!(
        s,
        "\n| error level | policy | sum rate (bit/s/Hz) | slots meeting Γ_min | hard violations | misses |\n|---|---|---|---|---|---|"
    );
    for r in err_rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.1} % | {} | {} |",
            error_label(r.csi_error_db, r.position_error_m),
            r.policy,
            plots::fmt_num(r.sum_rate_bps_hz_mean as f64),
            100.0 * r.sensing_met_fraction,
            r.hard_violations,
            r.destination_misses
        );
    }

    let _ = writeln!(s, "\n## Where the proposed scheme wins and loses (measured, sum rate)\n");
    let _ = writeln!(
        s,
        "Computed from the tables above: \"higher\"/\"lower\" needs the difference of the means to exceed two standard errors of that difference (std/√{} per side).\n",
        cfg.eval_episodes
    );
    s.push_str(&wins_and_losses("P_max sweep", p_rows, |r| format!("{} mW", r.p_max_mw)));
    s.push_str(&wins_and_losses("T_r sweep", t_rows, |r| format!("T_r {}", r.t_r_slots)));
    let violations: u32 = p_rows.iter().chain(t_rows).chain(pat_rows).map(|r| r.hard_violations).sum();
    let _ = writeln!(s, "- Hard-constraint violations over all evaluated episodes of all sweeps: {violations}.");
    Ok(s)
}

/// RESULTS.md's section on the ceilings against the certified upper bound (`sixdma bound`,
/// docs/bound.md), computed here on the evaluation seeds of every ceiling point (the bound
/// costs milliseconds an episode, so no job stores it).
fn bound_section<'a>(base_toml: &str, eval_episodes: u32, rows: impl Iterator<Item = &'a SweepRow>) -> Result<String, String> {
    let mut points: BTreeMap<(u32, u32, String), Vec<(String, f64)>> = BTreeMap::new();
    for r in rows.filter(|r| r.method == "baseline" && r.policy.starts_with("optimizer")) {
        let schemes = points.entry((r.p_max_mw, r.t_r_slots, r.pattern.clone())).or_default();
        if !schemes.iter().any(|(scheme, _)| *scheme == r.scheme) {
            schemes.push((r.scheme.clone(), r.sum_rate_bps_hz_mean));
        }
    }
    let mut s = String::from("## The ceilings against the upper bound\n\n");
    let _ = writeln!(
        s,
        "Each ceiling over the certified upper bound on the same {eval_episodes} evaluation episodes (`sixdma bound --scheme S --episodes {eval_episodes} --seed {EVAL_SEED}` at the point; the derivation and why it is loose: docs/bound.md). The bound relaxes interference, the sensing constraint and the pointing, so a ratio well below 1 is the bound's slack as much as the optimiser's.\n"
    );
    let order = ["proposed", "rotation-only", "circular-only", "fpa"];
    let _ = writeln!(
        s,
        "| point | proposed ceiling (bit/s/Hz) | its upper bound | ceiling / bound: {} |\n|---|---|---|---|---|---|---|",
        order.join(" | ")
    );
    for ((p_max_mw, t_r_slots, tag), schemes) in &points {
        let pattern = Pattern::parse(tag).ok_or_else(|| format!("sweep row with unknown pattern `{tag}`"))?;
        let scenario = GridPoint { p_max_mw: *p_max_mw, t_r_slots: *t_r_slots, pattern }.scenario(base_toml)?;
        let mut cells = Vec::new();
        let mut proposed = None;
        for name in order {
            let Some((_, ceiling)) = schemes.iter().find(|(scheme, _)| scheme == name) else {
                cells.push("–".to_string());
                continue;
            };
            let scheme = Scheme::parse(name).ok_or_else(|| format!("unknown scheme `{name}`"))?;
            let mut total = 0.0f64;
            for e in 0..eval_episodes.max(1) as u64 {
                total += crate::reference::bound::episode_bound(&scenario, scheme, EVAL_SEED + e)?.upper_bound_sum_rate_bps_hz as f64;
            }
            let bound = total / eval_episodes.max(1) as f64;
            if name == "proposed" {
                proposed = Some((*ceiling, bound));
            }
            cells.push(format!("{:.3}", ceiling / bound));
        }
        let (c, b) = proposed.map_or(("–".to_string(), "–".to_string()), |(c, b)| (plots::fmt_num(c), plots::fmt_num(b)));
        let _ = writeln!(s, "| {p_max_mw} mW, T_r {t_r_slots}, {tag} | {c} | {b} | {} |", cells.join(" | "));
    }
    s.push('\n');
    Ok(s)
}
