//! `sixdma_core::blob::decode` on any bytes: never panics; what it accepts re-encodes with
//! `blob::encode` and decodes to the same metadata (the padding aside), and `expect`
//! answers for every agent.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sixdma_core::blob::{self, AgentKind, BlobMeta};
use sixdma_core::scenario::{BeamActor, FINGERPRINT, SixDmaActor, UavActor};

#[path = "blob_input.rs"]
mod blob_input;

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else { return };
    let placed = blob_input::blob_from(mode, rest);
    let Ok(meta) = blob::decode(placed.bytes()) else { return };

    for (agent, shapes) in [
        (AgentKind::Uav, &UavActor::SHAPES[..]),
        (AgentKind::Beam, &BeamActor::SHAPES[..]),
        (AgentKind::SixDma, &SixDmaActor::SHAPES[..]),
    ] {
        let _ = meta.expect(agent, meta.agent_index, FINGERPRINT, shapes);
    }

    // Round trip through the encoder.
    let mut out = vec![0u8; blob::encoded_len_max(meta.weights.len())];
    let n = blob::encode(&meta, &mut out).expect("encode of a decoded blob");
    let again = blob::decode(&out[..n]).expect("decode of a re-encoded blob");
    assert_eq!(BlobMeta { padding: &[], ..again }, BlobMeta { padding: &[], ..meta });
});
