//! `cargo xtask sim` (the firmware simulation) and `cargo xtask qemu` (the development image,
//! controller and plant together, on QEMU's STM32F405, checked bit for bit against the
//! simulation). No dependencies: the ELF section table, firmware/part.toml and
//! firmware/limits.toml are read by hand.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::elf::{ElfSizes, elf_sizes};
use crate::{cargo, root, run};

const FIRMWARE_TARGET: &str = "thumbv7em-none-eabihf";
/// The instruction cost of `@calib`'s loop: 100 000 iterations of `subs; bne`.
const CALIB_INSN: u64 = 200_000;
/// The QEMU machine of the part (firmware/part.toml): the STM32F405RGT6 of a Netduino Plus 2.
pub const QEMU_MACHINE: &str = "netduinoplus2";

/// firmware/part.toml's `key = value` lines (strings unquoted, `_` dropped from numbers).
pub fn read_part() -> Result<BTreeMap<String, String>, String> {
    let path = root().join("firmware/part.toml");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(text
        .lines()
        .filter_map(|l| l.split('#').next()?.split_once('='))
        .map(|(k, v)| (k.trim().to_string(), v.trim().trim_matches('"').replace('_', "")))
        .collect())
}

/// A number of part.toml.
pub fn part_number(part: &BTreeMap<String, String>, key: &str) -> Result<f64, String> {
    let v = part.get(key).ok_or_else(|| format!("firmware/part.toml has no `{key}`"))?;
    match v.strip_prefix("0x") {
        Some(hex) => u64::from_str_radix(hex, 16).map(|n| n as f64).ok(),
        None => v.parse().ok(),
    }
    .ok_or_else(|| format!("firmware/part.toml: `{key}` = `{v}` is not a number"))
}

/// Instructions per SysTick tick under `-icount shift=0` (1 ns each): SysTick counts the
/// part's core clock, which QEMU's model fixes at the part's 168 MHz.
pub fn insn_per_tick() -> Result<f64, String> {
    Ok(1e9 / part_number(&read_part()?, "core_clock_hz")?)
}

/// The 1 ms compute budget in instructions: the part's clock at its CPI.
pub fn budget_insn() -> Result<u64, String> {
    let part = read_part()?;
    Ok((part_number(&part, "core_clock_hz")? * 1e-3 / part_number(&part, "cycles_per_insn")?).round() as u64)
}

pub(crate) fn sim_command(args: &[&str]) -> Command {
    let mut cmd = cargo();
    cmd.args(["run", "--quiet", "--release", "-p", "sixdma-firmware-sim", "--bin", "firmware-sim", "--"]).args(args);
    cmd
}

/// `cargo xtask sim [--bless | run options | campaign options]`.
pub fn sim(args: &[String]) -> Result<(), String> {
    if args.iter().any(|a| a == "--campaign" || a == "--replay-campaign") {
        let mut cmd = sim_command(&["campaign"]);
        cmd.args(args);
        return run("firmware-sim campaign", cmd);
    }
    if args.iter().any(|a| a == "--bless") {
        if args.len() > 1 {
            return Err("--bless takes no other option".into());
        }
        return run("firmware-sim bless (rewrite firmware-sim/golden/*.trace)", sim_command(&["bless"]));
    }
    let mut cmd = sim_command(&["run"]);
    cmd.args(args);
    run("firmware-sim run", cmd)
}

pub(crate) struct QemuOptions {
    pub(crate) numerics: Vec<&'static str>,
    pub(crate) seed: u64,
    pub(crate) episodes: u32,
    pub(crate) weights: Option<PathBuf>,
    /// Beam head of the random weights (`direct` or `structured`), when `weights` is None.
    pub(crate) beam_head: String,
    /// Build the image with observation layout 4 (feature `uav-stations`).
    pub(crate) uav_stations: bool,
    /// Build the image with observation layout 5 (feature `beam-correlation`).
    pub(crate) beam_correlation: bool,
    /// Run the episodes with `Scenario::traffic_windows` (UAVs join and leave).
    pub(crate) traffic: bool,
    /// The targets instead of the shipped ones (`x,y,z;…`, metres): a campaign episode's.
    pub(crate) targets: Option<String>,
    /// P_max in mW instead of the shipped one.
    pub(crate) pmax_mw: Option<String>,
    /// Print the `N` functions that execute the most instructions (a second QEMU run with
    /// `-d in_asm,exec,nochain`, `crate::profile`).
    pub(crate) profile: Option<usize>,
    pub(crate) timeout_s: u64,
}

