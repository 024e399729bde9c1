//! `sixdma standing RUN`: where the shipped controller stands, as the README publishes it.
//!
//! Every figure of the README's "Where it stands" table is one `sixdma eval RUN … --json`
//! command (the same binary, as a child process, so each row is the command a reader can
//! type). The answers go to `DIR/standing.json`; the tables in `DIR/STANDING.md` and between
//! the README's markers are rendered from that file alone, and a test holds the README's
//! block to it, so no figure is copied by hand (issue 44, item 2).

use std::path::Path;

use serde::{Deserialize, Serialize};

/// The README's markers around the generated table.
pub const README_BEGIN: &str = "<!-- standing: written by `sixdma standing`, from results/standing/standing.json; do not edit -->";
pub const README_END: &str = "<!-- /standing -->";

/// What one `sixdma eval` answers, reduced to what the tables show.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Figure {
    /// Seeded episodes: learned mean sum rate over the optimiser's.
    Episodes { fraction: f64 },
    /// Held-out draws: the mean, worst and 10th percentile of learned / optimiser per draw.
    Draws { mean: f64, worst: f64, p10: f64, sensing_met: f64 },
}

impl Figure {
    /// The values a target reads: the fraction, or the mean and the worst.
    fn values(&self) -> Vec<f64> {
        match *self {
            Figure::Episodes { fraction } => vec![fraction],
            Figure::Draws { mean, worst, .. } => vec![mean, worst],
        }
    }
}

/// One command and its answer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// Arguments after `sixdma eval RUN`.
    pub args: Vec<String>,
    pub figure: Figure,
    /// The learned controller's hard violations and missed destinations.
    pub hard_violations: u64,
    pub destination_misses: u64,
}

/// A target on some of a row's values (their index in the row's values, cell by cell).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Target {
    pub at_least: f64,
    pub values: Vec<usize>,
}

/// One line of the table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub label: String,
    /// How the cells' values are joined (`" / "` or `", "`), and a `"; "` before cell `i` when
    /// `i` is in `break_before` (two groups in one row).
    pub join: String,
    pub break_before: Vec<usize>,
    pub cells: Vec<Cell>,
    pub targets: Vec<Target>,
    /// In the README's table (else only in STANDING.md).
    pub readme: bool,
}

/// `DIR/standing.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Standing {
    /// The run evaluated, as given.
    pub run: String,
    /// CRC-32 of each blob of the run's `weights/` (file name, CRC), sorted by name.
    pub blobs: Vec<(String, u32)>,
    pub rows: Vec<Row>,
}

/// A row to measure: its label, cells (eval arguments), join, targets.
struct Spec {
    label: &'static str,
    cells: Vec<Vec<String>>,
    join: &'static str,
    break_before: Vec<usize>,
    targets: Vec<Target>,
    readme: bool,
}

fn args(a: &[&str]) -> Vec<String> {
    a.iter().map(|s| s.to_string()).collect()
}

fn target(at_least: f64, values: impl IntoIterator<Item = usize>) -> Target {
    Target { at_least, values: values.into_iter().collect() }
}

/// The P_max points of Fig. 8, in mW.
pub const PMAX_POINTS_MW: [u32; 5] = [10, 20, 30, 40, 50];

/// The nominal scenario at P_max `p_mw`: `scenarios/default.toml` with its `tx_power_mw_max`
/// line set (the `[distribution]` stays; without `--draws` only the nominal instance plays).
pub fn nominal_at(default_toml: &str, p_mw: u32) -> Result<String, String> {
    let mut done = false;
    let lines: Vec<String> = default_toml
        .lines()
        .map(|l| {
            if !done && l.starts_with("tx_power_mw_max = ") {
                done = true;
                format!("tx_power_mw_max = {p_mw}.0  # P_max (sixdma standing: Fig. 8's point)")
            } else {
                l.to_string()
            }
        })
        .collect();
    if !done {
        return Err("scenarios/default.toml has no `tx_power_mw_max = ` line".into());
    }
    Ok(lines.join("\n") + "\n")
}

