//! Which UAVs are in the system this slot (issue 23): a UAV joins at one slot and leaves at
//! another ([`crate::scenario::Scenario::uav_window_slots`]). An absent UAV gets no beam,
//! counts in no rate or reward, is in no spacing check, and appears in the observations only
//! as zeros. M stays the compiled maximum; flash and RAM stay sized for it.

use crate::sizes::UAVS;

/// A set of UAV indices `< M`, one bit each.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ActiveUavs(u8);

const _: () = assert!(UAVS <= 8, "ActiveUavs holds at most 8 UAVs");

/// Why an active set was refused at the API.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ActiveError {
    /// An index listed twice.
    Duplicate(usize),
    /// An index ≥ M.
    OutOfRange(usize),
}

impl core::fmt::Display for ActiveError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ActiveError::Duplicate(m) => write!(f, "UAV {m} is listed twice in the active set"),
            ActiveError::OutOfRange(m) => write!(f, "UAV index {m} is out of range: the build serves M = {UAVS} UAVs (0..{UAVS})"),
        }
    }
}

impl ActiveUavs {
    /// Every UAV of the build.
    pub const ALL: Self = Self(((1u16 << UAVS) - 1) as u8);
    /// No UAV: the beams serve sensing alone.
    pub const NONE: Self = Self(0);

    /// The first `k` UAVs (all of them for `k ≥ M`).
    pub fn first(k: usize) -> Self {
        Self(((1u16 << k.min(UAVS)) - 1) as u8)
    }
    /// The set of `indices`; an index listed twice or `≥ M` is an error.
    pub fn from_indices(indices: &[usize]) -> Result<Self, ActiveError> {
        let mut bits = 0u8;
        for &m in indices {
            if m >= UAVS {
                return Err(ActiveError::OutOfRange(m));
            }
            if bits & (1 << m) != 0 {
                return Err(ActiveError::Duplicate(m));
            }
            bits |= 1 << m;
        }
        Ok(Self(bits))
    }
    /// The set of bit mask `bits` (bit m: UAV m); a bit at or above M is an error.
    pub fn from_bits(bits: u8) -> Result<Self, ActiveError> {
        match (0..8).find(|&m| bits & (1 << m) != 0 && m >= UAVS) {
            Some(m) => Err(ActiveError::OutOfRange(m)),
            None => Ok(Self(bits)),
        }
    }
    /// The bit mask (bit m: UAV m).
    pub const fn bits(self) -> u8 {
        self.0
    }
    /// This set without the UAVs of bit mask `bits`.
    pub fn without(self, bits: u8) -> Self {
        Self(self.0 & !bits)
    }
    /// Whether UAV `m` is in the set.
    pub fn contains(self, m: usize) -> bool {
        m < UAVS && self.0 & (1 << m) != 0
    }
    /// How many UAVs are in the set.
    pub fn count(self) -> usize {
        self.0.count_ones() as usize
    }
    /// Whether every UAV of the build is in the set.
    pub fn is_all(self) -> bool {
        self == Self::ALL
    }
    /// The set's members' entries of `values`, packed at the front, and how many there are
    /// (the shields and checks run on `&packed[..n]`).
    pub fn pack<T: Copy>(self, values: &[T; UAVS]) -> ([T; UAVS], usize) {
        let mut out = *values;
        let mut n = 0;
        for (m, v) in values.iter().enumerate() {
            if self.contains(m) {
                out[n] = *v;
                n += 1;
            }
        }
        (out, n)
    }
    /// The inverse of [`ActiveUavs::pack`]: the first `count()` entries of `packed` written
    /// back to the members' places of `values`; the others keep theirs.
    pub fn unpack<T: Copy>(self, packed: &[T; UAVS], values: &mut [T; UAVS]) {
        let mut n = 0;
        for (m, v) in values.iter_mut().enumerate() {
            if self.contains(m) {
                *v = packed[n];
                n += 1;
            }
        }
    }
}

impl Default for ActiveUavs {
    fn default() -> Self {
        Self::ALL
    }
}
