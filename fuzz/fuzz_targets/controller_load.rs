//! `Controller::load` with one slot's blob fuzzed and the other five valid (zero weights,
//! one scheme), so that every slot's loader is reached; a controller that loads then runs
//! one forward pass of the fuzzed slot's actor. Never panics.
//!
//! Input: byte 0 picks the slot (mod 6: UAV 0..=3, beam, 6DMA), byte 1 is the blob mode of
//! `blob_input` plus bit 3 (Q16.16 storage for the five valid blobs) and bit 4 (the
//! Q16.16 forward pass instead of f32); the rest is the fuzzed blob (or body).
//!
//! Only the fuzzed slot's actor runs: a forward pass of all six actors (in both modes)
//! costs milliseconds in an instrumented build and held the target at ~200 exec/s.
#![no_main]

use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use sixdma_core::blob::{self, AgentKind, BlobMeta, Scheme};
use sixdma_core::controller::{Controller, InferenceMode, WeightBlobs};
use sixdma_core::mlp::{LayerShape, Numeric};
use sixdma_core::scenario::{
    BeamActor, FINGERPRINT, OBS_BEAM, OBS_SIXDMA, OBS_UAV, SixDmaActor, UAVS, UavActor,
};

#[path = "blob_input.rs"]
mod blob_input;

const SLOTS: usize = UAVS + 2;

fn valid_blob(agent: AgentKind, index: u8, numeric: Numeric, shapes: &[LayerShape]) -> blob_input::Placed {
    let words: usize = shapes.iter().map(|s| s.words()).sum();
    let weights = vec![0u8; 4 * words];
    let mut layers = heapless::Vec::new();
    for s in shapes {
        layers.push(*s).expect("at most MAX_LAYERS layers");
    }
    let meta = BlobMeta { agent, agent_index: index, scheme: Scheme::Proposed, numeric, fingerprint: FINGERPRINT, layers, stations_m: None, padding: &[], weights: &weights };
    let mut out = vec![0u8; blob::encoded_len_max(weights.len())];
    let n = blob::encode(&meta, &mut out).expect("encode");
    blob_input::Placed::new(&out[..n], 0)
}

fn valid_set(numeric: Numeric) -> Vec<blob_input::Placed> {
    let mut set: Vec<_> = (0..UAVS).map(|m| valid_blob(AgentKind::Uav, m as u8, numeric, &UavActor::SHAPES)).collect();
    set.push(valid_blob(AgentKind::Beam, 0, numeric, &BeamActor::SHAPES));
    set.push(valid_blob(AgentKind::SixDma, 0, numeric, &SixDmaActor::SHAPES));
    set
}

static F32_SET: OnceLock<Vec<blob_input::Placed>> = OnceLock::new();
static Q16_SET: OnceLock<Vec<blob_input::Placed>> = OnceLock::new();

fuzz_target!(|data: &[u8]| {
    let [slot, mode, rest @ ..] = data else { return };
    let slot = usize::from(*slot) % SLOTS;
    let set = if mode & 8 != 0 { Q16_SET.get_or_init(|| valid_set(Numeric::Q16_16)) } else { F32_SET.get_or_init(|| valid_set(Numeric::F32)) };
    let fuzzed = blob_input::blob_from(*mode, rest);
    let pick = |i: usize| if i == slot { fuzzed.bytes() } else { set[i].bytes() };
    let blobs = WeightBlobs { uav: core::array::from_fn(pick), beam: pick(UAVS), sixdma: pick(UAVS + 1) };
    let pass = if mode & 16 != 0 { InferenceMode::Fixed } else { InferenceMode::F32 };
    let Ok(ctrl) = Controller::load(&blobs, pass) else { return };
    let _ = (ctrl.scheme(), ctrl.storage(), ctrl.weights_aligned(), ctrl.beam_head(), ctrl.blob_crcs());
    match slot {
        m if m < UAVS => drop(ctrl.infer_uav(m, &[0.5; OBS_UAV])),
        m if m == UAVS => drop(ctrl.infer_beam(&[0.5; OBS_BEAM])),
        _ => drop(ctrl.infer_sixdma(&[0.5; OBS_SIXDMA])),
    }
});
