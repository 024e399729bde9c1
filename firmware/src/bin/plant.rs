//! The development image: the controller and the simulated plant in one image on the
//! STM32F405 (QEMU's netduinoplus2), and the integration example of the controller API
//! (docs/integration.md). Not the image you flash (that is `sixdma-controller`): it exists to
//! count the controller's instructions against the host's trace. It loads the embedded
//! weight blobs (refused blobs put it in safe mode), then runs `EPISODES` episodes of the
//! slot loop against the plant, which stands in for the sensors and actuators:
//!
//! 1. sensors → `SlotInput` (telemetry, encoder, CSI when there is an estimate);
//! 2. every T_r slots `decide_pose` → the positioner, then the encoder read again;
//! 3. `decide_layer2` → the beams to the radio, the velocities to the UAVs.
//!
//! It prints over semihosting:
//! - the slot trace (the same text as the host's firmware-sim, written by the same code);
//! - `@` lines for the host tooling: the clock set-up, the SysTick calibration, SysTick
//!   ticks per stage of every slot, and the stack's high-water mark.
//!
//! Instruction counting: under `qemu-system-arm -icount shift=0` every instruction advances
//! virtual time by 1 ns, and SysTick counts the model's 168 MHz core clock, so a tick is
//! 1000/168 instructions. QEMU does not emulate the DWT cycle counter (CYCCNT reads 0), so
//! SysTick it is; `@calib` runs a loop of a known instruction count so the host can check
//! the rate.
#![no_std]
#![no_main]

use core::fmt::Write;

use cortex_m::peripheral::{Peripherals, SYST};
use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hio};
use sixdma_core::controller::{Controller, ControllerState, Stage, decide_layer2, decide_pose};
use sixdma_core::env::Env;
use sixdma_core::scenario::Scenario;
use sixdma_core::sim::{RunSummary, TraceWriter, finish_slot, measure, move_positioner};
use sixdma_firmware::board::Board;
use sixdma_firmware::config::{EPISODES, PASS, PMAX_MW, SEED, TARGETS_M, TRAFFIC};
use sixdma_firmware::{TickProbe, paint_stack, spin, stack_bytes_peak, ticks_since, weight_blobs};
const _: () = assert!(
    match TARGETS_M {
        Some(t) => t.len() == sixdma_core::scenario::TARGETS,
        None => true,
    },
    "SIXDMA_FW_TARGETS must name exactly J targets"
);

/// Semihosting output, one host call per line (or per full buffer).
struct LineOut {
    host: Option<hio::HostStream>,
    buf: [u8; 512],
    len: usize,
}

impl LineOut {
    fn flush(&mut self) {
        if let Some(h) = &mut self.host {
            let _ = h.write_all(&self.buf[..self.len]);
        }
        self.len = 0;
    }
}

impl Write for LineOut {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        for &b in s.as_bytes() {
            if self.len == self.buf.len() {
                self.flush();
            }
            self.buf[self.len] = b;
            self.len += 1;
            if b == b'\n' {
                self.flush();
            }
        }
        Ok(())
    }
}

fn exit(ok: bool) -> ! {
    debug::exit(if ok { debug::EXIT_SUCCESS } else { debug::EXIT_FAILURE });
    #[allow(clippy::empty_loop)]
    loop {}
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    // The location only: formatting the message would keep every panic's float formatting
    // code in flash (~20 KB, reached from `f32::clamp`'s assertion message alone).
    if let Ok(mut h) = hio::hstderr() {
        match info.location() {
            Some(l) => {
                let _ = writeln!(h, "@panic at {}:{}:{}", l.file(), l.line(), l.column());
            }
            None => {
                let _ = writeln!(h, "@panic");
            }
        }
    }
    exit(false)
}

