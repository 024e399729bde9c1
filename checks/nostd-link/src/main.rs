//! A `#![no_std] #![no_main]` host binary that links sixdma-core (see Cargo.toml).
#![no_std]
#![no_main]

use core::hint::black_box;
use sixdma_core::geometry::{LAYOUT_2X2_M, PlacedArray};
use sixdma_core::{ElementPattern, Pose, RadioParams, Vec3};

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    loop {}
}

// The precompiled x86_64 libcore refers to it even under panic = "abort"; never called.
#[unsafe(no_mangle)]
pub extern "C" fn rust_eh_personality() {}

// glibc's crt1 calls `main`; without std nothing links libc for us.
#[link(name = "c")]
unsafe extern "C" {}

#[unsafe(no_mangle)]
pub extern "C" fn main(_argc: i32, _argv: *const *const u8) -> i32 {
    let pose = Pose { center_m: Vec3::new(0.0, 0.0, 200.0), rotation_rad: black_box([0.1, 0.0, 0.0]) };
    let array = PlacedArray::new(&pose, &LAYOUT_2X2_M);
    let radio = RadioParams { wavelength_m: 0.125, noise_comm_w: 1e-8, noise_sense_w: 1e-8, pattern: ElementPattern::Isotropic };
    let h = array.channel(&radio, &black_box(Vec3::new(100.0, 0.0, 100.0)));
    let blob = sixdma_core::blob::decode(black_box(&[0u8; 16]));
    (h.is_ok() as i32) + (blob.is_ok() as i32)
}