pub(crate) fn parse_qemu_args(args: &[String]) -> Result<QemuOptions, String> {
    let mut o = QemuOptions {
        numerics: vec!["fixed", "f32"],
        seed: 42,
        episodes: 4,
        weights: None,
        beam_head: "direct".into(),
        uav_stations: false,
        beam_correlation: false,
        traffic: false,
        targets: None,
        pmax_mw: None,
        profile: None,
        timeout_s: 120,
    };
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut value = || it.next().cloned().ok_or_else(|| format!("{a} needs a value"));
        match a.as_str() {
            "--numeric" => {
                o.numerics = match value()?.as_str() {
                    "fixed" => vec!["fixed"],
                    "f32" => vec!["f32"],
                    "both" => vec!["fixed", "f32"],
                    other => return Err(format!("--numeric: expected fixed, f32 or both, got `{other}`")),
                }
            }
            "--seed" => o.seed = value()?.parse().map_err(|_| "--seed: not an integer".to_string())?,
            "--episodes" => {
                o.episodes = value()?.parse().map_err(|_| "--episodes: not an integer".to_string())?;
                if !(1..=1000).contains(&o.episodes) {
                    return Err("--episodes must be in 1..=1000".into());
                }
            }
            "--weights" => o.weights = Some(PathBuf::from(value()?)),
            "--beam-head" => {
                o.beam_head = value()?;
                if !matches!(o.beam_head.as_str(), "direct" | "structured") {
                    return Err(format!("--beam-head: expected direct or structured, got `{}`", o.beam_head));
                }
            }
            "--uav-stations" => o.uav_stations = true,
            "--beam-correlation" => o.beam_correlation = true,
            "--traffic" => o.traffic = true,
            "--targets" => o.targets = Some(value()?),
            "--pmax-mw" => o.pmax_mw = Some(value()?),
            "--profile" => o.profile = Some(value()?.parse().map_err(|_| "--profile: not a count of functions".to_string())?),
            "--timeout-s" => o.timeout_s = value()?.parse().map_err(|_| "--timeout-s: not an integer".to_string())?,
            other => return Err(format!("qemu: unknown option `{other}`")),
        }
    }
    Ok(o)
}

/// The host run's options for the instance the image plays (what the build's SIXDMA_FW_TRAFFIC,
/// SIXDMA_FW_TARGETS and SIXDMA_FW_PMAX_MW give the firmware), so both play the same one.
pub(crate) fn instance_args(o: &QemuOptions, cmd: &mut Command) {
    if o.traffic {
        cmd.arg("--traffic");
    }
    if let Some(t) = &o.targets {
        cmd.arg("--targets").arg(t);
    }
    if let Some(p) = &o.pmax_mw {
        cmd.arg("--pmax-mw").arg(p);
    }
}

pub(crate) fn target_dir() -> PathBuf {
    match std::env::var_os("CARGO_TARGET_DIR") {
        Some(d) => {
            let d = PathBuf::from(d);
            if d.is_absolute() { d } else { root().join(d) }
        }
        // firmware/.cargo/config.toml puts it here.
        None => root().join("target/firmware"),
    }
}

pub fn qemu_version() -> Result<String, String> {
    match Command::new("qemu-system-arm").arg("--version").output() {
        Ok(out) if out.status.success() => Ok(String::from_utf8_lossy(&out.stdout).lines().next().unwrap_or("qemu-system-arm").to_string()),
        Ok(out) => Err(format!("qemu-system-arm --version failed ({})", out.status)),
        Err(e) => Err(format!(
            "qemu-system-arm not found ({e}): install it (Debian: `apt-get update && apt-get install -y qemu-system-arm`); \
             `cargo xtask qemu` and `hil` run the firmware on its netduinoplus2 machine (STM32F405)"
        )),
    }
}

/// Runs QEMU on the ELF, killing it after `timeout`. Returns (exit status code, stdout, stderr).
fn run_qemu(elf: &Path, timeout: Duration, extra: &[&str]) -> Result<(i32, String, String), String> {
    let mut child = Command::new("qemu-system-arm")
        .args(["-machine", QEMU_MACHINE, "-nographic"])
        .args(["-semihosting-config", "enable=on,target=native", "-icount", "shift=0"])
        .args(extra)
        .arg("-kernel")
        .arg(elf)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("cannot start qemu-system-arm: {e}"))?;
    // Drain both pipes on threads so a chatty guest cannot block on a full pipe.
    let mut out = child.stdout.take().ok_or("no stdout")?;
    let mut err = child.stderr.take().ok_or("no stderr")?;
    let out_t = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = out.read_to_string(&mut s);
        s
    });
    let err_t = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = err.read_to_string(&mut s);
        s
    });
    let start = Instant::now();
    let status = loop {
        if let Some(st) = child.try_wait().map_err(|e| e.to_string())? {
            break st;
        }
        if start.elapsed() > timeout {
            let _ = child.kill();
            let _ = child.wait();
            return Err(format!("QEMU did not finish within {} s (killed)", timeout.as_secs()));
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let stdout = out_t.join().unwrap_or_default();
    let stderr = err_t.join().unwrap_or_default();
    Ok((status.code().unwrap_or(-1), stdout, stderr))
}

/// `key = integer` lines of firmware/limits.toml (comments with `#`).
pub(crate) fn read_limits(path: &Path) -> Result<BTreeMap<String, u64>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut limits = BTreeMap::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let (k, v) = line.split_once('=').ok_or_else(|| format!("{}:{}: expected `key = value`", path.display(), n + 1))?;
        let v: u64 =
            v.trim().replace('_', "").parse().map_err(|_| format!("{}:{}: `{}` is not an integer", path.display(), n + 1, v.trim()))?;
        limits.insert(k.trim().to_string(), v);
    }
    Ok(limits)
}

