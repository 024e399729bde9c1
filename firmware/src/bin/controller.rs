//! The image you flash: the controller alone on an STM32F405, driven over USART1 by the
//! plant (a board's sensor and actuator side, or the host under `cargo xtask hil`).
//!
//! At boot it loads the embedded blobs (refused blobs: safe mode) and sends
//! [`DeviceMessage::Ready`]; then it answers frames until reset, through
//! [`sixdma_core::wire::Responder`] (docs/integration.md has the exchange):
//! - a mission frame: validate the scenario, reset the controller's state, plan the mission
//!   (outside every slot's budget);
//! - a slot frame: the slot's compute and its budget timer start; on a 6DMA slot the pose
//!   decision goes back and the timer pauses until the after-move frame; the layer-2
//!   decision goes back with the slot's stage ticks and whether the budget ran out;
//! - anything refused: a refusal with its error code; nothing in the frame is acted on.
#![no_std]
#![no_main]

use cortex_m::peripheral::{Peripherals, SCB, SYST};
use cortex_m_rt::entry;
use sixdma_core::controller::{Controller, STAGES};
use sixdma_core::wire::{self, DeviceClock, DeviceMessage, ENCODED_BYTES_MAX, FrameReader, Pushed, Ready, Refusal, Responder, WireError};
use sixdma_firmware::board::{BUDGET_TIMER_TICKS, Board};
use sixdma_firmware::config::{NUMERIC_FIXED, PASS};
use sixdma_firmware::{TickProbe, paint_stack, stack_bytes_peak, weight_blobs};

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    // The core does not panic on any input; should it, the part restarts and the plant sees
    // a fresh Ready frame.
    SCB::sys_reset()
}

/// SysTick for the stages, TIM2 for the budget.
struct BoardClock<'b> {
    board: &'b Board,
    /// The budget timer's count while paused.
    paused_count: u32,
}

impl DeviceClock for BoardClock<'_> {
    type Probe = TickProbe;
    fn probe(&mut self) -> TickProbe {
        TickProbe::new()
    }
    fn stage_ticks(probe: &TickProbe) -> [u32; STAGES] {
        probe.ticks
    }
    fn now(&mut self) -> u32 {
        // SysTick counts down; the clock counts up.
        0u32.wrapping_sub(SYST::get_current()) & 0x00FF_FFFF
    }
    fn start_budget(&mut self) {
        self.board.start_budget();
    }
    fn pause_budget(&mut self) {
        self.paused_count = self.board.pause_budget();
    }
    fn resume_budget(&mut self) {
        self.board.resume_budget(self.paused_count);
    }
    fn budget_expired(&mut self) -> bool {
        self.board.budget_expired()
    }
    fn stack_bytes_peak(&mut self) -> u32 {
        stack_bytes_peak() as u32
    }
}

fn send(board: &Board, seq: u32, message: &DeviceMessage) {
    let mut out = [0u8; ENCODED_BYTES_MAX];
    // Every reply fits (sixdma_core::wire's tests); one that did not goes out as a refusal.
    let n = wire::encode(seq, message, &mut out)
        .or_else(|| wire::encode(seq, &DeviceMessage::Refused(Refusal { error: WireError::Oversized, seq }), &mut out))
        .unwrap_or(0);
    board.write(&out[..n]);
}

#[entry]
fn main() -> ! {
    paint_stack();
    let (Some(mut p), Some(dp)) = (Peripherals::take(), stm32f4::stm32f405::Peripherals::take()) else { SCB::sys_reset() };
    let board = Board::init(dp, &mut p.SYST);
    let blobs = weight_blobs();
    let loaded = Controller::load(&blobs, PASS);
    let ctrl = loaded.as_ref().ok();
    let ready = Ready {
        wire_version: wire::WIRE_VERSION,
        fixed_point: NUMERIC_FIXED,
        safe_mode: ctrl.is_none(),
        pll_locked: board.pll_locked,
        budget_timer_ticks: BUDGET_TIMER_TICKS,
    };
    send(&board, 0, &DeviceMessage::Ready(ready));
    let mut responder = Responder::new(ctrl, BoardClock { board: &board, paused_count: 0 });
    let mut reader = FrameReader::new();
    loop {
        let (seq, reply) = match reader.push(board.read_byte()) {
            Pushed::More => continue,
            Pushed::Oversized => (0, DeviceMessage::Refused(Refusal { error: WireError::Oversized, seq: 0 })),
            Pushed::Frame(len) => responder.answer(reader.frame(len)),
        };
        send(&board, seq, &reply);
    }
}
