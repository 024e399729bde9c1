//! Shared by the blob targets: turns fuzz bytes into blob bytes.
//!
//! The first byte is a mode: bit 2 set means "seal" — the rest is a blob *body*, and a
//! correct header (magic, version, body length) and CRC-32 are put around it, so that the
//! fuzzer reaches the postcard body and the weight checks instead of stopping at the CRC
//! almost every time. Bits 0–1 place the blob at that byte offset from a 4-byte boundary,
//! so both the aligned and the unaligned weight paths run.

use sixdma_core::blob::{self, FORMAT_VERSION, MAGIC};

/// A header and CRC around `body`, as `blob::encode` writes them.
pub fn seal(body: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(blob::HEADER_LEN + body.len() + blob::CRC_LEN);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(body.len() as u32).to_le_bytes());
    out.extend_from_slice(body);
    let crc = blob::crc32(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

/// Blob bytes placed `offset` bytes past a 4-byte boundary.
pub struct Placed {
    words: Vec<u32>,
    offset: usize,
    len: usize,
}

impl Placed {
    pub fn new(bytes: &[u8], offset: usize) -> Self {
        let mut words = vec![0u32; (offset + bytes.len()).div_ceil(4)];
        let buf: &mut [u8] = words_as_bytes_mut(&mut words);
        buf[offset..offset + bytes.len()].copy_from_slice(bytes);
        Placed { words, offset, len: bytes.len() }
    }

    pub fn bytes(&self) -> &[u8] {
        let all = unsafe { core::slice::from_raw_parts(self.words.as_ptr().cast::<u8>(), self.words.len() * 4) };
        &all[self.offset..self.offset + self.len]
    }
}

fn words_as_bytes_mut(words: &mut [u32]) -> &mut [u8] {
    // SAFETY: u32 has no padding and any byte pattern is a valid u8.
    unsafe { core::slice::from_raw_parts_mut(words.as_mut_ptr().cast::<u8>(), words.len() * 4) }
}

/// Splits off the mode byte and builds the blob it asks for.
pub fn blob_from(mode: u8, rest: &[u8]) -> Placed {
    let offset = usize::from(mode & 3);
    if mode & 4 != 0 { Placed::new(&seal(rest), offset) } else { Placed::new(rest, offset) }
}