pub(crate) fn limit(limits: &BTreeMap<String, u64>, key: &str) -> Result<u64, String> {
    limits.get(key).copied().ok_or_else(|| format!("firmware/limits.toml has no `{key}`"))
}

/// Key=value fields of a line (`@ticks e=0 k=3 uav0_agent=551 …`).
fn fields(line: &str) -> BTreeMap<&str, u64> {
    line.split(' ').filter_map(|f| f.split_once('=')).filter_map(|(k, v)| v.parse().ok().map(|v| (k, v))).collect()
}

fn first_difference(expected: &str, actual: &str) -> Option<String> {
    let (e, a): (Vec<&str>, Vec<&str>) = (expected.lines().collect(), actual.lines().collect());
    for i in 0..e.len().max(a.len()) {
        match (e.get(i), a.get(i)) {
            (Some(x), Some(y)) if x == y => {}
            (Some(x), Some(y)) => {
                let field = x.split(' ').zip(y.split(' ')).find(|(p, q)| p != q).map(|(p, q)| format!("host `{p}`, qemu `{q}`"));
                return Some(format!("line {}: {}", i + 1, field.unwrap_or_else(|| "different field count".into())));
            }
            (Some(x), None) => return Some(format!("line {}: missing in QEMU's trace (host: `{}`)", i + 1, &x[..x.len().min(60)])),
            (None, Some(y)) => return Some(format!("line {}: extra in QEMU's trace: `{}`", i + 1, &y[..y.len().min(60)])),
            (None, None) => {}
        }
    }
    None
}

/// Controller stages (six agents and the two shields), as the firmware names them.
const CONTROLLER_STAGES: [&str; 8] =
    ["sixdma_agent", "sixdma_shield", "uav0_agent", "uav1_agent", "uav2_agent", "uav3_agent", "beam_agent", "shield"];

struct Measured {
    numeric: &'static str,
    insn_max: u64,
    insn_mean: f64,
    insn_max_layer2_slot: u64,
    insn_max_sixdma_slot: u64,
    observe_insn_max: u64,
    plant_insn_max: u64,
    per_agent_max: BTreeMap<&'static str, u64>,
    model_ratio_min: f64,
    model_ratio_max: f64,
    /// Per stage: the model's price over QEMU's count, least and most over the slots.
    stage_ratio: BTreeMap<&'static str, (f64, f64)>,
    flash_bytes: u64,
    ram_static_bytes: u64,
    stack_bytes_peak: u64,
    weights_bytes: u64,
}

/// Builds the firmware image of `numeric` around the blobs in `weights` (plant seeds and
/// episodes from `o`), runs it on QEMU and returns its output and section sizes; an `@error`
/// or `@panic` line, or a non-zero exit, is an error. `tag` names the output file.
/// `cargo build --release` of firmware binary `bin` for `o`'s head and layout, with `extra`
/// features, around the blobs in `weights` for `numeric` (the caller adds its own env).
pub(crate) fn firmware_build(o: &QemuOptions, bin: &str, extra: &str, numeric: &str, weights: &Path) -> Command {
    let mut build = cargo();
    build.current_dir(root().join("firmware")).args(["build", "--release", "--no-default-features", "--bin", bin, "--features"]);
    // Every image serves UAVs that join and leave (`uav-presence`: it fits beside either head).
    build.arg(format!("{}-beam-head,uav-presence{},{extra}", o.beam_head, layout_feature(o)));
    // The flags, whole (they replace firmware/.cargo/config.toml's, which a build by hand
    // uses): its linker script, and the checkout's path mapped to `.`, because the core's
    // panic locations are in flash with the path cargo gives rustc. Without the map the
    // image's bytes and size depend on where the tree is cloned (16 B more in a clone under
    // /tmp than here); with it every clone links the same image.
    let remap = format!("--remap-path-prefix={}=.", root().display());
    build.env_remove("RUSTFLAGS").env("CARGO_ENCODED_RUSTFLAGS", ["-C", "link-arg=-Tlink.x", &remap].join("\x1f"));
    build.env("SIXDMA_FW_WEIGHTS", weights).env("SIXDMA_FW_NUMERIC", numeric);
    build
}

