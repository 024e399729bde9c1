//! `cargo xtask figures`: the paper's Section V reproduction. Builds `sixdma` once, writes
//! the job list (`sixdma figures jobs`), runs the jobs N at a time (one process per core)
//! in dependency order, then `sixdma figures render` and `sixdma figures check`.
//!
//! The jobs are idempotent, so an interrupted run resumes: done jobs return at once and
//! training continues from its last checkpoint. Each job's output goes to DIR/logs/ID.log.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use crate::{cargo, root, run};

struct Options {
    quick: bool,
    jobs: usize,
    out: PathBuf,
    episodes: Option<String>,
    seeds: Option<String>,
    /// `--scenario`, `--teacher-rounds`, `--p-max-grid-mw`, `--t-r-grid-slots`: passed on to
    /// `sixdma figures jobs` as given.
    pass: Vec<String>,
}

fn parse(args: &[String]) -> Result<Options, String> {
    let mut o = Options {
        quick: false,
        jobs: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        out: PathBuf::from("results"),
        episodes: None,
        seeds: None,
        pass: Vec::new(),
    };
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut value = |name: &str| it.next().cloned().ok_or_else(|| format!("{name} needs a value"));
        match a.as_str() {
            "--quick" => o.quick = true,
            "--jobs" | "-j" => o.jobs = value("--jobs")?.parse().map_err(|_| "--jobs needs a positive number".to_string())?,
            "--out" => o.out = PathBuf::from(value("--out")?),
            "--episodes" => o.episodes = Some(value("--episodes")?),
            "--seeds" => o.seeds = Some(value("--seeds")?),
            "--scenario" | "--teacher-rounds" | "--p-max-grid-mw" | "--t-r-grid-slots" => {
                let v = value(a)?;
                o.pass.extend([a.clone(), v]);
            }
            other => {
                return Err(format!(
                    "figures: unknown option `{other}` (options: --quick, --jobs N, --out DIR, --episodes N, --seeds S, --scenario FILE, --teacher-rounds R, --p-max-grid-mw A,B,…, --t-r-grid-slots A,B,…)"
                ));
            }
        }
    }
    if o.jobs == 0 {
        return Err("--jobs must be at least 1".into());
    }
    Ok(o)
}

/// Where cargo puts the dev-profile `sixdma`.
fn sixdma_binary() -> PathBuf {
    let target = match std::env::var_os("CARGO_TARGET_DIR") {
        Some(d) => {
            let d = PathBuf::from(d);
            if d.is_absolute() { d } else { root().join(d) }
        }
        None => root().join("target"),
    };
    target.join("debug").join(format!("sixdma{}", std::env::consts::EXE_SUFFIX))
}

/// Wall time left, at the pace so far: `elapsed` for `finished` of `total` jobs (an estimate:
/// the jobs differ in size). `None` before the first job ends and after the last.
fn eta(elapsed: Duration, finished: usize, total: usize) -> Option<Duration> {
    (finished > 0 && finished < total).then(|| elapsed.mul_f64((total - finished) as f64 / finished as f64))
}

/// `, about 41m10s left`, or nothing ([`eta`]).
fn eta_note(elapsed: Duration, finished: usize, total: usize) -> String {
    eta(elapsed, finished, total).map(|d| format!(", about {} left", fmt_duration(d))).unwrap_or_default()
}

fn fmt_duration(d: Duration) -> String {
    let s = d.as_secs();
    if s >= 3600 {
        format!("{}h{:02}m{:02}s", s / 3600, s / 60 % 60, s % 60)
    } else if s >= 60 {
        format!("{}m{:02}s", s / 60, s % 60)
    } else {
        format!("{:.1}s", d.as_secs_f64())
    }
}

/// One line of jobs.txt: its id and its arguments after the program name.
struct JobLine {
    id: String,
    args: Vec<String>,
    deps: Vec<String>,
    exclusive: bool,
}

