//! `sixdma figures check`: every expected file exists and parses, and the ceilings are ordered
//! in freedom.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Serialize;
use serde::de::DeserializeOwned;

use super::manifest::{CSV_FILES, DRAWS_FILES, FIGURES, expected_files};
use super::plan::{Job, Plan};
use super::tables::{ConvergenceRow, ErrorCsvRow, FractionRow, LatencyCsvRow, SweepRow, TeacherRoundRow, TrajectoryRow, ValueRow};

/// The ceilings' order in freedom at every point of the sweeps: proposed ≥ rotation-only,
/// proposed ≥ circular-only, each of those ≥ fpa, exactly (the optimiser compares the plans
/// of every scheme with less freedom on the same seeds, so every episode, and hence every
/// mean, is ordered). One line per pair out of order.
fn ceiling_order_problems(out: &Path) -> Vec<String> {
    let mut ceilings: BTreeMap<(u32, u32, String), BTreeMap<String, f64>> = BTreeMap::new();
    for name in ["pmax_sweep.csv", "tr_sweep.csv", "patterns.csv"] {
        let Ok(mut rdr) = csv::Reader::from_path(out.join(name)) else { continue };
        for row in rdr.deserialize::<SweepRow>().flatten() {
            if row.method == "baseline" && row.policy.starts_with("optimizer") {
                ceilings
                    .entry((row.p_max_mw, row.t_r_slots, row.pattern.clone()))
                    .or_default()
                    .insert(row.scheme, row.sum_rate_bps_hz_mean);
            }
        }
    }
    let pairs = [("proposed", "rotation-only"), ("proposed", "circular-only"), ("rotation-only", "fpa"), ("circular-only", "fpa")];
    let mut problems = Vec::new();
    for ((p_max_mw, t_r_slots, pattern), by_scheme) in &ceilings {
        for (more, less) in pairs {
            if let (Some(a), Some(b)) = (by_scheme.get(more), by_scheme.get(less))
                && a < b
            {
                problems.push(format!("ceilings out of order at {p_max_mw} mW, T_r {t_r_slots}, {pattern}: {more} {a} < {less} {b}"));
            }
        }
    }
    problems
}

fn check_csv<T: DeserializeOwned + Serialize>(path: &Path) -> Result<usize, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let header = text.lines().next().unwrap_or_default().to_string();
    let mut rdr = csv::Reader::from_reader(text.as_bytes());
    let rows: Vec<T> = rdr.deserialize::<T>().collect::<Result<_, _>>().map_err(|e| format!("{}: does not parse: {e}", path.display()))?;
    let first = rows.first().ok_or_else(|| format!("{}: no data rows", path.display()))?;
    // The header must be exactly the row type's (names and order).
    let mut w = csv::Writer::from_writer(Vec::new());
    w.serialize(first).map_err(|e| e.to_string())?;
    let bytes = w.into_inner().map_err(|e| e.to_string())?;
    let expected = String::from_utf8_lossy(&bytes).lines().next().unwrap_or_default().to_string();
    if header != expected {
        return Err(format!("{}: header `{header}` is not the expected `{expected}`", path.display()));
    }
    Ok(rows.len())
}

/// Every expected file exists (images non-empty), every CSV parses with its header and has
/// a row. Returns a summary, or every problem found.
pub fn check(out: &Path) -> Result<String, String> {
    let mut problems = Vec::new();
    let mut rows_total = 0;
    let mut expected = expected_files();
    // A plan with held-out draws also renders their histogram and rows.
    if Plan::read(out).is_ok_and(|p| p.parsed().is_ok_and(|jobs| jobs.iter().any(|j| matches!(j, Job::Draws { .. })))) {
        expected.extend(DRAWS_FILES.iter().map(|f| f.to_string()));
    }
    for name in expected {
        let path = out.join(&name);
        match std::fs::metadata(&path) {
            Err(_) => problems.push(format!("{}: missing", path.display())),
            Ok(m) if m.len() == 0 => problems.push(format!("{}: empty", path.display())),
            Ok(_) => {}
        }
    }
    for name in CSV_FILES {
        let path = out.join(name);
        if !path.exists() {
            continue;
        }
        let n = match name {
            "convergence.csv" => check_csv::<ConvergenceRow>(&path),
            "pmax_sweep.csv" | "tr_sweep.csv" | "patterns.csv" => check_csv::<SweepRow>(&path),
            "latency.csv" => check_csv::<LatencyCsvRow>(&path),
            "trajectory.csv" => check_csv::<TrajectoryRow>(&path),
            "sixdma_value.csv" => check_csv::<ValueRow>(&path),
            "teacher_rounds.csv" => check_csv::<TeacherRoundRow>(&path),
            "imperfect_information.csv" => check_csv::<ErrorCsvRow>(&path),
            _ => check_csv::<FractionRow>(&path),
        };
        match n {
            Ok(n) => rows_total += n,
            Err(e) => problems.push(e),
        }
    }
    problems.extend(ceiling_order_problems(out));
    for f in FIGURES {
        let png = out.join(format!("{f}.png"));
        if let Ok(bytes) = std::fs::read(&png)
            && !bytes.starts_with(b"\x89PNG")
        {
            problems.push(format!("{}: not a PNG", png.display()));
        }
    }
    if problems.is_empty() {
        Ok(format!(
            "figures check: {} files present in {}, {} CSVs parse ({rows_total} rows)",
            expected_files().len(),
            out.display(),
            CSV_FILES.len()
        ))
    } else {
        Err(format!("figures check failed in {}:\n  {}", out.display(), problems.join("\n  ")))
    }
}