/// The observation layout's firmware feature, with its leading comma (none for layout 2).
pub(crate) fn layout_feature(o: &QemuOptions) -> &'static str {
    match (o.uav_stations, o.beam_correlation) {
        (true, _) => ",uav-stations",
        (false, true) => ",beam-correlation",
        (false, false) => "",
    }
}

fn firmware_on_qemu(o: &QemuOptions, numeric: &str, weights: &Path, work: &Path, tag: &str) -> Result<(String, ElfSizes), String> {
    let (seed, episodes) = (o.seed.to_string(), o.episodes.to_string());
    let mut build = firmware_build(o, "sixdma-firmware", "plant", numeric, weights);
    build
        .env("SIXDMA_FW_SEED", &seed)
        .env("SIXDMA_FW_EPISODES", &episodes)
        .env("SIXDMA_FW_TRAFFIC", if o.traffic { "1" } else { "0" })
        .env("SIXDMA_FW_TARGETS", o.targets.as_deref().unwrap_or(""))
        .env("SIXDMA_FW_PMAX_MW", o.pmax_mw.as_deref().unwrap_or(""));
    run(&format!("build firmware ({tag}) for {FIRMWARE_TARGET}"), build)?;
    let elf = target_dir().join(FIRMWARE_TARGET).join("release/sixdma-firmware");
    let elf_bytes = std::fs::read(&elf).map_err(|e| format!("{}: {e}", elf.display()))?;
    let sizes = elf_sizes(&elf_bytes)?;
    let listing: Vec<String> = sizes.sections.iter().map(|(n, a, sz)| format!("{n}@{a:#x}={sz}")).collect();
    eprintln!("xtask: {tag} ELF sections: {}", listing.join(" "));

    eprintln!("xtask: qemu-system-arm -machine {QEMU_MACHINE} -icount shift=0 ({tag})");
    let (code, stdout, stderr) = run_qemu(&elf, Duration::from_secs(o.timeout_s), &[])?;
    std::fs::write(work.join(format!("qemu-{tag}.out")), &stdout).map_err(|e| e.to_string())?;
    if let Some(l) = stdout.lines().chain(stderr.lines()).find(|l| l.starts_with("@error") || l.starts_with("@panic")) {
        return Err(format!("firmware ({tag}): {l}"));
    }
    if code != 0 {
        return Err(format!("firmware ({tag}) exited with status {code}; stderr: {}", stderr.trim()));
    }
    if let Some(top) = o.profile {
        let slots = stdout.lines().filter(|l| l.starts_with("@ticks")).count() as u64;
        profile_run(o, &elf, &elf_bytes, work, tag, (top, slots))?;
    }
    Ok((stdout, sizes))
}

/// `--profile`: the image once more under QEMU's block log, and its functions by instructions
/// (`crate::profile`). The log (about 300 MB per episode) is removed after it is read.
fn profile_run(o: &QemuOptions, elf: &Path, elf_bytes: &[u8], work: &Path, tag: &str, (top, slots): (usize, u64)) -> Result<(), String> {
    let log = work.join(format!("qemu-{tag}.exec.log"));
    let log_s = log.to_string_lossy().into_owned();
    eprintln!("xtask: {tag}: profiling (qemu-system-arm -d in_asm,exec,nochain -D {log_s})");
    let (code, _, stderr) = run_qemu(elf, Duration::from_secs(o.timeout_s * 10), &["-d", "in_asm,exec,nochain", "-D", &log_s])?;
    if code != 0 {
        return Err(format!("firmware ({tag}, profiled) exited with status {code}; stderr: {}", stderr.trim()));
    }
    let starts = crate::profile::functions(elf_bytes)?;
    let file = std::fs::File::open(&log).map_err(|e| format!("{}: {e}", log.display()))?;
    // SIXDMA_PROFILE_FROM=symbol: count from that function's first block on.
    let from = std::env::var("SIXDMA_PROFILE_FROM").ok();
    let rows = crate::profile::profile(std::io::BufReader::new(file), &starts, from.as_deref())?;
    let _ = std::fs::remove_file(&log);
    println!("\n{tag} image: instructions by function over the whole run (boot, plant, trace and {slots} slots)");
    for line in crate::profile::table(&rows, slots, top) {
        println!("{line}");
    }
    Ok(())
}

