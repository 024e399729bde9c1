//! The STM32F405RG as the controller uses it: the clock tree (PLL to the part's 168 MHz),
//! USART1 (PA9 TX, PA10 RX) at part.toml's rate, TIM2 as the slot's budget timer, and
//! SysTick as the stage clock.
//!
//! Under QEMU (`-machine netduinoplus2`) the RCC, the flash interface, PWR and the GPIOs are
//! not modelled (QEMU's docs/system/arm/stm32.rst): their writes are dropped and their reads
//! are 0, so the PLL never reports a lock. Every wait on them is bounded ([`READY_POLLS`]),
//! the image goes on at QEMU's fixed 168 MHz clock, and [`Board::pll_locked`] says so. The
//! USART and TIM2 are modelled and used as on the part.

use cortex_m::peripheral::SYST;
use cortex_m::peripheral::syst::SystClkSource;
use stm32f4::stm32f405 as pac;

include!(concat!(env!("OUT_DIR"), "/part.rs"));

/// APB2 (USART1) runs at HCLK / 2, APB1 at HCLK / 4, APB1's timers at twice that.
const APB2_HZ: u32 = CORE_CLOCK_HZ / 2;
/// The HSI's rate: the clock before the PLL, and the one the part keeps if the PLL fails.
const HSI_HZ: u32 = 16_000_000;
/// Polls of a ready flag before the set-up gives up on it (a few ms on the part).
pub const READY_POLLS: u32 = 100_000;

/// The slot's compute budget in TIM2 ticks: 1 ms of the part's 84 MHz APB1 timer clock, or,
/// under QEMU (feature `qemu`), the budget's instructions at QEMU's 1 GHz timer model (one
/// instruction is 1 ns under `-icount shift=0`): 168 MHz × 1 ms / CPI.
#[cfg(not(feature = "qemu"))]
pub const BUDGET_TIMER_TICKS: u32 = CORE_CLOCK_HZ / 2 / 1000;
/// See above.
#[cfg(feature = "qemu")]
pub const BUDGET_TIMER_TICKS: u32 = CORE_CLOCK_HZ / 1000 * 10 / CPI_TENTHS;

/// The peripherals the firmware owns after [`Board::init`].
pub struct Board {
    usart: pac::USART1,
    timer: pac::TIM2,
    /// The PLL locked and drives the core (false under QEMU).
    pub pll_locked: bool,
}

fn wait(mut ready: impl FnMut() -> bool) -> bool {
    for _ in 0..READY_POLLS {
        if ready() {
            return true;
        }
    }
    false
}

/// HSI → PLL (M 16, N 336, P 2, Q 7: 168 MHz, 48 MHz for USB) → SYSCLK, AHB /1, APB1 /4,
/// APB2 /2, flash at 5 wait states with the ART accelerator (RM0090 §3.5.1, §6.3). HSI keeps
/// the set-up board-independent (the Netduino Plus 2 has a 25 MHz crystal, the Olimex H405
/// 8 MHz); a board that needs the crystal's accuracy switches the PLL source to HSE.
fn clocks(rcc: &pac::RCC, flash: &pac::FLASH, pwr: &pac::PWR) -> bool {
    rcc.apb1enr().modify(|_, w| w.pwren().set_bit());
    // Voltage scale 1: the one that allows 168 MHz.
    pwr.cr().modify(|_, w| w.vos().set_bit());
    rcc.cr().modify(|_, w| w.hsion().set_bit());
    if !wait(|| rcc.cr().read().hsirdy().bit_is_set()) {
        return false;
    }
    // Wait states first: the flash must be slow enough before the clock is fast.
    flash.acr().modify(|_, w| w.latency().ws5().prften().set_bit().icen().set_bit().dcen().set_bit());
    // SAFETY: PLLM 16 and PLLN 336 are in RM0090's ranges (2..=63, 50..=432); the PLL is off.
    rcc.pllcfgr().write(|w| unsafe { w.pllsrc().hsi().pllm().bits(16).plln().bits(336).pllp().div2().pllq().bits(7) });
    rcc.cfgr().modify(|_, w| w.hpre().div1().ppre1().div4().ppre2().div2());
    rcc.cr().modify(|_, w| w.pllon().set_bit());
    if !wait(|| rcc.cr().read().pllrdy().bit_is_set()) {
        return false;
    }
    rcc.cfgr().modify(|_, w| w.sw().pll());
    wait(|| rcc.cfgr().read().sws().is_pll())
}

