//! `cargo bench -p sixdma-core`: actor forward passes (f32 and Q16.16) for the shipped actor
//! sizes, and one slot of channel metrics for M = 4, N = 4, J = 3.
//! Before the timings it prints the measured fixed-point error against f32.
use divan::{Bencher, black_box};
use sixdma_core::channel::{C32, ElementPattern, RadioParams, slot_metrics};
use sixdma_core::geometry::{LAYOUT_2X2_M, PlacedArray};
use sixdma_core::mlp::{Actor, Numeric};
use sixdma_core::{Pose, Vec3};

/// UAV actor: o_m (10) → 64 → 64 → 4.
type Uav<'a> = Actor<'a, 10, 64, 64, 4>;
/// Beam actor: CSI of 4 UAVs + 3 targets × 4 antennas as re/im (56) → 64 → 64 → 2NM (32).
type Beam<'a> = Actor<'a, 56, 64, 64, 32>;
/// 6DMA actor: p_BS + 4 UAV positions (15) → 64 → 64 → 6.
type SixDma<'a> = Actor<'a, 15, 64, 64, 6>;

fn weights(words: usize, numeric: Numeric, seed: u64) -> Vec<u8> {
    let mut s = seed;
    (0..words)
        .flat_map(|_| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let w = ((s >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0) * 0.3;
            match numeric {
                Numeric::F32 => w.to_le_bytes(),
                Numeric::Q16_16 => fixed::types::I16F16::from_num(w).to_bits().to_le_bytes(),
            }
        })
        .collect()
}

fn input<const I: usize>() -> [f32; I] {
    core::array::from_fn(|i| ((i * 37 % 17) as f32 / 8.5) - 1.0)
}

macro_rules! actor_benches {
    ($name_f32:ident, $name_fixed:ident, $ty:ident) => {
        #[divan::bench]
        fn $name_f32(b: Bencher) {
            let w = weights($ty::WORDS, Numeric::F32, 1);
            let actor = $ty::from_weights(Numeric::F32, &w).unwrap();
            let x = input();
            b.bench_local(|| actor.forward_f32(black_box(&x)));
        }
        #[divan::bench]
        fn $name_fixed(b: Bencher) {
            let w = weights($ty::WORDS, Numeric::Q16_16, 1);
            let actor = $ty::from_weights(Numeric::Q16_16, &w).unwrap();
            let x = input();
            b.bench_local(|| actor.forward_fixed_f32(black_box(&x)));
        }
    };
}
actor_benches!(uav_actor_f32, uav_actor_fixed, Uav);
actor_benches!(beam_actor_f32, beam_actor_fixed, Beam);
actor_benches!(sixdma_actor_f32, sixdma_actor_fixed, SixDma);

#[divan::bench]
fn slot_channel_metrics_m4_n4_j3(b: Bencher) {
    let radio = RadioParams { wavelength_m: 0.125, noise_comm_w: 1e-8, noise_sense_w: 1e-8, pattern: ElementPattern::Isotropic };
    let pose = Pose { center_m: Vec3::new(0.0, 0.0, 200.0), rotation_rad: [0.05, -0.03, 0.1] };
    let uavs = [Vec3::new(60.0, 40.0, 230.0), Vec3::new(-50.0, 70.0, 240.0), Vec3::new(-40.0, -60.0, 220.0), Vec3::new(70.0, -30.0, 250.0)];
    let targets = [Vec3::new(10.0, 15.0, 215.0), Vec3::new(-15.0, 10.0, 220.0), Vec3::new(5.0, -20.0, 210.0)];
    let beams = [[C32::new(0.05, 0.01); 4]; 4];
    // A full slot: place the array, both channel sets, then every metric.
    b.bench_local(|| {
        let array = PlacedArray::new(black_box(&pose), &LAYOUT_2X2_M);
        let hu = array.channels(&radio, black_box(&uavs)).unwrap();
        let ht = array.channels(&radio, black_box(&targets)).unwrap();
        slot_metrics(&hu, &ht, black_box(&beams), &radio)
    });
}

fn fixed_error<'a, const I: usize, const O: usize>(f: &Actor<'a, I, 64, 64, O>, q: &Actor<'a, I, 64, 64, O>) -> f32 {
    let mut worst = 0.0f32;
    for k in 0..200 {
        let x: [f32; I] = core::array::from_fn(|i| (((i * 31 + k * 7) % 61) as f32 / 30.5) - 1.0);
        let a = f.forward_f32(&x).unwrap();
        let b = q.forward_fixed_f32(&x).unwrap();
        for (u, v) in a.iter().zip(b.iter()) {
            worst = worst.max((u - v).abs());
        }
    }
    worst
}

fn main() {
    let (uf, uq) = (weights(Uav::WORDS, Numeric::F32, 1), weights(Uav::WORDS, Numeric::Q16_16, 1));
    let (bf, bq) = (weights(Beam::WORDS, Numeric::F32, 1), weights(Beam::WORDS, Numeric::Q16_16, 1));
    let e_uav = fixed_error(&Uav::from_weights(Numeric::F32, &uf).unwrap(), &Uav::from_weights(Numeric::Q16_16, &uq).unwrap());
    let e_beam = fixed_error(&Beam::from_weights(Numeric::F32, &bf).unwrap(), &Beam::from_weights(Numeric::Q16_16, &bq).unwrap());
    println!("max |fixed − f32| over 200 inputs: uav actor {e_uav:.2e}, beam actor {e_beam:.2e}");
    println!("aligned fast path in benches: {}", Uav::from_weights(Numeric::F32, &uf).unwrap().is_aligned());
    println!("MACs per forward: uav {}, beam {}, 6dma {}", Uav::MACS, Beam::MACS, SixDma::MACS);
    divan::main();
}

/// Reference point for the MLP figures: the same UAV-actor arithmetic on a plain `&[f32]`.
#[divan::bench]
fn reference_plain_slice_uav_actor(b: Bencher) {
    let w: Vec<f32> = (0..Uav::WORDS).map(|i| ((i % 13) as f32 - 6.0) * 0.05).collect();
    let x: [f32; 10] = input();
    b.bench_local(|| {
        let w = black_box(&w);
        let mut h1 = [0f32; 64];
        for r in 0..64 {
            let mut a = w[640 + r];
            for c in 0..10 {
                a += w[r * 10 + c] * x[c];
            }
            h1[r] = a.max(0.0);
        }
        let w2 = &w[704..];
        let mut h2 = [0f32; 64];
        for r in 0..64 {
            let mut a = w2[4096 + r];
            for c in 0..64 {
                a += w2[r * 64 + c] * h1[c];
            }
            h2[r] = a.max(0.0);
        }
        let w3 = &w2[4160..];
        let mut y = [0f32; 4];
        for r in 0..4 {
            let mut a = w3[256 + r];
            for c in 0..64 {
                a += w3[r * 64 + c] * h2[c];
            }
            y[r] = libm::tanhf(a);
        }
        y
    });
}