/// The refused-blob path on the device: the f32 image built around `good` with one byte of
/// its beam blob flipped must boot into safe mode (an `@safe-mode` line naming the blob), run
/// without a panic, and write the host's safe-mode trace (`firmware-sim run --fault bad-blob`)
/// line for line. Returns the safe mode's most instructions in one slot.
fn qemu_safe_mode(o: &QemuOptions, good: &Path, work: &Path) -> Result<u64, String> {
    let bad = work.join("weights-bad-blob");
    std::fs::create_dir_all(&bad).map_err(|e| format!("{}: {e}", bad.display()))?;
    for name in ["uav0.blob", "uav1.blob", "uav2.blob", "uav3.blob", "beam.blob", "sixdma.blob"] {
        let mut bytes = std::fs::read(good.join(name)).map_err(|e| format!("{}: {e}", good.join(name).display()))?;
        if name == "beam.blob" {
            let at = bytes.len() / 2;
            bytes[at] ^= 0x01;
        }
        std::fs::write(bad.join(name), bytes).map_err(|e| format!("{}: {e}", bad.join(name).display()))?;
    }
    let host_trace = work.join("host-safe-mode.trace");
    let (seed, episodes) = (o.seed.to_string(), o.episodes.to_string());
    let good_s = good.to_string_lossy().into_owned();
    let mut cmd = sim_command(&[
        "run",
        "--numeric",
        "f32",
        "--weights",
        &good_s,
        "--seed",
        &seed,
        "--episodes",
        &episodes,
        "--no-latency",
        "--fault",
        "bad-blob",
    ]);
    let host_cost = work.join("host-safe-mode.cost");
    cmd.arg("--trace").arg(&host_trace).arg("--cost-out").arg(&host_cost);
    instance_args(o, &mut cmd);
    eprintln!("xtask: host firmware-sim (safe mode: --fault bad-blob, seeds {seed}.., {episodes} episodes)");
    let out = cmd.output().map_err(|e| format!("firmware-sim: {e}"))?;
    if !matches!(out.status.code(), Some(0 | 1)) || !host_trace.exists() {
        return Err(format!("firmware-sim (safe mode) failed ({}): {}", out.status, String::from_utf8_lossy(&out.stderr).trim()));
    }
    let (stdout, _) = firmware_on_qemu(o, "f32", &bad, work, "safe-mode")?;
    let why =
        stdout.lines().find(|l| l.starts_with("@safe-mode")).ok_or("safe mode: the image with a flipped byte did not refuse its blob")?;
    if !why.contains("beam") {
        return Err(format!("safe mode: the refusal does not name the beam blob: {why}"));
    }
    let lines = trace_against_host("safe-mode", &host_trace, &stdout, work)?;
    eprintln!("xtask: safe-mode trace: QEMU == host, {lines} lines ({})", why.trim_start_matches('@'));
    // The cost model prices safe mode too (the layer-2 shield alone): checked as above.
    let cost_text = std::fs::read_to_string(&host_cost).map_err(|e| e.to_string())?;
    let costs: Vec<BTreeMap<&str, u64>> = cost_text.lines().map(fields).collect();
    let ticks: Vec<BTreeMap<&str, u64>> = stdout.lines().filter(|l| l.starts_with("@ticks")).map(fields).collect();
    if ticks.len() != costs.len() {
        return Err(format!("safe mode: {} @ticks lines from QEMU, {} cost lines from the host", ticks.len(), costs.len()));
    }
    let mut slot_max = 0;
    let per_tick = insn_per_tick()?;
    for (t, c) in ticks.iter().zip(&costs) {
        let mut slot = 0;
        for st in CONTROLLER_STAGES {
            let measured = (t.get(st).copied().unwrap_or(0) as f64 * per_tick).round() as u64;
            slot += measured;
            price_check(st, t, measured, c.get(st).copied().unwrap_or(0))?;
        }
        slot_max = slot_max.max(slot);
    }
    Ok(slot_max)
}

/// The weights of the `numeric` image: `--weights` (a blob directory, or a run directory, whose
/// `weights/` goes to the f32 image and `weights-q16/` to the fixed one), else random ones
/// (seed 42) in that pass's own storage, written under `work`.
pub(crate) fn weights_dir(o: &QemuOptions, numeric: &str, work: &Path) -> Result<PathBuf, String> {
    let storage = if numeric == "fixed" { "q16" } else { "f32" };
    Ok(match &o.weights {
        Some(w) => {
            let w = if w.is_absolute() { w.clone() } else { root().join(w) };
            let own = w.join(if numeric == "fixed" { "weights-q16" } else { "weights" });
            if own.join("beam.blob").exists() { own } else { w }
        }
        None => {
            // An image for layout 4 gets the main job's kind of set: layout 4, one shared UAV actor.
            let stations = if o.uav_stations { "-stations" } else { "" };
            let w = work.join(format!("weights-random-{storage}-{}{stations}", o.beam_head));
            let out = w.to_string_lossy().into_owned();
            let mut args = vec!["export-random", "--out", &out, "--storage", storage, "--beam-head", &o.beam_head];
            if o.uav_stations {
                args.push("--uav-stations");
            }
            let layout = if o.uav_stations { ", layout 4, one shared UAV actor" } else { "" };
            run(&format!("random weights (seed 42, {storage} storage, {} beam head{layout}) → {out}", o.beam_head), sim_command(&args))?;
            w
        }
    })
}