impl Board {
    /// Clocks, USART1 and TIM2, and SysTick counting core clocks (24 bits, free-running).
    pub fn init(dp: pac::Peripherals, syst: &mut SYST) -> Board {
        let pll_locked = clocks(&dp.RCC, &dp.FLASH, &dp.PWR);
        dp.RCC.ahb1enr().modify(|_, w| w.gpioaen().set_bit());
        dp.RCC.apb2enr().modify(|_, w| w.usart1en().set_bit());
        dp.RCC.apb1enr().modify(|_, w| w.tim2en().set_bit());
        // PA9, PA10: alternate function 7 (USART1).
        dp.GPIOA.moder().modify(|_, w| w.moder9().alternate().moder10().alternate());
        dp.GPIOA.afrh().modify(|_, w| w.afrh9().af7().afrh10().af7());
        let usart = dp.USART1;
        let apb2_hz = if pll_locked { APB2_HZ } else { HSI_HZ };
        // 16x oversampling: BRR = f_APB2 / baud (mantissa and fraction in one).
        // SAFETY: any 16-bit divisor is a valid BRR.
        usart.brr().write(|w| unsafe { w.bits(((apb2_hz + UART_BAUD / 2) / UART_BAUD) as u16) });
        usart.cr1().write(|w| w.ue().set_bit().te().set_bit().re().set_bit());
        let timer = dp.TIM2;
        // One-pulse: counts BUDGET_TIMER_TICKS once from each `start_budget`, then sets UIF.
        timer.cr1().write(|w| w.opm().set_bit().urs().set_bit());
        // SAFETY: PSC 0 and any 32-bit reload are valid for TIM2.
        timer.psc().write(|w| unsafe { w.bits(0) });
        timer.arr().write(|w| unsafe { w.bits(BUDGET_TIMER_TICKS) });
        timer.egr().write(|w| w.ug().set_bit());
        // The update interrupt enabled in TIM2 alone (its NVIC line stays off, no handler
        // runs): QEMU's model sets UIF only then; the part sets it either way.
        timer.dier().write(|w| w.uie().set_bit());
        timer.sr().write(|w| unsafe { w.bits(0) });
        syst.set_clock_source(SystClkSource::Core);
        syst.set_reload(0x00FF_FFFF);
        syst.clear_current();
        syst.enable_counter();
        Board { usart, timer, pll_locked }
    }

    /// Blocks until a byte arrives (overrun and framing errors are cleared: the frame's CRC
    /// catches what they broke).
    pub fn read_byte(&self) -> u8 {
        loop {
            let sr = self.usart.sr().read();
            if sr.rxne().bit_is_set() {
                return self.usart.dr().read().dr().bits() as u8;
            }
            if sr.ore().bit_is_set() || sr.fe().bit_is_set() {
                // Reading SR then DR clears them (RM0090 §30.6.1).
                let _ = self.usart.dr().read();
            }
        }
    }

    /// Sends `bytes`, waiting for room before each.
    pub fn write(&self, bytes: &[u8]) {
        for &b in bytes {
            while self.usart.sr().read().txe().bit_is_clear() {}
            // SAFETY: any byte is a valid data register value.
            self.usart.dr().write(|w| unsafe { w.dr().bits(b as u16) });
        }
    }

    /// Starts the budget timer from zero (a slot's frame has arrived).
    pub fn start_budget(&self) {
        self.count_from_zero(BUDGET_TIMER_TICKS);
    }

    /// A one-pulse count of `ticks` from zero, the flag cleared.
    fn count_from_zero(&self, ticks: u32) {
        self.timer.cr1().modify(|_, w| w.cen().clear_bit());
        // SAFETY: any 32-bit reload is valid for TIM2; clearing the status register and the
        // counter.
        self.timer.arr().write(|w| unsafe { w.bits(ticks) });
        self.timer.sr().write(|w| unsafe { w.bits(0) });
        self.timer.cnt().write(|w| unsafe { w.bits(0) });
        self.timer.cr1().modify(|_, w| w.cen().set_bit());
    }

    /// Pauses the budget timer (the slot waits on the positioner, outside its compute),
    /// keeping its count for [`Board::resume_budget`].
    pub fn pause_budget(&self) -> u32 {
        // A one-pulse count that has ended reads 0 on the part: report it spent.
        let count = if self.budget_expired() { BUDGET_TIMER_TICKS } else { self.timer.cnt().read().bits() };
        self.timer.cr1().modify(|_, w| w.cen().clear_bit());
        count
    }

    /// Resumes a paused budget timer that had counted `count`: a fresh one-pulse count of
    /// what is left. (QEMU's model counts on, and may set the flag, while CEN is clear; a
    /// fresh count leaves the wait on the positioner out on both.) A budget spent before the
    /// pause stays spent: one tick left.
    pub fn resume_budget(&self, count: u32) {
        self.count_from_zero(BUDGET_TIMER_TICKS.saturating_sub(count).max(1));
    }

    /// Whether the budget ran out since [`Board::start_budget`]: the update flag (set on
    /// the part when the one-pulse count ends), or a count past the budget (QEMU 7.2's
    /// timer model computes CNT from virtual time on every read, but under `-icount` sets
    /// the flag late).
    pub fn budget_expired(&self) -> bool {
        self.timer.sr().read().uif().bit_is_set() || self.timer.cnt().read().bits() >= self.timer.arr().read().bits()
    }
}
