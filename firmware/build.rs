//! Writes memory.x from part.toml (the part's one owner of its figures), embeds the weight
//! directory named by SIXDMA_FW_WEIGHTS (uav0.blob … uav3.blob, beam.blob, sixdma.blob; see
//! docs/weight-blob.md), and writes the build's configuration (SIXDMA_FW_NUMERIC = fixed |
//! f32; for the plant image SIXDMA_FW_SEED, SIXDMA_FW_EPISODES, …). `cargo xtask qemu` and
//! `cargo xtask hil` set them.

use std::env;
use std::fs;
use std::path::PathBuf;
use std::process::exit;

/// UAV agents of the controller build (sixdma_core::scenario::UAVS); the core checks each
/// blob's agent index and fingerprint at boot, so a wrong count fails loudly there too.
const UAVS: usize = 4;

fn fail(message: &str) -> ! {
    eprintln!("sixdma-firmware build: {message}");
    exit(1)
}

/// `key = value` lines of part.toml (`#` comments; `_` in numbers; `0x` hex; quoted strings).
fn part_value(text: &str, key: &str) -> String {
    for line in text.lines() {
        let line = line.split('#').next().unwrap_or("").trim();
        if let Some((k, v)) = line.split_once('=')
            && k.trim() == key
        {
            return v.trim().trim_matches('"').replace('_', "");
        }
    }
    fail(&format!("part.toml has no `{key}`"))
}