/// The firmware's trace (its output without the `@` lines) against the host's file, line by
/// line; the number of lines when they are the same.
fn trace_against_host(tag: &str, host_trace: &Path, stdout: &str, work: &Path) -> Result<usize, String> {
    let qemu_trace: String = stdout.lines().filter(|l| !l.starts_with('@')).flat_map(|l| [l, "\n"]).collect();
    let host = std::fs::read_to_string(host_trace).map_err(|e| e.to_string())?;
    if let Some(d) = first_difference(&host, &qemu_trace) {
        return Err(format!("{tag} trace: QEMU differs from the host firmware-sim: {d} (outputs in {})", work.display()));
    }
    Ok(host.lines().count())
}

/// The cost model's price of stage `st` in the slot of tick line `t` against what QEMU
/// executed: never below it (±1 tick of quantisation), never above twice it (+4 000).
fn price_check(st: &str, t: &BTreeMap<&str, u64>, measured: u64, model: u64) -> Result<(), String> {
    let slack = insn_per_tick()?.ceil() as u64;
    let (e, k) = (t.get("e").unwrap_or(&0), t.get("k").unwrap_or(&0));
    if model + slack < measured {
        return Err(format!(
            "cost model underprices {st} at e={e} k={k}: model {model}, QEMU {measured} instructions (raise its price in core/src/cost.rs)"
        ));
    }
    if model > 2 * measured + 4_000 {
        return Err(format!(
            "cost model overprices {st} at e={e} k={k}: model {model}, QEMU {measured} instructions (more than 2x: recalibrate core/src/cost.rs)"
        ));
    }
    Ok(())
}

