//! Shared fixtures and an independent f64 reference of the paper's formulas.
#![allow(dead_code)]

use sixdma_core::Vec3;
use sixdma_core::constraints::{Aabb, Limits, RodReach, RotationLimit};

/// Elementary rotations written out from their definition (active, counter-clockwise), f64.
pub fn rot_x(t: f64) -> [[f64; 3]; 3] {
    [[1.0, 0.0, 0.0], [0.0, t.cos(), -t.sin()], [0.0, t.sin(), t.cos()]]
}
pub fn rot_y(t: f64) -> [[f64; 3]; 3] {
    [[t.cos(), 0.0, t.sin()], [0.0, 1.0, 0.0], [-t.sin(), 0.0, t.cos()]]
}
pub fn rot_z(t: f64) -> [[f64; 3]; 3] {
    [[t.cos(), -t.sin(), 0.0], [t.sin(), t.cos(), 0.0], [0.0, 0.0, 1.0]]
}
pub fn matmul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}
pub fn matvec(a: &[[f64; 3]; 3], v: &[f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| (0..3).map(|k| a[i][k] * v[k]).sum())
}

/// (re, im) complex in f64.
pub type Cf = (f64, f64);

/// Reference channel, eq. (13), with the global phase `f·p_n` of the paper (the core uses
/// `f·(p_n − p_a)`; the difference is a common phase per link).
pub fn channel_ref(center: [f64; 3], rot_deg: [f64; 3], elems: &[[f64; 3]], lambda: f64, point: [f64; 3]) -> Vec<Cf> {
    let r = matmul(&matmul(&rot_z(rot_deg[2].to_radians()), &rot_y(rot_deg[1].to_radians())), &rot_x(rot_deg[0].to_radians()));
    let diff = [point[0] - center[0], point[1] - center[1], point[2] - center[2]];
    let d = (diff[0] * diff[0] + diff[1] * diff[1] + diff[2] * diff[2]).sqrt();
    let f = diff.map(|x| x / d);
    let g = lambda / (4.0 * std::f64::consts::PI * d);
    elems
        .iter()
        .map(|e| {
            let o = matvec(&r, e);
            let p = [center[0] + o[0], center[1] + o[1], center[2] + o[2]];
            let phase =
                -2.0 * std::f64::consts::PI * d / lambda + 2.0 * std::f64::consts::PI / lambda * (f[0] * p[0] + f[1] * p[1] + f[2] * p[2]);
            (g * phase.cos(), g * phase.sin())
        })
        .collect()
}

pub fn amp_ref(h: &[Cf], w: &[Cf]) -> Cf {
    h.iter().zip(w).fold((0.0, 0.0), |acc, (a, b)| (acc.0 + a.0 * b.0 - a.1 * b.1, acc.1 + a.0 * b.1 + a.1 * b.0))
}

pub fn norm_sq(c: Cf) -> f64 {
    c.0 * c.0 + c.1 * c.1
}

/// Limits of the paper's default: 500 m square, v_max 8 m/s, 5 s slots, d_min 3 m,
/// 40 mW, θ_max 10° per update, a 2 m rod hinged 2 m below the surface.
pub fn limits() -> Limits {
    Limits {
        slot_s: 5.0,
        uav_speed_mps_max: 8.0,
        uav_spacing_m_min: 3.0,
        flight_area: Aabb { min_m: Vec3::new(-250.0, -250.0, 100.0), max_m: Vec3::new(250.0, 250.0, 300.0) },
        tx_power_w_max: 0.04,
        sensing_snr_min: 1.2589,
        element_spacing_m_min: 0.0625,
        rotation: RotationLimit { step_rad_max: 10f32.to_radians(), abs_rad_max: 30f32.to_radians(), rest_rad: [0.0; 3] },
        reach: RodReach {
            pivot_m: Vec3::new(0.0, 0.0, 198.0),
            axis: Vec3::z(),
            length_m_min: 2.0,
            length_m_max: 2.0,
            tilt_rad_max: 30f32.to_radians(),
            step_m_max: 0.5,
        },
    }
}

// Blob sets for the observation-layout tests (tests/neighbours.rs, tests/stations.rs).
use sixdma_core::blob::{self, AgentKind, BlobMeta, Scheme};
use sixdma_core::controller::{Controller, InferenceMode, WeightBlobs};
use sixdma_core::mlp::{LayerShape, Numeric};
use sixdma_core::rng::SplitMix64;
use sixdma_core::scenario::{HeadActor, SixDmaActor, UAVS, UavLayout};

pub fn words(seed: u64, n: usize) -> Vec<u8> {
    let mut rng = SplitMix64::new(seed);
    (0..n).flat_map(|_| (rng.symmetric_f32() * 0.3).to_le_bytes()).collect()
}

pub fn blob_of(layout: UavLayout, agent: AgentKind, index: u8, shapes: &[LayerShape], seed: u64) -> Vec<u8> {
    let n: usize = shapes.iter().map(|s| s.words()).sum();
    let weights = words(seed, n);
    let meta = BlobMeta {
        agent,
        agent_index: index,
        scheme: Scheme::Proposed,
        numeric: Numeric::F32,
        fingerprint: layout.fingerprint(),
        layers: heapless::Vec::from_slice(shapes).unwrap(),
        stations_m: None,
        padding: &[],
        weights: &weights,
    };
    let mut out = vec![0u8; blob::encoded_len_max(weights.len())];
    let len = blob::encode(&meta, &mut out).unwrap();
    out.truncate(len);
    out
}

/// A blob set on `layout`: UAVs 0…M−1, the structured beam head, the 6DMA actor.
pub fn blob_set(layout: UavLayout) -> (Vec<Vec<u8>>, Vec<u8>, Vec<u8>) {
    let uav = (0..UAVS).map(|m| blob_of(layout, AgentKind::Uav, m as u8, &layout.shapes(), 10 + m as u64)).collect();
    let beam = blob_of(layout, AgentKind::Beam, 0, &HeadActor::SHAPES, 20);
    let six = blob_of(layout, AgentKind::SixDma, 0, &SixDmaActor::SHAPES, 21);
    (uav, beam, six)
}

pub fn load<'a>(uav: &'a [Vec<u8>], beam: &'a [u8], six: &'a [u8]) -> Result<Controller<'a>, sixdma_core::controller::LoadError> {
    let blobs = WeightBlobs { uav: core::array::from_fn(|m| &uav[m][..]), beam, sixdma: six };
    Controller::load(&blobs, InferenceMode::F32)
}

/// `blob` re-encoded with `stations_m` (blob format 2).
#[allow(dead_code)]
pub fn with_stations(blob: &[u8], stations_m: Option<[[f32; 3]; UAVS]>) -> Vec<u8> {
    let meta = blob::decode(blob).unwrap();
    let meta = BlobMeta { stations_m, ..meta };
    let mut out = vec![0u8; blob::encoded_len_max(meta.weights.len())];
    let len = blob::encode(&meta, &mut out).unwrap();
    out.truncate(len);
    out
}
