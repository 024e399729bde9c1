//! FNV-1a 64, the one hash of the crate: the blob fingerprint of the sizes
//! ([`crate::fingerprint`]), the trace's `end` line ([`crate::controller::TraceWriter`]) and
//! the plant's episode hash ([`crate::env::Env::trace_hash`]). Not cryptographic: it tells
//! runs, layouts and traces apart, bit for bit, on every machine.

/// FNV-1a 64 offset basis.
pub const FNV1A64_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
/// FNV-1a 64 prime.
pub const FNV1A64_PRIME: u64 = 0x0000_0100_0000_01b3;

/// Running FNV-1a 64 state. Usable in `const` contexts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Fnv1a64(u64);

impl Default for Fnv1a64 {
    fn default() -> Self {
        Self::new()
    }
}

impl Fnv1a64 {
    /// The empty hash (the offset basis).
    pub const fn new() -> Self {
        Self(FNV1A64_OFFSET)
    }
    /// Continues from a given state (e.g. the offset basis mixed with a seed).
    pub const fn with_state(state: u64) -> Self {
        Self(state)
    }
    /// Hashes `bytes`, one at a time: `h ^= b; h *= prime`.
    pub const fn write(&mut self, bytes: &[u8]) {
        let mut i = 0;
        while i < bytes.len() {
            self.0 ^= bytes[i] as u64;
            self.0 = self.0.wrapping_mul(FNV1A64_PRIME);
            i += 1;
        }
    }
    /// Hashes a word as its four little-endian bytes (the same on every machine).
    pub const fn write_u32(&mut self, word: u32) {
        self.write(&word.to_le_bytes());
    }
    /// The hash of everything written so far.
    pub const fn finish(&self) -> u64 {
        self.0
    }
}

/// FNV-1a 64 of `bytes`.
pub const fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h = Fnv1a64::new();
    h.write(bytes);
    h.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Published FNV-1a 64 test vectors.
    #[test]
    fn matches_the_reference_vectors() {
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a64(b"foobar"), 0x8594_4171_f739_67e8);
        let mut h = Fnv1a64::new();
        h.write(b"foo");
        h.write(b"bar");
        assert_eq!(h.finish(), fnv1a64(b"foobar"), "incremental = one shot");
        let mut w = Fnv1a64::new();
        w.write_u32(u32::from_le_bytes(*b"foob"));
        w.write(b"ar");
        assert_eq!(w.finish(), fnv1a64(b"foobar"), "words are little-endian");
    }
}
