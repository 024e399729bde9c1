//! `cargo xtask hil`: the controller-only image (`sixdma-controller`, the one you flash) on
//! QEMU's STM32F405, driven over its USART1 by the host's plant and fault injector
//! (`firmware-sim hil`), its trace against the host's own run bit for bit, its flash, RAM
//! and worst slot against firmware/limits.toml and the part.

use std::collections::BTreeMap;
use std::path::Path;

use crate::elf::elf_sizes;
use crate::firmware::{
    QEMU_MACHINE, QemuOptions, firmware_build, instance_args, layout_feature, limit, parse_qemu_args, part_number, qemu_version,
    read_limits, read_part, sim_command, target_dir, weights_dir,
};
use crate::{root, run};

const FIRMWARE_TARGET: &str = "thumbv7em-none-eabihf";

/// Options `firmware-sim hil` takes as they are (the rest are `cargo xtask qemu`'s).
const PASSED_WITH_VALUE: [&str; 5] = ["--fault", "--fault-seed", "--fault-schedule", "--replay-campaign", "--link-fault"];
const PASSED_FLAGS: [&str; 2] = ["--presence", "--malformed"];

/// Builds the controller-only image of `numeric` around `weights` (QEMU's timer clock).
fn build_image(o: &QemuOptions, numeric: &str, weights: &Path) -> Result<std::path::PathBuf, String> {
    let build = firmware_build(o, "sixdma-controller", "qemu", numeric, weights);
    run(&format!("build the controller-only image ({numeric}, {} head{})", o.beam_head, layout_feature(o)), build)?;
    Ok(target_dir().join(FIRMWARE_TARGET).join("release/sixdma-controller"))
}

/// Key=value fields of firmware-sim's `@hil` line.
fn at_hil(stdout: &str) -> Result<BTreeMap<String, u64>, String> {
    let line = stdout.lines().find(|l| l.starts_with("@hil ")).ok_or("firmware-sim hil printed no @hil line")?;
    Ok(line.split(' ').filter_map(|f| f.split_once('=')).filter_map(|(k, v)| Some((k.to_string(), v.parse().ok()?))).collect())
}