#[entry]
fn main() -> ! {
    paint_stack();
    let mut out = LineOut { host: hio::hstdout().ok(), buf: [0; 512], len: 0 };
    let (Some(mut p), Some(dp)) = (Peripherals::take(), stm32f4::stm32f405::Peripherals::take()) else {
        let _ = writeln!(out, "@error peripherals already taken");
        exit(false)
    };
    let board = Board::init(dp, &mut p.SYST);
    let _ = writeln!(out, "@clock pll_locked={}", board.pll_locked as u8);

    let t0 = SYST::get_current();
    spin(100_000);
    let ticks = ticks_since(t0);
    let _ = writeln!(out, "@calib insn=200000 ticks={ticks}");
    // The core's VSQRT root (core::fpu) against libm's software root, bit for bit, on every
    // 65 521st f32 bit pattern (every exponent and sign, subnormals and infinities; NaNs agree
    // as NaNs): `cargo xtask qemu` fails on a mismatch.
    let (mut n, mut mismatches, mut bits) = (0u32, 0u32, 0u32);
    loop {
        let x = f32::from_bits(bits);
        let (a, b) = (sixdma_core::fpu::sqrtf(x), libm::sqrtf(x));
        mismatches += (a.to_bits() != b.to_bits() && !(a.is_nan() && b.is_nan())) as u32;
        n += 1;
        let Some(next) = bits.checked_add(65_521) else { break };
        bits = next;
    }
    let _ = writeln!(out, "@sqrt n={n} mismatches={mismatches}");

    let blobs = weight_blobs();
    let t0 = SYST::get_current();
    let loaded = Controller::load(&blobs, PASS);
    let load_ticks = ticks_since(t0);
    // Refused blobs: safe mode (no actors: hover unless the destination rule flies a UAV home,
    // MRT beams through the sensing guard, the pose kept), never a panic.
    let ctrl = match &loaded {
        Ok(c) => {
            let _ = writeln!(out, "@load ticks={load_ticks} aligned={}", c.weights_aligned() as u8);
            Some(c)
        }
        Err(e) => {
            let _ = writeln!(out, "@safe-mode weights: {e}");
            None
        }
    };
    let mut scenario = Scenario::paper_default();
    if let Some(targets) = TARGETS_M {
        for (t, p) in scenario.targets_m.iter_mut().zip(targets) {
            *t = sixdma_core::Vec3::new(p[0], p[1], p[2]);
        }
    }
    if let Some(p) = PMAX_MW {
        scenario.limits.tx_power_w_max = p * 1e-3;
    }
    if TRAFFIC {
        scenario.uav_window_slots = scenario.traffic_windows();
    }
    let scheme = ctrl.map(|c| c.scheme()).unwrap_or(sixdma_core::blob::Scheme::Fpa);
    let mut env = match Env::new(scenario, scheme) {
        Ok(e) => e,
        Err(e) => {
            let _ = writeln!(out, "@error scenario: {}: {}", e.key, e.reason);
            exit(false)
        }
    };

    let mut trace = TraceWriter::new(out);
    let mut hard_violations = 0;
    for episode in 0..EPISODES {
        let seed = SEED.wrapping_add(episode as u64);
        env.reset(seed);
        // Each episode is its own trace (header … end), as the host writes it.
        trace = TraceWriter::new(trace.into_inner());
        let _ = match ctrl {
            Some(c) => trace.header(c, seed),
            None => trace.header_safe_mode(seed),
        };
        let mut summary = RunSummary::default();
        let mut state = ControllerState::at_rest(&scenario);
        // The mission's pose plan (core::pose_plan), before the first slot: its cost is the
        // mission's, outside every slot's budget.
        #[cfg(all(feature = "uav-stations", feature = "structured-beam-head"))]
        if let Some(c) = ctrl {
            let t0 = SYST::get_current();
            state.plan_mission(&scenario, c);
            let ticks = ticks_since(t0);
            let decisions = state.pose_plan().map_or(0, |p| p.len());
            let _ = writeln!(trace.inner_mut(), "@plan e={episode} ticks={ticks} decisions={decisions}");
        }
        while !env.done() {
            let mut probe = TickProbe::new();
            let previous = *env.pose();
            // 1. Sensors: telemetry and the encoder (the CSI is computed from the positions).
            let mut input = measure(&env, false);
            // 2. The 6DMA decision when due; the positioner moves; the encoder is read again.
            let pose = decide_pose(ctrl, &scenario, &mut state, &input, &mut probe);
            if let Some(d) = &pose {
                if let Err(e) = move_positioner(&mut env, d, &mut probe) {
                    let _ = writeln!(trace.inner_mut(), "@error plant: {e:?}");
                    exit(false)
                }
                input.pose = *env.pose();
            }
            // 3. Beams and UAV velocities at the pose in force; the plant applies them.
            let layer2 = decide_layer2(ctrl, &scenario, &mut state, &input, &mut probe);
            let rec = match finish_slot(&mut env, &previous, pose, &layer2, ctrl.is_none(), &mut probe) {
                Ok(r) => r,
                Err(e) => {
                    let _ = writeln!(trace.inner_mut(), "@error plant: {e:?}");
                    exit(false)
                }
            };
            summary.record(&rec);
            let _ = trace.slot(&rec);
            let o = trace.inner_mut();
            let _ = write!(o, "@ticks e={episode} k={}", rec.slot);
            for s in Stage::all() {
                let _ = write!(o, " {}={}", s.name(), probe.ticks[s.index()]);
            }
            let _ = writeln!(o);
        }
        summary.finish_episode(&env);
        let _ = trace.end(&summary);
        hard_violations += summary.hard_violations();
    }
    let o = trace.inner_mut();
    let _ = writeln!(o, "@ram stack_bytes_peak={}", stack_bytes_peak());
    let ok = hard_violations == 0;
    let _ = writeln!(o, "@done hard_violations={hard_violations}");
    exit(ok)
}