fn part_u64(text: &str, key: &str) -> u64 {
    let v = part_value(text, key);
    let parsed = match v.strip_prefix("0x") {
        Some(hex) => u64::from_str_radix(hex, 16),
        None => v.parse(),
    };
    parsed.unwrap_or_else(|_| fail(&format!("part.toml: `{key}` = `{v}` is not an integer")))
}

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").unwrap_or_else(|| fail("OUT_DIR is not set")));
    let part = fs::read_to_string("part.toml").unwrap_or_else(|e| fail(&format!("part.toml: {e}")));
    let memory = format!(
        "/* Written by build.rs from part.toml ({name}). The stack is the top of RAM. */\n\
         MEMORY\n{{\n  FLASH  : ORIGIN = {fo:#010x}, LENGTH = {fl}\n  RAM    : ORIGIN = {ro:#010x}, LENGTH = {rl}\n  CCMRAM : ORIGIN = {co:#010x}, LENGTH = {cl}\n}}\n",
        name = part_value(&part, "name"),
        fo = part_u64(&part, "flash_origin"),
        fl = part_u64(&part, "flash_bytes"),
        ro = part_u64(&part, "ram_origin"),
        rl = part_u64(&part, "ram_bytes"),
        co = part_u64(&part, "ccm_origin"),
        cl = part_u64(&part, "ccm_bytes"),
    );
    fs::write(out.join("memory.x"), memory).unwrap_or_else(|e| fail(&format!("memory.x: {e}")));
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=part.toml");
    println!("cargo:rerun-if-changed=build.rs");
    let part_rs = format!(
        "/// The part's core clock (part.toml `core_clock_hz`).\npub const CORE_CLOCK_HZ: u32 = {};\n\
         /// The controller's UART rate (part.toml `uart_baud`).\npub const UART_BAUD: u32 = {};\n\
         /// The cost model's cycles per instruction, in tenths (part.toml `cycles_per_insn`).\npub const CPI_TENTHS: u32 = {};\n",
        part_u64(&part, "core_clock_hz"),
        part_u64(&part, "uart_baud"),
        (part_value(&part, "cycles_per_insn").parse::<f64>().unwrap_or_else(|_| fail("part.toml: cycles_per_insn is not a number")) * 10.0)
            .round() as u32,
    );
    fs::write(out.join("part.rs"), part_rs).unwrap_or_else(|e| fail(&format!("part.rs: {e}")));

    for var in [
        "SIXDMA_FW_WEIGHTS",
        "SIXDMA_FW_NUMERIC",
        "SIXDMA_FW_SEED",
        "SIXDMA_FW_EPISODES",
        "SIXDMA_FW_TRAFFIC",
        "SIXDMA_FW_TARGETS",
        "SIXDMA_FW_PMAX_MW",
    ] {
        println!("cargo:rerun-if-env-changed={var}");
    }
    let dir = env::var_os("SIXDMA_FW_WEIGHTS")
        .map(PathBuf::from)
        .unwrap_or_else(|| fail("set SIXDMA_FW_WEIGHTS to a weight directory (uav0.blob … sixdma.blob); `cargo xtask qemu` does this"));
    let mut names: Vec<String> = (0..UAVS).map(|m| format!("uav{m}.blob")).collect();
    names.push("beam.blob".into());
    names.push("sixdma.blob".into());
    let mut bytes = Vec::new();
    for name in &names {
        let src = dir.join(name);
        println!("cargo:rerun-if-changed={}", src.display());
        let blob = fs::read(&src).unwrap_or_else(|e| fail(&format!("{}: {e}", src.display())));
        fs::write(out.join(name), &blob).unwrap_or_else(|e| fail(&format!("{}: {e}", out.join(name).display())));
        bytes.push(blob);
    }
    // A shared UAV actor (agent index 255) is one blob in every UAV slot: embedded once, the
    // M slots borrow the same bytes (the core checks each slot as for distinct blobs).
    let shared = bytes[1..UAVS].iter().all(|b| *b == bytes[0]);
    let uav_blobs = if shared {
        format!("{{ let uav = blob!(\"uav0.blob\"); [uav; {UAVS}] }}")
    } else {
        format!("[{}]", (0..UAVS).map(|m| format!("blob!(\"uav{m}.blob\")")).collect::<Vec<_>>().join(", "))
    };
    fs::write(out.join("uav_blobs.rs"), uav_blobs).unwrap_or_else(|e| fail(&format!("uav_blobs.rs: {e}")));

    let mode = match env::var("SIXDMA_FW_NUMERIC").as_deref() {
        Ok("fixed") | Err(_) => "FixedPass",
        Ok("f32") => "F32Pass",
        Ok(other) => fail(&format!("SIXDMA_FW_NUMERIC must be fixed or f32, not `{other}`")),
    };
    let seed: u64 = match env::var("SIXDMA_FW_SEED") {
        Err(_) => 42,
        Ok(s) => s.parse().unwrap_or_else(|_| fail(&format!("SIXDMA_FW_SEED must be an integer, not `{s}`"))),
    };
    let episodes: u32 = match env::var("SIXDMA_FW_EPISODES") {
        Err(_) => 1,
        Ok(s) => match s.parse() {
            Ok(n) if (1..=1000).contains(&n) => n,
            _ => fail(&format!("SIXDMA_FW_EPISODES must be an integer in 1..=1000, not `{s}`")),
        },
    };
    let traffic = match env::var("SIXDMA_FW_TRAFFIC").as_deref() {
        Err(_) | Ok("0") => false,
        Ok("1") => true,
        Ok(other) => fail(&format!("SIXDMA_FW_TRAFFIC must be 0 or 1, not `{other}`")),
    };
    // `x,y,z;x,y,z;…` (metres): the targets instead of the shipped ones (a campaign episode's
    // instance); empty or unset: the shipped ones. main.rs checks the count against J.
    let targets = match env::var("SIXDMA_FW_TARGETS").as_deref() {
        Err(_) | Ok("") => "None".to_string(),
        Ok(spec) => {
            let mut points = Vec::new();
            for p in spec.split(';') {
                let xyz: Vec<f32> = p.split(',').map(|c| c.trim().parse::<f32>()).collect::<Result<_, _>>().unwrap_or_default();
                if xyz.len() != 3 || !xyz.iter().all(|c| c.is_finite()) {
                    fail(&format!("SIXDMA_FW_TARGETS: `{p}` is not three finite numbers x,y,z"));
                }
                points.push(format!("[{:?}, {:?}, {:?}]", xyz[0], xyz[1], xyz[2]));
            }
            format!("Some(&[{}])", points.join(", "))
        }
    };
    let pmax = match env::var("SIXDMA_FW_PMAX_MW").as_deref() {
        Err(_) | Ok("") => "None".to_string(),
        Ok(v) => match v.parse::<f32>() {
            Ok(p) if p.is_finite() && p > 0.0 => format!("Some({p:?})"),
            _ => fail(&format!("SIXDMA_FW_PMAX_MW must be a positive number of mW, not `{v}`")),
        },
    };
    let config = format!(
        "/// Forward pass of this build (SIXDMA_FW_NUMERIC), fixed at compile time.\n\
         pub const PASS: sixdma_core::controller::{mode} = sixdma_core::controller::{mode};\n\
         /// The pass is Q16.16.\n\
         pub const NUMERIC_FIXED: bool = {fixed};\n\
         /// Plant seed of the episode (SIXDMA_FW_SEED).\n\
         pub const SEED: u64 = {seed};\n\
         /// Episodes to run, plant seeds SEED, SEED+1, … (SIXDMA_FW_EPISODES).\n\
         pub const EPISODES: u32 = {episodes};\n\
         /// UAVs join and leave as in `Scenario::traffic_windows` (SIXDMA_FW_TRAFFIC).\n\
         pub const TRAFFIC: bool = {traffic};\n\
         /// The targets instead of the shipped ones (SIXDMA_FW_TARGETS).\n\
         pub const TARGETS_M: Option<&[[f32; 3]]> = {targets};\n\
         /// P_max in mW instead of the shipped one (SIXDMA_FW_PMAX_MW).\n\
         pub const PMAX_MW: Option<f32> = {pmax};\n",
        fixed = mode == "FixedPass",
    );
    fs::write(out.join("config.rs"), config).unwrap_or_else(|e| fail(&format!("config.rs: {e}")));
}
