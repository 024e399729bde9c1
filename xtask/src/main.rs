//! `cargo xtask <task>`: every developer chore of the workspace (matklad's cargo-xtask).
//! Needs only cargo; `cargo xtask ci` passing locally means CI is green.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

mod figures;
mod firmware;

const EMBEDDED_TARGET: &str = "thumbv7em-none-eabihf";

const HELP: &str = "\
cargo xtask <task>

tasks:
  ci            everything CI runs: formatting (cargo fmt --check), clippy -D warnings
                (benches too), embedded build, no_std
                link check, all tests, `figures --quick --out target/figures-quick`, QEMU
                (both beam heads)
  embedded      build sixdma-core for thumbv7em-none-eabihf (release)
  nostd-check   link sixdma-core into a #![no_std] #![no_main] host binary
  test          cargo test --workspace
  sim [ARGS]    the firmware simulation: the flashed controller under the deterministic slot
                scheduler, its report (violations, budget, latency); ARGS go to
                `firmware-sim run` (--weights DIR, --seed S, --numeric f32|fixed, …);
                `sim --bless` regenerates firmware-sim/golden/*.trace
  qemu [ARGS]   the firmware on QEMU's mps2-an386 (Cortex-M4): its trace against the
                simulation's bit for bit, flash/RAM/instructions against firmware/limits.toml
                (--numeric fixed|f32|both, --episodes N, --seed S, --weights DIR,
                --beam-head direct|structured: the head of the image and of its random
                weights; needs qemu-system-arm)
  train [ARGS]  the main job: train the proposed scheme on the default scenario into
                runs/default and export its weight blobs (ARGS go to `sixdma train`,
                e.g. --episodes 200; see `cargo run -p sixdma-host --bin sixdma -- train --help`)
  figures [--quick] [--jobs N] [--out DIR] [--episodes N] [--seeds S] [--scenario FILE]
          [--teacher-rounds R] [--p-max-grid-mw A,B,..] [--t-r-grid-slots A,B,..]
                reproduce the paper's Section V for a scenario (default: the shipped one):
                every figure and Table III as PNG, SVG and CSV plus DIR/RESULTS.md (default
                DIR results/, one DIR per scenario); trains what is missing, N jobs at a time
                (default: one per core), resumable; --quick is the few-minute pipeline check
                CI runs
";

/// The workspace root. `cargo run` sets CARGO_MANIFEST_DIR at run time too; it is read first
/// because a build cache shared between clones may hold an xtask compiled in another clone,
/// whose compile-time path would point there.
fn root() -> PathBuf {
    let manifest_dir =
        std::env::var_os("CARGO_MANIFEST_DIR").map(PathBuf::from).unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")));
    manifest_dir.parent().map(Path::to_path_buf).unwrap_or_default()
}

fn cargo() -> Command {
    let mut cmd = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
    cmd.current_dir(root());
    cmd
}

fn run(step: &str, mut cmd: Command) -> Result<(), String> {
    eprintln!("xtask: {step}");
    let status = cmd.status().map_err(|e| format!("{step}: cannot start: {e}"))?;
    if status.success() { Ok(()) } else { Err(format!("{step}: failed ({status})")) }
}

fn embedded() -> Result<(), String> {
    let mut cmd = cargo();
    cmd.args(["build", "-p", "sixdma-core", "--release", "--target", EMBEDDED_TARGET]);
    run("build sixdma-core for thumbv7em-none-eabihf", cmd)
}

fn fmt_check() -> Result<(), String> {
    let mut cmd = cargo();
    cmd.args(["fmt", "--all", "--", "--check"]);
    run("formatting (cargo fmt --all -- --check; rustfmt.toml)", cmd)
}

fn clippy() -> Result<(), String> {
    let mut cmd = cargo();
    cmd.args(["clippy", "--workspace", "--all-targets", "--", "-D", "warnings"]);
    run("lints (cargo clippy --workspace --all-targets -- -D warnings)", cmd)
}

fn nostd_check() -> Result<(), String> {
    let manifest = root().join("checks/nostd-link/Cargo.toml");
    let mut cmd = cargo();
    cmd.args(["build", "--release", "--manifest-path"]).arg(&manifest);
    run("no_std link check (checks/nostd-link)", cmd)
}

fn test() -> Result<(), String> {
    let mut cmd = cargo();
    cmd.args(["test", "--workspace"]);
    run("cargo test --workspace", cmd)
}

/// `sixdma` through cargo (dev profile: every crate is built with opt-level 3, see the root
/// Cargo.toml, so burn is compiled once for tests and training alike).
fn sixdma(args: &[String]) -> Command {
    let mut cmd = cargo();
    cmd.args(["run", "--quiet", "-p", "sixdma-host", "--bin", "sixdma", "--"]).args(args);
    cmd
}

fn train(extra: &[String]) -> Result<(), String> {
    let resuming = extra.iter().any(|a| a == "--resume");
    let has_out = extra.iter().any(|a| a == "--out");
    let mut args: Vec<String> = vec!["train".into()];
    if !resuming && !has_out {
        args.extend(["--out".into(), "runs/default".into()]);
    }
    args.extend(extra.iter().cloned());
    run("train (sixdma train)", sixdma(&args))?;
    let dir = extra
        .iter()
        .position(|a| a == "--out" || a == "--resume")
        .and_then(|i| extra.get(i + 1).cloned())
        .unwrap_or_else(|| "runs/default".into());
    run("export weight blobs (sixdma export)", sixdma(&["export".into(), dir]))
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.first().map(String::as_str) {
        Some("ci") => fmt_check()
            .and_then(|_| clippy())
            .and_then(|_| embedded())
            .and_then(|_| nostd_check())
            .and_then(|_| test())
            .and_then(|_| figures::figures(&["--quick".into(), "--out".into(), "target/figures-quick".into()]))
            .and_then(|_| firmware::qemu(&[]))
            // The trainer's default beam head: its closed form measured on QEMU as well.
            .and_then(|_| firmware::qemu(&["--beam-head".into(), "structured".into()])),
        Some("embedded") => embedded(),
        Some("nostd-check") => nostd_check(),
        Some("test") => test(),
        Some("train") => train(&args[1..]),
        Some("figures") => figures::figures(&args[1..]),
        Some("sim") => firmware::sim(&args[1..]),
        Some("qemu") => firmware::qemu(&args[1..]),
        Some("-h" | "--help" | "help") | None => {
            print!("{HELP}");
            Ok(())
        }
        Some(other) => Err(format!("unknown task `{other}`\n\n{HELP}")),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask: error: {e}");
            ExitCode::FAILURE
        }
    }
}
