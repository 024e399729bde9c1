//! The part's figures, read from firmware/part.toml (their one owner): the cost model's
//! clock and CPI, the images' flash and RAM, the HIL's tick-to-instruction rate.

/// firmware/part.toml, compiled in.
pub const PART_TOML: &str = include_str!("../../firmware/part.toml");

/// The figures the simulation uses.
#[derive(Clone, Debug, PartialEq)]
pub struct Part {
    /// The part's name.
    pub name: String,
    /// Core clock (Hz).
    pub core_clock_hz: f64,
    /// The cost model's cycles per instruction.
    pub cycles_per_insn: f64,
    /// Flash (bytes).
    pub flash_bytes: u64,
    /// SRAM for .data, .bss and the stack (bytes).
    pub ram_bytes: u64,
}

/// The value of `key` in `text` (`key = value` lines, `#` comments, `_` in numbers).
pub fn value<'t>(text: &'t str, key: &str) -> Option<&'t str> {
    text.lines().find_map(|line| {
        let line = line.split('#').next()?.trim();
        let (k, v) = line.split_once('=')?;
        (k.trim() == key).then(|| v.trim().trim_matches('"'))
    })
}

fn number(text: &str, key: &str) -> Result<f64, String> {
    let v = value(text, key).ok_or_else(|| format!("part.toml has no `{key}`"))?.replace('_', "");
    let parsed = match v.strip_prefix("0x") {
        Some(hex) => u64::from_str_radix(hex, 16).map(|n| n as f64).ok(),
        None => v.parse::<f64>().ok(),
    };
    parsed.filter(|x| x.is_finite() && *x > 0.0).ok_or_else(|| format!("part.toml: `{key}` = `{v}` is not a positive number"))
}

impl Part {
    /// The part of `text` (part.toml's form).
    pub fn parse(text: &str) -> Result<Part, String> {
        Ok(Part {
            name: value(text, "name").ok_or("part.toml has no `name`")?.to_string(),
            core_clock_hz: number(text, "core_clock_hz")?,
            cycles_per_insn: number(text, "cycles_per_insn")?,
            flash_bytes: number(text, "flash_bytes")? as u64,
            ram_bytes: number(text, "ram_bytes")? as u64,
        })
    }

    /// The shipped part (firmware/part.toml), checked by this module's tests.
    pub fn shipped() -> Part {
        Part::parse(PART_TOML).unwrap_or_else(|e| panic!("firmware/part.toml: {e}"))
    }

    /// Instructions per core-clock tick under QEMU's `-icount shift=0` (1 ns each).
    pub fn qemu_insn_per_tick(&self) -> f64 {
        1e9 / self.core_clock_hz
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_part_parses() {
        let p = Part::shipped();
        assert_eq!(p.name, "STM32F405RG");
        assert_eq!(p.core_clock_hz, 168e6);
        assert_eq!(p.cycles_per_insn, 1.5);
        assert_eq!((p.flash_bytes, p.ram_bytes), (1 << 20, 128 << 10));
    }

    #[test]
    fn a_bad_figure_is_named() {
        let e = Part::parse("name = \"x\"\ncore_clock_hz = fast\n").unwrap_err();
        assert!(e.contains("core_clock_hz"), "{e}");
        assert!(Part::parse("core_clock_hz = 1").unwrap_err().contains("name"));
    }
}