fn qemu_one(o: &QemuOptions, numeric: &'static str, work: &Path) -> Result<Measured, String> {
    let weights = weights_dir(o, numeric, work)?;
    let weights_s = weights.to_string_lossy().into_owned();
    let host_trace = work.join(format!("host-{numeric}.trace"));
    let host_cost = work.join(format!("host-{numeric}.cost"));
    let (seed, episodes) = (o.seed.to_string(), o.episodes.to_string());
    // The simulation's verdict (budget, violations) is its report's business; here it must
    // only produce the trace and the cost model, so exit 1 (a failed verdict) is accepted.
    let mut cmd =
        sim_command(&["run", "--numeric", numeric, "--weights", &weights_s, "--seed", &seed, "--episodes", &episodes, "--no-latency"]);
    cmd.arg("--trace").arg(&host_trace).arg("--cost-out").arg(&host_cost);
    instance_args(o, &mut cmd);
    eprintln!("xtask: host firmware-sim ({numeric}, seeds {seed}.., {episodes} episodes)");
    let out = cmd.output().map_err(|e| format!("firmware-sim: {e}"))?;
    if !matches!(out.status.code(), Some(0 | 1)) || !host_trace.exists() {
        return Err(format!("firmware-sim failed ({}): {}", out.status, String::from_utf8_lossy(&out.stderr).trim()));
    }

    let (stdout, sizes) = firmware_on_qemu(o, numeric, &weights, work, numeric)?;
    let (flash_bytes, ram_static_bytes) = (sizes.flash_bytes, sizes.ram_static_bytes);

    // 1. The trace, bit for bit.
    let lines = trace_against_host(numeric, &host_trace, &stdout, work)?;
    eprintln!("xtask: {numeric} trace: QEMU == host, {lines} lines");

    // 2. The instruction clock.
    let calib = stdout.lines().find(|l| l.starts_with("@calib")).map(fields).ok_or("no @calib line")?;
    let ticks = *calib.get("ticks").ok_or("@calib without ticks")?;
    let measured_per_tick = CALIB_INSN as f64 / ticks.max(1) as f64;
    let per_tick = insn_per_tick()?;
    if (measured_per_tick - per_tick).abs() > 0.01 {
        return Err(format!(
            "SysTick calibration: {measured_per_tick:.3} instructions per tick, expected {per_tick:.3} (-icount shift=0, the part's clock)"
        ));
    }
    let insn = |t: u64| (t as f64 * per_tick).round() as u64;
    // The FPU's root (core::fpu) against libm's on the device.
    let sqrt = stdout.lines().find(|l| l.starts_with("@sqrt")).map(fields).ok_or("no @sqrt line")?;
    match (sqrt.get("n"), sqrt.get("mismatches")) {
        (Some(n), Some(0)) if *n > 0 => {}
        _ => return Err(format!("{numeric}: core::fpu::sqrtf differs from libm::sqrtf on the device: {sqrt:?}")),
    }

    // The mission's pose plan (site images): instructions before the first slot.
    let plans: Vec<BTreeMap<&str, u64>> = stdout.lines().filter(|l| l.starts_with("@plan")).map(fields).collect();
    if let Some(worst) = plans.iter().filter_map(|p| p.get("ticks")).max() {
        let decisions = plans.iter().filter_map(|p| p.get("decisions")).max().copied().unwrap_or(0);
        eprintln!(
            "xtask: {numeric} mission pose plan: at most {} instructions before the first slot, {decisions} decisions planned",
            insn(*worst)
        );
    }

    // 3. Instructions per slot, against the cost model.
    let cost_text = std::fs::read_to_string(&host_cost).map_err(|e| e.to_string())?;
    let costs: Vec<BTreeMap<&str, u64>> = cost_text.lines().map(fields).collect();
    let tick_lines: Vec<BTreeMap<&str, u64>> = stdout.lines().filter(|l| l.starts_with("@ticks")).map(fields).collect();
    if tick_lines.len() != costs.len() {
        return Err(format!("{} @ticks lines from QEMU, {} cost lines from the host", tick_lines.len(), costs.len()));
    }
    let mut m = Measured {
        numeric,
        insn_max: 0,
        insn_mean: 0.0,
        insn_max_layer2_slot: 0,
        insn_max_sixdma_slot: 0,
        observe_insn_max: 0,
        plant_insn_max: 0,
        per_agent_max: BTreeMap::new(),
        model_ratio_min: f64::INFINITY,
        model_ratio_max: 0.0,
        stage_ratio: BTreeMap::new(),
        flash_bytes,
        ram_static_bytes,
        stack_bytes_peak: 0,
        weights_bytes: 0,
    };
    let mut total = 0u64;
    for (t, c) in tick_lines.iter().zip(costs.iter()) {
        let mut slot = 0;
        for st in CONTROLLER_STAGES {
            let measured = insn(*t.get(st).unwrap_or(&0));
            let model = *c.get(st).unwrap_or(&0);
            slot += measured;
            let e = m.per_agent_max.entry(st).or_insert(0);
            *e = (*e).max(measured);
            if measured == 0 && model == 0 {
                continue;
            }
            price_check(st, t, measured, model)?;
            if measured > 0 {
                let r = model as f64 / measured as f64;
                m.model_ratio_min = m.model_ratio_min.min(r);
                m.model_ratio_max = m.model_ratio_max.max(r);
                let e = m.stage_ratio.entry(st).or_insert((f64::INFINITY, 0.0));
                *e = (e.0.min(r), e.1.max(r));
            }
        }
        total += slot;
        m.insn_max = m.insn_max.max(slot);
        if t.get("sixdma_agent").copied().unwrap_or(0) > 0 {
            m.insn_max_sixdma_slot = m.insn_max_sixdma_slot.max(slot);
        } else {
            m.insn_max_layer2_slot = m.insn_max_layer2_slot.max(slot);
        }
        m.observe_insn_max = m.observe_insn_max.max(insn(*t.get("observe").unwrap_or(&0)));
        m.plant_insn_max = m.plant_insn_max.max(insn(*t.get("plant").unwrap_or(&0)));
    }
    m.insn_mean = total as f64 / tick_lines.len().max(1) as f64;
    m.stack_bytes_peak = stdout
        .lines()
        .find(|l| l.starts_with("@ram"))
        .map(fields)
        .and_then(|f| f.get("stack_bytes_peak").copied())
        .ok_or("no @ram line")?;
    // Distinct blobs only: a shared UAV actor's identical files are embedded once (firmware/build.rs).
    let mut blobs: Vec<Vec<u8>> = ["uav0", "uav1", "uav2", "uav3", "beam", "sixdma"]
        .iter()
        .map(|n| std::fs::read(weights.join(format!("{n}.blob"))).unwrap_or_default())
        .collect();
    blobs.sort();
    blobs.dedup();
    m.weights_bytes = blobs.iter().map(|b| b.len() as u64).sum();
    Ok(m)
}