fn specs(scenarios: &Path) -> Vec<Spec> {
    let at = |p: u32| scenarios.join(format!("nominal_{p}mw.toml")).to_string_lossy().into_owned();
    let robustness = ["jitter30", "missions-rotated", "targets-moved", "pmax50"];
    vec![
        Spec {
            label: "100 held-out draws of the site's missions, targets and P_max (`--draws 100`): mean, worst",
            cells: vec![args(&["--draws", "100", "--draw-seed", "7000000"])],
            join: ", ",
            break_before: vec![],
            targets: vec![target(0.92, [0]), target(0.75, [1])],
            readme: true,
        },
        Spec {
            label: "100 validation draws (`--draws 100 --draw-seed 2000000`, where methods are chosen): mean, worst",
            cells: vec![args(&["--draws", "100", "--draw-seed", "2000000"])],
            join: ", ",
            break_before: vec![],
            targets: vec![],
            readme: false,
        },
        Spec {
            label: "the shipped scenario's nominal missions, f32 / Q16.16",
            cells: vec![args(&["--episodes", "20"]), args(&["--episodes", "20", "--numeric", "fixed"])],
            join: " / ",
            break_before: vec![],
            targets: vec![target(0.95, [0])],
            readme: true,
        },
        Spec {
            label: "the four `scenarios/robustness/` files (start jitter 30 m, missions rotated, targets moved, 50 mW)",
            cells: robustness
                .iter()
                .map(|f| vec!["--scenario".into(), format!("scenarios/robustness/{f}.toml"), "--episodes".into(), "20".into()])
                .collect(),
            join: ", ",
            break_before: vec![],
            targets: vec![target(0.92, 0..4)],
            readme: true,
        },
        Spec {
            label: "one, two, three of four UAVs (`--active-uavs K`); UAVs joining and leaving (`scenarios/traffic.toml`)",
            cells: (1..=3)
                .map(|k| vec!["--active-uavs".into(), k.to_string(), "--episodes".into(), "10".into()])
                .chain([args(&["--scenario", "scenarios/traffic.toml", "--episodes", "10"])])
                .collect(),
            join: ", ",
            break_before: vec![3],
            targets: vec![target(0.9, 0..4)],
            readme: true,
        },
        Spec {
            label: "the nominal missions at P_max 10 / 20 / 30 / 40 / 50 mW",
            cells: PMAX_POINTS_MW.iter().map(|p| vec!["--scenario".into(), at(*p), "--episodes".into(), "20".into()]).collect(),
            join: " / ",
            break_before: vec![],
            targets: vec![target(0.9, 0..5)],
            readme: true,
        },
    ]
}

/// The figure of one `sixdma eval --json` output.
pub fn parse_eval(stdout: &str) -> Result<(Figure, u64, u64), String> {
    let lines: Vec<serde_json::Value> =
        stdout.lines().filter(|l| l.starts_with('{')).map(serde_json::from_str).collect::<Result<_, _>>().map_err(|e| e.to_string())?;
    let num = |v: &serde_json::Value, k: &str| v.get(k).and_then(serde_json::Value::as_f64).ok_or_else(|| format!("eval --json: no `{k}`"));
    if let Some(s) = lines.iter().find(|v| v.get("mean_fraction_of_optimizer").is_some()) {
        let figure = Figure::Draws {
            mean: num(s, "mean_fraction_of_optimizer")?,
            worst: num(s, "worst_fraction_of_optimizer")?,
            p10: num(s, "p10_fraction_of_optimizer")?,
            sensing_met: num(s, "sensing_met_fraction")?,
        };
        return Ok((figure, num(s, "hard_violations")? as u64, num(s, "destination_misses")? as u64));
    }
    let policy = |p: &str| lines.iter().find(|v| v.get("policy").and_then(serde_json::Value::as_str).is_some_and(|s| s.starts_with(p)));
    let learned = policy("learned").ok_or("eval --json: no learned row")?;
    let optimiser = policy("optimizer").ok_or("eval --json: no optimizer row")?;
    let fraction = num(learned, "mean_sum_rate_bps_hz")? / num(optimiser, "mean_sum_rate_bps_hz")?;
    Ok((Figure::Episodes { fraction }, num(learned, "hard_violations")? as u64, num(learned, "destination_misses")? as u64))
}