/// `cargo xtask hil [qemu options] [--fault K …] [--fault-schedule S] [--replay-campaign S:E [--presence]] [--malformed]`.
pub fn hil(args: &[String]) -> Result<(), String> {
    let (mut passed, mut rest) = (Vec::new(), Vec::new());
    let mut it = args.iter();
    while let Some(a) = it.next() {
        if PASSED_WITH_VALUE.contains(&a.as_str()) {
            passed.push(a.clone());
            passed.push(it.next().cloned().ok_or_else(|| format!("{a} needs a value"))?);
        } else if PASSED_FLAGS.contains(&a.as_str()) {
            passed.push(a.clone());
        } else {
            rest.push(a.clone());
        }
    }
    let o = parse_qemu_args(&rest)?;
    // Faults on the sensors, the positioner or the link (a campaign episode has its own).
    let faulty = passed.iter().any(|a| matches!(a.as_str(), "--fault" | "--fault-schedule" | "--replay-campaign" | "--link-fault"));
    if o.profile.is_some() {
        return Err("--profile is `cargo xtask qemu`'s (the development image)".into());
    }
    eprintln!("xtask: {}", qemu_version()?);
    let limits = read_limits(&root().join("firmware/limits.toml"))?;
    let part = read_part()?;
    let part_flash = part_number(&part, "flash_bytes")? as u64;
    let part_ram = part_number(&part, "ram_bytes")? as u64;
    let work = target_dir().join("xtask-hil");
    std::fs::create_dir_all(&work).map_err(|e| format!("{}: {e}", work.display()))?;
    let mut failures = Vec::new();
    let mut rows = Vec::new();
    for numeric in &o.numerics {
        let weights = weights_dir(&o, numeric, &work)?;
        let elf = build_image(&o, numeric, &weights)?;
        let bytes = std::fs::read(&elf).map_err(|e| format!("{}: {e}", elf.display()))?;
        let sizes = elf_sizes(&bytes)?;
        let (elf_s, weights_s) = (elf.to_string_lossy().into_owned(), weights.to_string_lossy().into_owned());
        let (seed, episodes, timeout) = (o.seed.to_string(), o.episodes.to_string(), o.timeout_s.to_string());
        let mut cmd = sim_command(&[
            "hil",
            "--elf",
            &elf_s,
            "--weights",
            &weights_s,
            "--numeric",
            numeric,
            "--seed",
            &seed,
            "--episodes",
            &episodes,
            "--timeout-s",
            &timeout,
        ]);
        instance_args(&o, &mut cmd);
        cmd.args(&passed);
        eprintln!("xtask: firmware-sim hil ({numeric}): the plant here, the controller on QEMU {QEMU_MACHINE} over USART1");
        let out = cmd.output().map_err(|e| format!("firmware-sim hil: {e}"))?;
        let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
        print!("{}", stdout.lines().filter(|l| !l.starts_with('@')).flat_map(|l| [l, "\n"]).collect::<String>());
        std::fs::write(work.join(format!("hil-{numeric}.out")), &stdout).map_err(|e| e.to_string())?;
        if !out.status.success() {
            return Err(format!("firmware-sim hil ({numeric}) failed ({}): {}", out.status, String::from_utf8_lossy(&out.stderr).trim()));
        }
        let f = at_hil(&stdout)?;
        let get = |k: &str| f.get(k).copied().ok_or_else(|| format!("@hil line without {k}"));
        let ram = sizes.ram_static_bytes + get("stack_bytes_peak")?;
        let worst = get("worst_insn")?;
        rows.push((numeric.to_string(), sizes.flash_bytes, ram, worst, get("compute_insn")?, get("overruns")?));
        // Fault-free, each numeric has its headroom guard; under faults the budget itself
        // (limits.toml).
        let slot_key =
            if faulty { "controller_insn_per_slot_max_faults".to_string() } else { format!("controller_insn_per_slot_max_{numeric}") };
        let checks = [
            ("flash_bytes", sizes.flash_bytes, limit(&limits, "flash_bytes_max")?),
            ("ram_bytes (static + stack peak)", ram, limit(&limits, "ram_bytes_max")?),
            (
                if faulty { "controller_insn_per_slot_max (faults)" } else { "controller_insn_per_slot_max" },
                worst,
                limit(&limits, &slot_key)?,
            ),
        ];
        for (name, value, max) in checks {
            let verdict = if value <= max { "ok" } else { "OVER" };
            println!("limit {numeric:<6} {name:<38} {value:>9} <= {max:<9} {verdict}");
            if value > max {
                failures.push(format!("{numeric} {name} {value} exceeds firmware/limits.toml's {max}"));
            }
        }
    }
    println!(
        "\ncontroller-only image on QEMU {QEMU_MACHINE} (STM32F405RG: {part_flash} B flash, {part_ram} B SRAM), the plant over USART1"
    );
    println!(
        "{:<8} {:>11} {:>7} {:>10} {:>7} {:>14} {:>17} {:>9}",
        "numeric", "flash_bytes", "flash%", "ram_bytes", "ram%", "ctrl_insn_max", "compute_insn_max", "overruns"
    );
    for (numeric, flash, ram, worst, compute, overruns) in &rows {
        println!(
            "{numeric:<8} {flash:>11} {:>6.1}% {ram:>10} {:>6.1}% {worst:>14} {compute:>17} {overruns:>9}",
            100.0 * *flash as f64 / part_flash as f64,
            100.0 * *ram as f64 / part_ram as f64
        );
    }
    if failures.is_empty() {
        println!("hil: PASS (traces identical to the host's over the UART; cost model bounds every stage; within limits)");
        Ok(())
    } else {
        Err(failures.join("; "))
    }
}