fn read_jobs(out: &Path) -> Result<Vec<JobLine>, String> {
    let path = out.join("jobs.txt");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let deps_path = out.join("jobs.deps");
    let deps_text = std::fs::read_to_string(&deps_path).map_err(|e| format!("cannot read {}: {e}", deps_path.display()))?;
    let mut deps: BTreeMap<String, (bool, Vec<String>)> = BTreeMap::new();
    for line in deps_text.lines().filter(|l| !l.trim().is_empty()) {
        let mut f = line.split('\t');
        let id = f.next().unwrap_or_default().to_string();
        let exclusive = f.next() == Some("exclusive");
        let d = f.next().unwrap_or_default().split(',').filter(|s| !s.is_empty()).map(String::from).collect();
        deps.insert(id, (exclusive, d));
    }
    let mut jobs = Vec::new();
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        // `sixdma figures job ID --out DIR …`
        let words: Vec<String> = line.split_whitespace().map(String::from).collect();
        if words.len() < 4 || words[0] != "sixdma" || words[1] != "figures" || words[2] != "job" {
            return Err(format!("{}: unexpected line `{line}`", path.display()));
        }
        let id = words[3].clone();
        let (exclusive, d) = deps.get(&id).cloned().unwrap_or_default();
        jobs.push(JobLine { id, args: words[1..].to_vec(), deps: d, exclusive });
    }
    Ok(jobs)
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum State {
    Pending,
    Running,
    Done,
    Failed,
}

/// Runs the jobs with at most `n` at once; a job starts when its dependencies are done, an
/// exclusive one (timing) only when nothing else runs. Returns the failures.
fn run_jobs(bin: &Path, jobs: &[JobLine], n: usize, out: &Path) -> Result<Vec<String>, String> {
    let logs = out.join("logs");
    std::fs::create_dir_all(&logs).map_err(|e| format!("cannot create {}: {e}", logs.display()))?;
    let index: BTreeMap<&str, usize> = jobs.iter().enumerate().map(|(i, j)| (j.id.as_str(), i)).collect();
    let mut state = vec![State::Pending; jobs.len()];
    let (tx, rx) = mpsc::channel::<(usize, Result<(), String>, Duration)>();
    let mut running = 0usize;
    let mut exclusive_running = false;
    let mut finished = 0usize;
    let mut failures = Vec::new();
    let t0 = Instant::now();
    loop {
        // Dependencies of a failed job fail it too.
        for i in 0..jobs.len() {
            if state[i] == State::Pending && jobs[i].deps.iter().any(|d| index.get(d.as_str()).is_some_and(|&k| state[k] == State::Failed))
            {
                state[i] = State::Failed;
                finished += 1;
                failures.push(format!("{}: not run, a dependency failed", jobs[i].id));
                eprintln!("[{finished}/{}] skipped {} (a dependency failed)", jobs.len(), jobs[i].id);
            }
        }
        for i in 0..jobs.len() {
            if running >= n || exclusive_running || state[i] != State::Pending {
                continue;
            }
            let ready = jobs[i].deps.iter().all(|d| index.get(d.as_str()).is_none_or(|&k| state[k] == State::Done));
            if !ready {
                continue;
            }
            if jobs[i].exclusive {
                // Alone, and after every non-exclusive job, so the timings see an idle machine.
                let others_left =
                    (0..jobs.len()).any(|k| k != i && !jobs[k].exclusive && matches!(state[k], State::Pending | State::Running));
                if running > 0 || others_left {
                    continue;
                }
                exclusive_running = true;
            }
            state[i] = State::Running;
            running += 1;
            let log_path = logs.join(format!("{}.log", jobs[i].id));
            let log = File::create(&log_path).map_err(|e| format!("cannot create {}: {e}", log_path.display()))?;
            let err = log.try_clone().map_err(|e| e.to_string())?;
            let mut cmd = Command::new(bin);
            cmd.args(&jobs[i].args).current_dir(root()).stdin(Stdio::null()).stdout(log).stderr(err);
            let tx = tx.clone();
            let shown = log_path.display().to_string();
            std::thread::spawn(move || {
                let t0 = Instant::now();
                let result = match cmd.status() {
                    Ok(s) if s.success() => Ok(()),
                    Ok(s) => Err(format!("{s}; log: {shown}")),
                    Err(e) => Err(format!("cannot start: {e}")),
                };
                let _ = tx.send((i, result, t0.elapsed()));
            });
        }
        if running == 0 {
            if state.iter().all(|s| matches!(s, State::Done | State::Failed)) {
                break;
            }
            return Err("figures: jobs left that can never start (a dependency is missing from jobs.txt)".into());
        }
        let (i, result, took) = rx.recv().map_err(|e| format!("job runner: {e}"))?;
        running -= 1;
        if jobs[i].exclusive {
            exclusive_running = false;
        }
        finished += 1;
        match result {
            Ok(()) => {
                state[i] = State::Done;
                let left = eta_note(t0.elapsed(), finished, jobs.len());
                eprintln!("[{finished}/{}] done {} in {}{left}", jobs.len(), jobs[i].id, fmt_duration(took));
            }
            Err(e) => {
                state[i] = State::Failed;
                let left = eta_note(t0.elapsed(), finished, jobs.len());
                eprintln!("[{finished}/{}] FAILED {} after {}{left}: {e}", jobs.len(), jobs[i].id, fmt_duration(took));
                failures.push(format!("{}: {e}", jobs[i].id));
            }
        }
    }
    Ok(failures)
}

