//! The ELF files the firmware builds: the section header table of a 32-bit little-endian
//! ELF, read by hand (xtask needs only cargo), for the images' flash and RAM and the
//! profiler's symbol table.

/// The section header table of a 32-bit little-endian ELF (shared by [`elf_sizes`] and
/// `crate::profile::functions`).
pub struct SectionTable<'a> {
    bytes: &'a [u8],
    offset: usize,
    entry_size: usize,
    /// Number of sections.
    pub count: usize,
    /// Index of the section that holds the section names.
    pub names: usize,
}

impl<'a> SectionTable<'a> {
    /// The table of `bytes`, or why it is not one.
    pub fn of(bytes: &'a [u8]) -> Result<Self, String> {
        if bytes.get(0..4) != Some(b"\x7fELF".as_slice()) || bytes.get(4) != Some(&1) || bytes.get(5) != Some(&1) {
            return Err("not a 32-bit little-endian ELF".into());
        }
        let t = SectionTable { bytes, offset: 0, entry_size: 0, count: 0, names: 0 };
        let bad = || "truncated ELF section table".to_string();
        Ok(SectionTable {
            offset: t.u32_at(0x20).ok_or_else(bad)?,
            entry_size: t.u16_at(0x2E).ok_or_else(bad)?,
            count: t.u16_at(0x30).ok_or_else(bad)?,
            names: t.u16_at(0x32).ok_or_else(bad)?,
            bytes,
        })
    }

    fn u16_at(&self, o: usize) -> Option<usize> {
        self.bytes.get(o..o + 2).map(|b| u16::from_le_bytes([b[0], b[1]]) as usize)
    }

    /// The little-endian u32 at byte `o` of the file.
    pub fn u32_at(&self, o: usize) -> Option<usize> {
        self.bytes.get(o..o + 4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
    }

    /// The 32-bit word at byte `field` of section header `i`.
    pub fn field(&self, i: usize, field: usize) -> Result<usize, String> {
        self.u32_at(self.offset + i * self.entry_size + field).ok_or_else(|| "truncated ELF section table".to_string())
    }
}

/// Allocated sections of a 32-bit little-endian ELF.
pub struct ElfSizes {
    /// Every allocated section with contents (code, read-only data, the .data image).
    pub flash_bytes: u64,
    /// Every allocated section placed at 0x2000_0000 and above (.data, .bss, .uninit).
    pub ram_static_bytes: u64,
    /// (name, address, size) of each allocated section.
    pub sections: Vec<(String, u64, u64)>,
}

pub fn elf_sizes(bytes: &[u8]) -> Result<ElfSizes, String> {
    let table = SectionTable::of(bytes)?;
    let (shnum, sh) = (table.count, |i: usize, field: usize| table.field(i, field).map(|v| v as u64));
    let strtab = sh(table.names, 0x10)? as usize;
    let name_of = |off: usize| {
        let start = strtab + off;
        let end = bytes.get(start..).and_then(|s| s.iter().position(|b| *b == 0)).map(|n| start + n).unwrap_or(start);
        String::from_utf8_lossy(bytes.get(start..end).unwrap_or(b"")).into_owned()
    };
    const SHF_ALLOC: u64 = 2;
    const SHT_NOBITS: u64 = 8;
    let (mut flash, mut ram) = (0, 0);
    let mut sections = Vec::new();
    for i in 0..shnum {
        let (name, kind, flags, addr, size) = (sh(i, 0)?, sh(i, 4)?, sh(i, 8)?, sh(i, 0x0C)?, sh(i, 0x14)?);
        if flags & SHF_ALLOC == 0 || size == 0 {
            continue;
        }
        if kind != SHT_NOBITS {
            flash += size;
        }
        if addr >= 0x2000_0000 {
            ram += size;
        }
        sections.push((name_of(name as usize), addr, size));
    }
    Ok(ElfSizes { flash_bytes: flash, ram_static_bytes: ram, sections })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hand-built ELF32 with .text (flash), .data (RAM, with contents), .bss (RAM, no bits)
    /// and a debug section (not allocated).
    fn elf() -> Vec<u8> {
        let names = b"\0.text\0.data\0.bss\0.debug\0.shstrtab\0";
        let mut b = vec![0u8; 52];
        b[0..4].copy_from_slice(b"\x7fELF");
        b[4] = 1;
        b[5] = 1;
        let strtab_off = b.len();
        b.extend_from_slice(names);
        let shoff = b.len();
        b[0x20..0x24].copy_from_slice(&(shoff as u32).to_le_bytes());
        b[0x2E..0x30].copy_from_slice(&40u16.to_le_bytes());
        b[0x30..0x32].copy_from_slice(&6u16.to_le_bytes());
        b[0x32..0x34].copy_from_slice(&5u16.to_le_bytes());
        // (name offset, type, flags, addr, offset, size)
        let sections: [(u32, u32, u32, u32, u32, u32); 6] = [
            (0, 0, 0, 0, 0, 0),
            (1, 1, 2 | 4, 0x400, 0, 1000),
            (7, 1, 2 | 1, 0x2000_0000, 0, 24),
            (13, 8, 2 | 1, 0x2000_0018, 0, 500),
            (18, 1, 0, 0, 0, 7777),
            (25, 3, 0, 0, strtab_off as u32, names.len() as u32),
        ];
        for (name, kind, flags, addr, off, size) in sections {
            let mut h = [0u8; 40];
            for (i, v) in [name, kind, flags, addr, off, size].iter().enumerate() {
                h[4 * i..4 * i + 4].copy_from_slice(&v.to_le_bytes());
            }
            b.extend_from_slice(&h);
        }
        b
    }

    #[test]
    fn elf_sizes_count_flash_and_ram_sections() {
        let s = elf_sizes(&elf()).unwrap();
        assert_eq!(s.flash_bytes, 1000 + 24, ".text and the .data image");
        assert_eq!(s.ram_static_bytes, 24 + 500, ".data and .bss");
        let names: Vec<&str> = s.sections.iter().map(|(n, _, _)| n.as_str()).collect();
        assert_eq!(names, [".text", ".data", ".bss"]);
        assert!(elf_sizes(b"not an elf").is_err());
        assert!(elf_sizes(&elf()[..60]).is_err(), "truncated section table");
    }
}