/// Runs every row's commands (`sixdma eval RUN ARGS --json`, through `exe`) and returns the
/// answers; the nominal-at-P scenarios are written to `scenarios_dir` first.
pub fn measure(exe: &Path, run: &str, scenarios_dir: &Path, default_toml: &Path) -> Result<Standing, String> {
    let default = std::fs::read_to_string(default_toml).map_err(|e| format!("{}: {e}", default_toml.display()))?;
    std::fs::create_dir_all(scenarios_dir).map_err(|e| format!("{}: {e}", scenarios_dir.display()))?;
    for p in PMAX_POINTS_MW {
        let path = scenarios_dir.join(format!("nominal_{p}mw.toml"));
        std::fs::write(&path, nominal_at(&default, p)?).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    let mut blobs = Vec::new();
    let weights = Path::new(run).join("weights");
    let mut names: Vec<_> = std::fs::read_dir(&weights)
        .map_err(|e| format!("{}: {e}", weights.display()))?
        .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
        .filter(|n| n.ends_with(".blob"))
        .collect();
    names.sort();
    for n in names {
        let bytes = std::fs::read(weights.join(&n)).map_err(|e| format!("{n}: {e}"))?;
        blobs.push((n, sixdma_core::blob::crc32(&bytes)));
    }
    let mut rows = Vec::new();
    for spec in specs(scenarios_dir) {
        let mut cells = Vec::new();
        for a in spec.cells {
            eprintln!("standing: sixdma eval {run} {}", a.join(" "));
            let out = std::process::Command::new(exe)
                .arg("eval")
                .arg(run)
                .args(&a)
                .arg("--json")
                .output()
                .map_err(|e| format!("cannot run {}: {e}", exe.display()))?;
            if !out.status.success() {
                return Err(format!("sixdma eval {run} {} failed: {}", a.join(" "), String::from_utf8_lossy(&out.stderr).trim()));
            }
            let (figure, hard_violations, destination_misses) = parse_eval(&String::from_utf8_lossy(&out.stdout))?;
            cells.push(Cell { args: a, figure, hard_violations, destination_misses });
        }
        rows.push(Row {
            label: spec.label.into(),
            join: spec.join.into(),
            break_before: spec.break_before,
            cells,
            targets: spec.targets,
            readme: spec.readme,
        });
    }
    Ok(Standing { run: run.into(), blobs, rows })
}

impl Row {
    fn values(&self) -> Vec<f64> {
        self.cells.iter().flat_map(|c| c.figure.values()).collect()
    }
    /// The learned / optimiser column.
    fn shown(&self) -> String {
        let mut s = String::new();
        for (i, c) in self.cells.iter().enumerate() {
            if i > 0 {
                s.push_str(if self.break_before.contains(&i) { "; " } else { &self.join });
            }
            match c.figure {
                Figure::Episodes { fraction } => s.push_str(&format!("{fraction:.3}")),
                Figure::Draws { mean, worst, sensing_met, .. } => {
                    s.push_str(&format!("{mean:.3}, {worst:.3}; Γ_min met {:.0} %", 100.0 * sensing_met))
                }
            }
        }
        s
    }
    /// The target column: each threshold, `(**missed**)` when a value it holds falls short.
    fn target_column(&self) -> String {
        let v = self.values();
        let t: Vec<String> = self
            .targets
            .iter()
            .map(|t| {
                let missed = t.values.iter().any(|i| v.get(*i).is_none_or(|x| *x < t.at_least));
                format!("{}{}", t.at_least, if missed { " (**missed**)" } else { "" })
            })
            .collect();
        if t.is_empty() { "–".into() } else { t.join(", ") }
    }
}

impl Standing {
    /// The table of the rows `pick` keeps.
    fn table(&self, pick: impl Fn(&Row) -> bool) -> String {
        let mut s = format!("| `sixdma eval {} …` | learned / optimiser | target |\n|---|---|---|\n", self.run);
        for r in self.rows.iter().filter(|r| pick(r)) {
            s.push_str(&format!("| {} | {} | {} |\n", r.label, r.shown(), r.target_column()));
        }
        s
    }
    fn violations(&self) -> (u64, u64) {
        let cells = || self.rows.iter().flat_map(|r| r.cells.iter());
        (cells().map(|c| c.hard_violations).sum(), cells().map(|c| c.destination_misses).sum())
    }

    /// The README's block, markers included.
    pub fn readme_block(&self) -> String {
        let (hard, misses) = self.violations();
        format!(
            "{README_BEGIN}\n{}\n{hard} hard violations and {misses} missed destinations in all of them ([results/standing/STANDING.md](results/standing/STANDING.md): every command).\n{README_END}",
            self.table(|r| r.readme)
        )
    }

    /// `DIR/STANDING.md`: every row, the commands, and the blobs evaluated.
    pub fn markdown(&self) -> String {
        let (hard, misses) = self.violations();
        let mut s = String::from(
            "# Where the shipped controller stands\n\nWritten by `sixdma standing` from `standing.json` (do not edit): each figure is one \
             `sixdma eval` command below, learned / optimiser against the optimiser on the same episodes. The README's table is \
             rendered from the same file, and a test (`host-trainer/tests/standing.rs`) fails when the two differ.\n\n",
        );
        s.push_str(&self.table(|_| true));
        s.push_str(&format!("\n{hard} hard violations and {misses} missed destinations over every command.\n\n## Commands\n\n"));
        for r in &self.rows {
            for c in &r.cells {
                s.push_str(&format!("- `sixdma eval {} {}`\n", self.run, c.args.join(" ")));
            }
        }
        s.push_str("\n## Blobs (CRC-32 of each file)\n\n");
        for (name, crc) in &self.blobs {
            s.push_str(&format!("- `{}/weights/{name}`: `{crc:08x}`\n", self.run));
        }
        s
    }
}

/// The README with its block between the markers replaced by `standing`'s.
pub fn with_readme_block(readme: &str, standing: &Standing) -> Result<String, String> {
    let (begin, end) = block_range(readme)?;
    Ok(format!("{}{}{}", &readme[..begin], standing.readme_block(), &readme[end..]))
}

/// The README's block, markers included.
pub fn readme_block_of(readme: &str) -> Result<&str, String> {
    let (begin, end) = block_range(readme)?;
    Ok(&readme[begin..end])
}

fn block_range(readme: &str) -> Result<(usize, usize), String> {
    let begin = readme.find(README_BEGIN).ok_or("README.md has no standing block (its begin marker)")?;
    let end = readme[begin..].find(README_END).ok_or("README.md's standing block has no end marker")? + begin + README_END.len();
    Ok((begin, end))
}
