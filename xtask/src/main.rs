//! `cargo xtask <task>`: every developer chore of the workspace (matklad's cargo-xtask).
//! Needs only cargo; `cargo xtask ci` passing locally means CI is green.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

mod elf;
mod figures;
mod firmware;
mod hil;
mod modules;
mod profile;

const EMBEDDED_TARGET: &str = "thumbv7em-none-eabihf";

const HELP: &str = "\
cargo xtask <task>

tasks:
  ci            everything CI runs: formatting (cargo fmt --check), clippy -D warnings
                (benches too), plant-free, modules, embedded build, no_std
                link check, all tests, `figures --quick --out target/figures-quick`, QEMU
                (both beam heads, UAVs joining and leaving, and the main job's kind of
                image: layout 4 with the uav-stations feature, also at P_max 20 mW), and HIL
                (the controller-only image over its UART: malformed frames, faults, link
                faults, a campaign episode)
  plant-free    the controller's modules and the controller-only image do not name the plant
                (env, sim; outside comments), the image uses no semihosting,
                only core/src/dense_m4.rs and core/src/fpu.rs may allow unsafe code, and sixdma-core builds
                without feature `sim`
  modules       no module import circles (files that name each other, directly or round a
                loop) in any crate: core, firmware-sim, firmware, host-trainer and xtask
  embedded      build sixdma-core for thumbv7em-none-eabihf (release)
  nostd-check   link sixdma-core into a #![no_std] #![no_main] host binary
  test          cargo test --workspace
  sim [ARGS]    the firmware simulation: the flashed controller under the deterministic slot
                scheduler, its report (violations, budget, latency); ARGS go to
                `firmware-sim run` (--weights DIR, --seed S, --numeric f32|fixed, …);
                `sim --bless` regenerates firmware-sim/golden/*.trace;
                `sim --campaign N --campaign-seed S [--jobs J] [--weights DIR]` a seeded
                random fault campaign, `sim --replay-campaign S:E [--fault-schedule SPEC]`
                one of its episodes (both go to `firmware-sim campaign`)
  hil [ARGS]    hardware in the loop: the controller-only image (the one you flash) on QEMU's
                netduinoplus2 (STM32F405), driven over USART1 by the host's plant and fault
                injector; its traces against the host's own run bit for bit, flash/RAM/worst
                slot against firmware/limits.toml (the qemu options below, and --fault K,
                --fault-seed F, --fault-schedule S, --replay-campaign S:E [--presence],
                --malformed: first one frame of each kind the device must refuse)
  qemu [ARGS]   the development image (controller and plant in one) on QEMU's netduinoplus2
                (STM32F405): its trace against the
                simulation's bit for bit, flash/RAM/instructions against firmware/limits.toml
                (--numeric fixed|f32|both, --episodes N, --seed S, --weights DIR: blobs,
                or a run directory whose weights/ and weights-q16/ go to each pass,
                --beam-head direct|structured: the head of the image and of its random
                weights, --uav-stations: an image for observation layout 4's blobs,
                --traffic: episodes in which UAVs join and leave,
                --targets X,Y,Z;…: other targets (a campaign episode's instance),
                --pmax-mw P: another P_max,
                --profile N: also the N functions that execute the most instructions,
                from a second run under QEMU's block log (about 300 MB per episode, removed);
                needs qemu-system-arm)
  train [ARGS]  the main job: train the proposed scheme's site controller on the default
                scenario into runs/default, over the site's draws and who is in the system
                (`sixdma train --main-job`: --site --presence --shared-uav-actor
                --uav-stations --site-nominal-share 0.25, 20 teacher episodes per round), and
                export its weight blobs (ARGS go to `sixdma train`,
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

/// The plant (`env`) and the slot loop against it (`sim`) are the simulator's: no other core
/// module may name them (outside comments), and the core builds without feature `sim`.
const PLANT_MODULES: [&str; 2] = ["env.rs", "sim.rs"];
/// The core modules that may contain `unsafe`, each with its audit notes: the Cortex-M4F dense
/// kernel and its square root.
const UNSAFE_MODULES: [&str; 2] = ["dense_m4.rs", "fpu.rs"];
const PLANT_NAMES: [&str; 9] = ["crate::env", "crate::sim", "super::env", "super::sim", "env::", "sim::", "Env", "EnvError", "SlotOutcome"];

/// Lines of `text` (Rust source) outside comments that name the plant.
fn plant_references(text: &str) -> Vec<(usize, String)> {
    let is_word = |c: char| c.is_alphanumeric() || c == '_';
    text.lines()
        .enumerate()
        .filter(|(_, line)| !line.trim_start().starts_with("//"))
        .filter(|(_, line)| {
            let code = line.split("//").next().unwrap_or("");
            PLANT_NAMES.iter().any(|name| {
                code.match_indices(name).any(|(at, _)| {
                    let before = code[..at].chars().next_back();
                    let after = code[at + name.len()..].chars().next();
                    let joined_before = before.is_some_and(|c| is_word(c) || c == ':');
                    let joined_after = name.ends_with(is_word) && after.is_some_and(is_word);
                    !joined_before && !joined_after
                })
            })
        })
        .map(|(i, line)| (i + 1, line.trim().to_string()))
        .collect()
}

fn plant_free_check() -> Result<(), String> {
    eprintln!("xtask: the controller's modules do not import the plant (core/src minus env.rs, sim.rs)");
    let dir = root().join("core/src");
    let mut found = Vec::new();
    let entries = std::fs::read_dir(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut files: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    files.sort();
    for path in files.iter().filter(|p| p.extension().is_some_and(|x| x == "rs")) {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if PLANT_MODULES.contains(&name) || name == "lib.rs" {
            continue;
        }
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        for (line, code) in plant_references(&text) {
            found.push(format!("core/src/{name}:{line}: {code}"));
        }
    }
    let lib = std::fs::read_to_string(dir.join("lib.rs")).map_err(|e| format!("lib.rs: {e}"))?;
    // `unsafe` is denied crate-wide and allowed in the M4 modules alone (their audit notes
    // are in those files).
    if !lib.contains("#![deny(unsafe_code)]") {
        found.push("core/src/lib.rs: `#![deny(unsafe_code)]` is missing".into());
    }
    for path in files.iter().filter(|p| p.extension().is_some_and(|x| x == "rs")) {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        if !UNSAFE_MODULES.contains(&name) && text.contains("allow(unsafe_code)") {
            found.push(format!("core/src/{name}: allows unsafe code (only {} may)", UNSAFE_MODULES.join(" and ")));
        }
    }
    // The controller-only image (the one you flash) and what it links from the firmware crate.
    for file in ["firmware/src/lib.rs", "firmware/src/board.rs", "firmware/src/bin/controller.rs"] {
        let text = std::fs::read_to_string(root().join(file)).map_err(|e| format!("{file}: {e}"))?;
        for (line, code) in plant_references(&text) {
            found.push(format!("{file}:{line}: {code}"));
        }
        if text.lines().any(|l| l.contains("semihosting") && !l.trim_start().starts_with("//")) {
            found.push(format!("{file}: uses semihosting (a board without a debugger faults on it)"));
        }
    }
    for module in ["env", "sim"] {
        if !lib.contains(&format!("#[cfg(feature = \"sim\")]\npub mod {module};")) {
            found.push(format!("core/src/lib.rs: `pub mod {module};` must be behind #[cfg(feature = \"sim\")]"));
        }
    }
    if !found.is_empty() {
        return Err(format!("the controller names the plant or allows unsafe code:\n  {}", found.join("\n  ")));
    }
    let mut cmd = cargo();
    cmd.args([
        "check",
        "-p",
        "sixdma-core",
        "--lib",
        "--no-default-features",
        "--features",
        "direct-beam-head,structured-beam-head",
        "--target",
        EMBEDDED_TARGET,
    ]);
    run("sixdma-core without the plant (--no-default-features: no `sim`)", cmd)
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
    // The main job trains the site controller (issues 22, 23): `sixdma train --main-job`, whose
    // settings are defined once, in `TrainConfig::with_main_job_inputs`. A resumed run keeps
    // its own config.
    if !resuming && !extra.iter().any(|a| a == "--main-job") {
        args.push("--main-job".into());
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
            .and_then(|_| plant_free_check())
            .and_then(|_| modules::check())
            .and_then(|_| embedded())
            .and_then(|_| nostd_check())
            .and_then(|_| test())
            .and_then(|_| figures::figures(&["--quick".into(), "--out".into(), "target/figures-quick".into()]))
            .and_then(|_| firmware::qemu(&[]))
            // The trainer's default beam head: its closed form measured on QEMU as well.
            .and_then(|_| firmware::qemu(&["--beam-head".into(), "structured".into()]))
            // UAVs that join and leave (issue 23): the same traces, bit for bit, on the device.
            .and_then(|_| firmware::qemu(&["--traffic".into(), "--episodes".into(), "2".into()]))
            // The main job's kind of image (issue 22): layout 4, one shared UAV actor, the
            // structured head, with UAVs joining and leaving.
            .and_then(|_| {
                firmware::qemu(&[
                    "--beam-head".into(),
                    "structured".into(),
                    "--uav-stations".into(),
                    "--traffic".into(),
                    "--episodes".into(),
                    "2".into(),
                ])
            })
            // The controller-only image (the one you flash) over its UART, against the host's
            // plant: both numerics with malformed frames first; then the main job's kind with
            // faults, and a campaign episode's instance and schedule.
            .and_then(|_| hil::hil(&["--episodes".into(), "2".into(), "--malformed".into()]))
            .and_then(|_| {
                hil::hil(&[
                    "--beam-head".into(),
                    "structured".into(),
                    "--uav-stations".into(),
                    "--traffic".into(),
                    "--numeric".into(),
                    "f32".into(),
                    "--episodes".into(),
                    "2".into(),
                    "--fault".into(),
                    "telemetry-jump:3".into(),
                    "--fault".into(),
                    "pose-stuck:2".into(),
                    "--fault".into(),
                    "encoder-offset:12".into(),
                ])
            })
            // Link faults: QEMU against the in-process responder under the same faults.
            .and_then(|_| {
                hil::hil(&[
                    "--numeric".into(),
                    "f32".into(),
                    "--episodes".into(),
                    "2".into(),
                    "--link-fault".into(),
                    "drop@5".into(),
                    "--link-fault".into(),
                    "late@20".into(),
                    "--link-fault".into(),
                    "duplicate@33".into(),
                ])
            })
            .and_then(|_| {
                hil::hil(&[
                    "--beam-head".into(),
                    "structured".into(),
                    "--numeric".into(),
                    "fixed".into(),
                    "--replay-campaign".into(),
                    "24:3".into(),
                    "--presence".into(),
                ])
            })
            // The same kind at P_max 20 mW, where Γ_min is out of reach and the sensing guard
            // works in every slot (its f32 worst slot was 116 040 before the guard took the
            // head search's sensing direction).
            .and_then(|_| {
                firmware::qemu(&[
                    "--beam-head".into(),
                    "structured".into(),
                    "--uav-stations".into(),
                    "--pmax-mw".into(),
                    "20".into(),
                    "--episodes".into(),
                    "2".into(),
                ])
            }),
        Some("embedded") => embedded(),
        Some("nostd-check") => nostd_check(),
        Some("plant-free") => plant_free_check(),
        Some("modules") => modules::check(),
        Some("test") => test(),
        Some("train") => train(&args[1..]),
        Some("figures") => figures::figures(&args[1..]),
        Some("sim") => firmware::sim(&args[1..]),
        Some("qemu") => firmware::qemu(&args[1..]),
        Some("hil") => hil::hil(&args[1..]),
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

#[cfg(test)]
mod tests {
    use super::plant_references;

    #[test]
    fn plant_references_are_found_in_code_not_in_comments() {
        let text = "use crate::env::Env;\n/// [`Env::step`] in a doc\nlet e: EnvError = x; // Env here is a comment\nlet environment = 1;\nfn f(x: &sim::SlotRecord) {}\n";
        let lines: Vec<usize> = plant_references(text).into_iter().map(|(l, _)| l).collect();
        assert_eq!(lines, vec![1, 3, 5]);
        assert!(plant_references("let envelope = Envelope::new(); let simd = 2;").is_empty());
    }
}