/// `cargo xtask figures [--quick] [--jobs N] [--out DIR] [--episodes N] [--seeds S]
/// [--scenario FILE] [--teacher-rounds R] [--p-max-grid-mw …] [--t-r-grid-slots …]`.
pub fn figures(args: &[String]) -> Result<(), String> {
    let o = parse(args)?;
    let t0 = Instant::now();
    let mut build = cargo();
    build.args(["build", "-p", "sixdma-host", "--bin", "sixdma"]);
    run("build sixdma (dev profile)", build)?;
    let bin = sixdma_binary();
    if !bin.exists() {
        return Err(format!("{} is missing after the build", bin.display()));
    }
    let out_abs = if o.out.is_absolute() { o.out.clone() } else { root().join(&o.out) };
    let mut plan = Command::new(&bin);
    plan.current_dir(root()).args(["figures", "jobs", "--out"]).arg(&o.out).stdout(Stdio::null());
    if o.quick {
        plan.arg("--quick");
    }
    if let Some(e) = &o.episodes {
        plan.args(["--episodes", e]);
    }
    plan.args(&o.pass);
    if let Some(s) = &o.seeds {
        plan.args(["--seeds", s]);
    }
    run("job list (sixdma figures jobs)", plan)?;
    let jobs = read_jobs(&out_abs)?;
    eprintln!("xtask: {} jobs, {} at a time; logs in {}", jobs.len(), o.jobs, out_abs.join("logs").display());
    let failures = run_jobs(&bin, &jobs, o.jobs, &out_abs)?;
    if !failures.is_empty() {
        return Err(format!("{} of {} jobs failed:\n  {}", failures.len(), jobs.len(), failures.join("\n  ")));
    }
    let mut render = Command::new(&bin);
    render.current_dir(root()).args(["figures", "render", "--out"]).arg(&o.out);
    run("render (sixdma figures render)", render)?;
    let mut check = Command::new(&bin);
    check.current_dir(root()).args(["figures", "check", "--out"]).arg(&o.out);
    run("check (sixdma figures check)", check)?;
    eprintln!("xtask: figures done in {}; see {}", fmt_duration(t0.elapsed()), out_abs.join("RESULTS.md").display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_eta_follows_the_pace_so_far() {
        let ten_min = Duration::from_secs(600);
        assert_eq!(eta(ten_min, 0, 46), None);
        assert_eq!(eta(ten_min, 46, 46), None);
        // 10 of 40 jobs in 10 minutes: 30 left at that pace.
        assert_eq!(eta(ten_min, 10, 40), Some(Duration::from_secs(1800)));
        assert_eq!(eta_note(ten_min, 10, 40), ", about 30m00s left");
        assert_eq!(eta_note(ten_min, 40, 40), "");
    }
}
