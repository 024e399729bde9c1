//! What both images share: the board ([`board`]), the embedded weight blobs, the build's
//! configuration, the per-stage tick probe and the stack's high-water mark.
#![no_std]

pub mod board;

use cortex_m::peripheral::SYST;
use sixdma_core::controller::{STAGES, SlotHooks, Stage, WeightBlobs};

/// The build's configuration (build.rs, from `cargo xtask qemu` / `hil`): the forward pass,
/// and the plant image's seeds, episodes and instance.
pub mod config {
    include!(concat!(env!("OUT_DIR"), "/config.rs"));
}

/// 4-byte alignment for `include_bytes!`: aligned blobs take the actors' fast path
/// (docs/weight-blob.md).
#[repr(C, align(4))]
struct Aligned<T: ?Sized>(T);

macro_rules! blob {
    ($name:literal) => {{
        static BLOB: &Aligned<[u8]> = &Aligned(*include_bytes!(concat!(env!("OUT_DIR"), "/", $name)));
        &BLOB.0
    }};
}

/// The weight blobs embedded at build time (SIXDMA_FW_WEIGHTS), read in place from flash.
pub fn weight_blobs() -> WeightBlobs<'static> {
    WeightBlobs {
        // A shared UAV actor's four files are byte-identical: build.rs then embeds uav0.blob once.
        uav: include!(concat!(env!("OUT_DIR"), "/uav_blobs.rs")),
        beam: blob!("beam.blob"),
        sixdma: blob!("sixdma.blob"),
    }
}

/// SysTick ticks (core clocks) per stage of one slot.
pub struct TickProbe {
    start: [u32; STAGES],
    /// Ticks per [`Stage::index`].
    pub ticks: [u32; STAGES],
}

impl TickProbe {
    /// Every stage at zero.
    pub const fn new() -> Self {
        TickProbe { start: [0; STAGES], ticks: [0; STAGES] }
    }
}

impl Default for TickProbe {
    fn default() -> Self {
        Self::new()
    }
}

impl SlotHooks for TickProbe {
    fn enter(&mut self, stage: Stage) {
        self.start[stage.index()] = SYST::get_current();
    }
    fn exit(&mut self, stage: Stage) {
        // SysTick counts down through 24 bits.
        let now = SYST::get_current();
        let i = stage.index();
        self.ticks[i] = self.ticks[i].wrapping_add(self.start[i].wrapping_sub(now) & 0x00FF_FFFF);
    }
}

/// SysTick ticks from `earlier` (a [`SYST::get_current`] reading) to now.
pub fn ticks_since(earlier: u32) -> u32 {
    earlier.wrapping_sub(SYST::get_current()) & 0x00FF_FFFF
}

/// `n` iterations of `subs; bne`: exactly 2n instructions (the SysTick calibration).
pub fn spin(n: u32) {
    // SAFETY: a register-only countdown loop; touches no memory, no stack.
    unsafe { core::arch::asm!("1:", "subs {0}, #1", "bne 1b", inout(reg) n => _, options(nomem, nostack)) };
}

const STACK_PAINT: u32 = 0x5AD3_A5C3;

unsafe extern "C" {
    /// End of .data/.bss (cortex-m-rt): the lowest address the stack may reach.
    static mut _stack_end: u32;
    /// Top of RAM: the initial stack pointer.
    static mut _stack_start: u32;
}

fn stack_bounds() -> (usize, usize) {
    (&raw const _stack_end as usize, &raw const _stack_start as usize)
}

/// Fills the unused stack below the current frame (with 256 bytes of slack) with a pattern.
pub fn paint_stack() {
    let (low, _) = stack_bounds();
    let sp = cortex_m::register::msp::read() as usize;
    let mut p = low;
    while p + 4 <= sp.saturating_sub(256) {
        // SAFETY: [low, sp - 256) is RAM between the statics and the live stack; nothing
        // else owns it (no heap, no other threads, interrupts not yet enabled).
        unsafe { core::ptr::write_volatile(p as *mut u32, STACK_PAINT) };
        p += 4;
    }
}

/// Bytes of stack ever used: from the top down to the lowest word no longer painted.
pub fn stack_bytes_peak() -> usize {
    let (low, high) = stack_bounds();
    let mut p = low;
    // SAFETY: reads of RAM in [low, high), which is always mapped.
    while p < high && unsafe { core::ptr::read_volatile(p as *const u32) } == STACK_PAINT {
        p += 4;
    }
    high - p
}