/// `cargo xtask qemu [--numeric fixed|f32|both] [--episodes N] [--seed S] [--weights DIR] [--timeout-s T]`
pub fn qemu(args: &[String]) -> Result<(), String> {
    let o = parse_qemu_args(args)?;
    let version = qemu_version()?;
    eprintln!("xtask: {version}");
    let limits_path = root().join("firmware/limits.toml");
    let limits = read_limits(&limits_path)?;
    let work = target_dir().join("xtask-qemu");
    std::fs::create_dir_all(&work).map_err(|e| format!("{}: {e}", work.display()))?;
    let mut results = Vec::new();
    for numeric in &o.numerics {
        results.push(qemu_one(&o, numeric, &work)?);
    }
    let safe_mode_insn = if o.numerics.contains(&"f32") { Some(qemu_safe_mode(&o, &weights_dir(&o, "f32", &work)?, &work)?) } else { None };

    println!(
        "\ndevelopment image (controller and plant) on QEMU {QEMU_MACHINE} (STM32F405), {} episodes from seed {}, instructions by SysTick at -icount shift=0",
        o.episodes, o.seed
    );
    println!(
        "{:<8} {:>11} {:>11} {:>12} {:>14} {:>14} {:>12} {:>9} {:>9} {:>10}",
        "numeric",
        "flash_bytes",
        "ram_static",
        "stack_peak",
        "ctrl_insn_max",
        "ctrl_insn_mean",
        "6dma_slot",
        "observe",
        "plant",
        "model/qemu"
    );
    for m in &results {
        println!(
            "{:<8} {:>11} {:>11} {:>12} {:>14} {:>14.0} {:>12} {:>9} {:>9} {:>4.2}-{:.2}",
            m.numeric,
            m.flash_bytes,
            m.ram_static_bytes,
            m.stack_bytes_peak,
            m.insn_max,
            m.insn_mean,
            m.insn_max_sixdma_slot,
            m.observe_insn_max,
            m.plant_insn_max,
            m.model_ratio_min,
            m.model_ratio_max
        );
    }
    for m in &results {
        let agents: Vec<String> = m.per_agent_max.iter().map(|(k, v)| format!("{k}={v}")).collect();
        println!("{} per-stage instruction max: {} (weights {} bytes of flash)", m.numeric, agents.join(" "), m.weights_bytes);
        let ratios: Vec<String> = m.stage_ratio.iter().map(|(k, (lo, hi))| format!("{k}={lo:.2}-{hi:.2}")).collect();
        println!("{} per-stage model/qemu: {}", m.numeric, ratios.join(" "));
    }

    let mut failures = Vec::new();
    for m in &results {
        let ram = m.ram_static_bytes + m.stack_bytes_peak;
        let checks = [
            ("flash_bytes", m.flash_bytes, limit(&limits, "flash_bytes_max")?),
            ("ram_bytes (static + stack peak)", ram, limit(&limits, "ram_bytes_max")?),
            ("controller_insn_per_slot_max", m.insn_max, limit(&limits, &format!("controller_insn_per_slot_max_{}", m.numeric))?),
        ];
        for (name, value, max) in checks {
            let verdict = if value <= max { "ok" } else { "OVER" };
            println!("limit {:<6} {name:<32} {value:>9} <= {max:<9} {verdict}", m.numeric);
            if value > max {
                failures.push(format!("{} {name} {value} exceeds firmware/limits.toml's {max}", m.numeric));
            }
        }
        let goal = budget_insn()?;
        let target = if m.insn_max <= goal { "met" } else { "MISSED (reported, not enforced)" };
        println!("target {:<5} six agents + shield <= {goal} insn per slot (the budget): max {}, {target}", m.numeric, m.insn_max);
    }
    if let Some(insn) = safe_mode_insn {
        let max = limit(&limits, "controller_insn_per_slot_max_f32")?;
        let verdict = if insn <= max { "ok" } else { "OVER" };
        println!("limit f32    safe mode (beam blob refused at boot)  {insn:>9} <= {max:<9} {verdict}");
        if insn > max {
            failures.push(format!("safe mode {insn} instructions per slot exceeds firmware/limits.toml's {max}"));
        }
    }
    if failures.is_empty() {
        println!("qemu: PASS (traces identical to the host, safe mode included; cost model bounds every stage; within limits)");
        Ok(())
    } else {
        Err(failures.join("; "))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trace_difference_names_line_and_field() {
        assert_eq!(first_difference("a=1 b=2\n", "a=1 b=2\n"), None);
        let d = first_difference("k=0 a=1 b=2\n", "k=0 a=1 b=3\n").unwrap();
        assert!(d.contains("line 1") && d.contains("b=2") && d.contains("b=3"), "{d}");
        assert!(first_difference("x\ny\n", "x\n").unwrap().contains("missing"));
    }
}
