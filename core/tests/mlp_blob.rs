//! MLP forward against an independent f64 implementation; fixed-point error bound; the weight
//! blob's round trip and corruption detection.
use proptest::prelude::*;
use sixdma_core::blob::{self, AgentKind, BlobError, BlobMeta, Scheme};
use sixdma_core::mlp::{Actor, Numeric, TANH_TABLE_Q16, tanh_q16};

/// The shipped UAV actor shape: 10 observations → 64 → 64 → 4 actions.
type UavActor<'a> = Actor<'a, 10, 64, 64, 4>;

/// Deterministic weights: a small LCG, He-like scale so activations stay O(1).
fn weights(seed: u64, words: usize, scale: f32) -> Vec<f32> {
    let mut s = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    (0..words)
        .map(|_| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0) * scale
        })
        .collect()
}

fn to_bytes(w: &[f32]) -> Vec<u8> {
    w.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// Reference forward in f64 straight from the layer layout (row-major W, then b).
fn forward_ref(w: &[f32], shapes: &[(usize, usize, bool)], x: &[f64]) -> Vec<f64> {
    let mut at = 0;
    let mut h = x.to_vec();
    for &(i, o, last) in shapes {
        let mut y = vec![0.0; o];
        for (r, yr) in y.iter_mut().enumerate() {
            let mut acc = w[at + i * o + r] as f64;
            for c in 0..i {
                acc += w[at + r * i + c] as f64 * h[c];
            }
            *yr = if last { acc.tanh() } else { acc.max(0.0) };
        }
        at += i * o + o;
        h = y;
    }
    h
}

const SHAPES: [(usize, usize, bool); 3] = [(10, 64, false), (64, 64, false), (64, 4, true)];

#[test]
fn tanh_table_matches_libm() {
    for (i, bits) in TANH_TABLE_Q16.iter().enumerate() {
        assert_eq!(*bits, (libm::tanh(i as f64 / 32.0) * 65536.0).round() as i32, "entry {i}");
    }
    let mut worst = 0.0f64;
    for k in -10_000..=10_000 {
        let x = k as f64 / 1000.0;
        let q = tanh_q16(fixed::types::I16F16::from_num(x)).to_num::<f64>();
        worst = worst.max((q - x.tanh()).abs());
    }
    assert!(worst < 1.2e-4, "tanh table error {worst}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]
    #[test]
    fn f32_forward_matches_reference_and_fixed_is_bounded(seed in 0u64..10_000, x in prop::collection::vec(-3f32..3.0, 10)) {
        let w = weights(seed, UavActor::WORDS, 0.3);
        let bytes = to_bytes(&w);
        let actor = UavActor::from_weights(Numeric::F32, &bytes).unwrap();
        let input: [f32; 10] = x.clone().try_into().unwrap();
        let y = actor.forward_f32(&input).unwrap();
        let reference = forward_ref(&w, &SHAPES, &x.iter().map(|v| *v as f64).collect::<Vec<_>>());
        for (a, b) in y.iter().zip(reference.iter()) {
            prop_assert!((*a as f64 - b).abs() < 1e-5, "{a} vs {b}");
        }
        // Fixed point: Q16.16 on the fly from f32 weights, and from a converted Q16.16 blob.
        let q: Vec<u8> = w.iter().flat_map(|v| fixed::types::I16F16::from_num(*v).to_bits().to_le_bytes()).collect();
        let actor_q = UavActor::from_weights(Numeric::Q16_16, &q).unwrap();
        let yq = actor_q.forward_fixed_f32(&input).unwrap();
        let yq2 = actor.forward_fixed_f32(&input).unwrap();
        for ((a, b), c) in yq.iter().zip(reference.iter()).zip(yq2.iter()) {
            // The documented bound of docs/weight-blob.md for 64-64 actors with |w| ≤ 0.3.
            prop_assert!((*a as f64 - b).abs() < 2e-3, "fixed {a} vs {b}");
            prop_assert_eq!(a, c);
        }
    }
}

#[test]
fn nan_observation_is_an_error_not_an_action() {
    let w = to_bytes(&weights(1, UavActor::WORDS, 0.3));
    let actor = UavActor::from_weights(Numeric::F32, &w).unwrap();
    let mut x = [0.5f32; 10];
    x[3] = f32::NAN;
    assert_eq!(actor.forward_f32(&x), Err(sixdma_core::mlp::InferenceError::NonFiniteInput { index: 3 }));
    assert!(actor.forward_fixed_f32(&x).is_err());
    assert!(UavActor::from_weights(Numeric::F32, &w[..w.len() - 4]).is_err());
}

fn sample_blob() -> (Vec<u8>, Vec<u8>) {
    let weights_bytes = to_bytes(&weights(7, UavActor::WORDS, 0.3));
    let meta = BlobMeta {
        agent: AgentKind::Uav,
        agent_index: 2,
        scheme: Scheme::Proposed,
        numeric: Numeric::F32,
        fingerprint: sixdma_core::fingerprint(4, 4, 3),
        layers: heapless::Vec::from_slice(&UavActor::SHAPES).unwrap(),
        stations_m: None,
        padding: &[],
        weights: &weights_bytes,
    };
    let mut out = vec![0u8; blob::encoded_len_max(weights_bytes.len())];
    let len = blob::encode(&meta, &mut out).unwrap();
    out.truncate(len);
    (out, weights_bytes)
}

#[test]
fn blob_round_trip_and_expectations() {
    let (bytes, weights_bytes) = sample_blob();
    let meta = blob::decode(&bytes).unwrap();
    assert_eq!(meta.weights, &weights_bytes[..]);
    assert_eq!((meta.agent, meta.agent_index, meta.numeric), (AgentKind::Uav, 2, Numeric::F32));
    let fp = sixdma_core::fingerprint(4, 4, 3);
    meta.expect(AgentKind::Uav, 2, fp, &UavActor::SHAPES).unwrap();
    assert_eq!(
        meta.expect(AgentKind::Uav, 2, sixdma_core::fingerprint(4, 5, 3), &UavActor::SHAPES),
        Err(BlobError::FingerprintMismatch { expected: sixdma_core::fingerprint(4, 5, 3), found: fp })
    );
    assert_eq!(meta.expect(AgentKind::Beam, 0, fp, &UavActor::SHAPES), Err(BlobError::WrongAgent));
    assert_eq!(meta.expect(AgentKind::Uav, 2, fp, &Actor::<10, 32, 32, 4>::SHAPES), Err(BlobError::ShapeMismatch));
    assert!(sixdma_core::fingerprint(4, 4, 3) != sixdma_core::fingerprint(4, 4, 2));
    // The weights drive an actor directly from the blob bytes.
    let actor = UavActor::from_weights(meta.numeric, meta.weights).unwrap();
    assert!(actor.forward_f32(&[0.1; 10]).is_ok());
    // The weights sit at a multiple of 4 from the blob start: aligned blob → aligned path.
    let offset = meta.weights.as_ptr() as usize - bytes.as_ptr() as usize;
    assert_eq!(offset % 4, 0);
    let aligned: Vec<u32> = bytes
        .chunks(4)
        .map(|c| {
            let mut w = [0u8; 4];
            w[..c.len()].copy_from_slice(c);
            u32::from_le_bytes(w)
        })
        .collect();
    let aligned_bytes: &[u8] = bytemuck::cast_slice(&aligned);
    let meta2 = blob::decode(&aligned_bytes[..bytes.len()]).unwrap();
    let fast = UavActor::from_weights(meta2.numeric, meta2.weights).unwrap();
    assert!(fast.is_aligned());
    // Unaligned bytes take the decoding path and give the same bits.
    let mut shifted = vec![0u8; 1];
    shifted.extend_from_slice(meta.weights);
    let slow = UavActor::from_weights(Numeric::F32, &shifted[1..]).unwrap();
    assert!(!slow.is_aligned());
    let x = [0.3f32, -0.2, 0.9, 0.0, 1.5, -1.0, 0.25, 0.5, -0.75, 2.0];
    assert_eq!(fast.forward_f32(&x), slow.forward_f32(&x));
    assert_eq!(fast.forward_fixed_f32(&x), slow.forward_fixed_f32(&x));
}

#[test]
fn every_corrupted_byte_and_every_truncation_is_detected() {
    let (bytes, _) = sample_blob();
    for i in 0..bytes.len() {
        for flip in [0x01u8, 0x80, 0xFF] {
            let mut bad = bytes.clone();
            bad[i] ^= flip;
            assert!(blob::decode(&bad).is_err(), "flip {flip:#x} at byte {i} undetected");
        }
    }
    for len in 0..bytes.len() {
        assert!(matches!(blob::decode(&bytes[..len]), Err(BlobError::Truncated { .. })), "truncated to {len}");
    }
}

#[test]
fn each_malformation_has_its_own_error() {
    let (bytes, _) = sample_blob();
    let mut bad = bytes.clone();
    bad[0] = b'X';
    assert_eq!(blob::decode(&bad), Err(BlobError::BadMagic));
    let mut bad = bytes.clone();
    bad[4] = 9;
    assert_eq!(blob::decode(&bad), Err(BlobError::UnsupportedVersion { found: 9 }));
    let mut bad = bytes.clone();
    bad.push(0);
    assert_eq!(blob::decode(&bad), Err(BlobError::TrailingBytes { extra: 1 }));
    let mut bad = bytes.clone();
    bad[20] ^= 0x10;
    assert!(matches!(blob::decode(&bad), Err(BlobError::CrcMismatch { .. })));

    // Bodies that pass the CRC but are wrong inside: re-seal them with a valid CRC.
    let reseal = |body: &[u8]| {
        let mut b = Vec::new();
        b.extend_from_slice(&blob::MAGIC);
        b.extend_from_slice(&blob::FORMAT_VERSION.to_le_bytes());
        b.extend_from_slice(&(body.len() as u32).to_le_bytes());
        b.extend_from_slice(body);
        let crc = blob::crc32(&b);
        b.extend_from_slice(&crc.to_le_bytes());
        b
    };
    let body = &bytes[blob::HEADER_LEN..bytes.len() - blob::CRC_LEN];
    assert_eq!(blob::decode(&reseal(&body[..5])), Err(BlobError::MalformedBody));
    let mut longer = body.to_vec();
    longer.push(0);
    assert_eq!(blob::decode(&reseal(&longer)), Err(BlobError::BodyTrailingBytes { extra: 1 }));
    // Shapes that disagree with the weight bytes.
    let w = [0u8; 8];
    let meta = BlobMeta {
        agent: AgentKind::Beam,
        agent_index: 0,
        scheme: Scheme::Td3,
        numeric: Numeric::F32,
        fingerprint: 1,
        layers: heapless::Vec::from_slice(&UavActor::SHAPES).unwrap(),
        stations_m: None,
        padding: &[],
        weights: &w,
    };
    let mut out = vec![0u8; 256];
    let len = blob::encode(&meta, &mut out).unwrap();
    assert!(matches!(blob::decode(&out[..len]), Err(BlobError::WeightLength { .. })));
    // A NaN weight.
    let mut nan_w = vec![0u8; 4 * UavActor::WORDS];
    nan_w[8..12].copy_from_slice(&f32::NAN.to_le_bytes());
    let meta = BlobMeta { weights: &nan_w, ..meta };
    let mut out = vec![0u8; blob::encoded_len_max(nan_w.len())];
    let len = blob::encode(&meta, &mut out).unwrap();
    assert_eq!(blob::decode(&out[..len]), Err(BlobError::NonFiniteWeight { word: 2 }));
    assert!(matches!(blob::encode(&meta, &mut [0u8; 32]), Err(BlobError::BufferTooSmall { .. })));
}

/// A version-1 blob (no stations field) still decodes, as a blob without stations; a version-2
/// blob carries them through the CRC, and a non-finite station is refused.
#[test]
fn version_1_blobs_still_load_and_version_2_carries_stations() {
    let (v2, weights_bytes) = sample_blob();
    let meta = blob::decode(&v2).unwrap();
    let stations = [[1.0f32, 2.0, 220.0], [-1.0, 2.0, 220.0], [1.0, -2.0, 220.0], [-1.0, -2.0, 220.0]];
    let encode = |m: &BlobMeta<'_>| {
        let mut out = vec![0u8; blob::encoded_len_max(m.weights.len())];
        let n = blob::encode(m, &mut out).unwrap();
        out.truncate(n);
        out
    };
    let with = encode(&BlobMeta { stations_m: Some(stations), ..meta.clone() });
    assert_eq!(blob::decode(&with).unwrap().stations_m, Some(stations));
    // The Option's tag is where the two bodies first differ; a v1 body has no tag.
    let tag = (blob::HEADER_LEN..v2.len()).find(|&i| v2[i] != with[i]).unwrap();
    assert_eq!(v2[tag], 0, "None");
    let body: Vec<u8> = v2[blob::HEADER_LEN..v2.len() - blob::CRC_LEN]
        .iter()
        .enumerate()
        .filter(|(i, _)| i + blob::HEADER_LEN != tag)
        .map(|(_, b)| *b)
        .collect();
    let mut v1 = Vec::new();
    v1.extend_from_slice(&blob::MAGIC);
    v1.extend_from_slice(&blob::FORMAT_VERSION_V1.to_le_bytes());
    v1.extend_from_slice(&(body.len() as u32).to_le_bytes());
    v1.extend_from_slice(&body);
    let crc = blob::crc32(&v1);
    v1.extend_from_slice(&crc.to_le_bytes());
    let old = blob::decode(&v1).unwrap();
    assert_eq!((old.stations_m, old.weights, old.agent_index), (None, &weights_bytes[..], 2));
    // A version 3 is not read.
    let mut v3 = v2.clone();
    v3[4..6].copy_from_slice(&3u16.to_le_bytes());
    assert!(matches!(blob::decode(&v3), Err(BlobError::UnsupportedVersion { found: 3 })));
    // A NaN station is refused by the decoder.
    let mut bad = stations;
    bad[3][1] = f32::NAN;
    let nan = encode(&BlobMeta { stations_m: Some(bad), ..meta });
    assert_eq!(blob::decode(&nan).unwrap_err(), BlobError::NonFiniteStation { station: 3 });
}
