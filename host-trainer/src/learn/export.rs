//! Export: trained actors → weight blobs in the core's format (docs/weight-blob.md), one per
//! agent: `uav0.blob … uav{M-1}.blob`, `beam.blob`, `sixdma.blob`, in f32 (`weights/`) and
//! Q16.16 (`weights-q16/`).

use std::path::{Path, PathBuf};

use sixdma_core::blob::{self, AgentKind, BlobMeta, Scheme};
use sixdma_core::mlp::{LayerShape, Numeric};
use sixdma_core::scenario::{SixDmaActor, UAVS, UavLayout};

use super::hdrl::{Checkpoint, write_atomic};
use super::nets::EnsembleWeights;

/// One member's weights in the core's word order: per layer `W` row-major `outputs × inputs`
/// (burn stores `[inputs, outputs]`, so this transposes), then the bias.
pub fn member_words(w: &EnsembleWeights, member: usize) -> Vec<f32> {
    let s = w.shape;
    let dims = [(s.inputs, s.hidden1), (s.hidden1, s.hidden2), (s.hidden2, s.outputs)];
    let mut out = Vec::new();
    for (layer, (n_in, n_out)) in dims.iter().enumerate() {
        let wv = &w.values[2 * layer];
        let bv = &w.values[2 * layer + 1];
        let base = member * n_in * n_out;
        for o in 0..*n_out {
            for i in 0..*n_in {
                out.push(wv[base + i * n_out + o]);
            }
        }
        out.extend_from_slice(&bv[member * n_out..(member + 1) * n_out]);
    }
    out
}

/// Encodes one blob for the default observation layout.
pub fn encode_blob(
    agent: AgentKind,
    index: u8,
    scheme: Scheme,
    numeric: Numeric,
    shapes: &[LayerShape],
    words: &[f32],
) -> Result<Vec<u8>, String> {
    encode_blob_for(UavLayout::Plain, None, agent, index, scheme, numeric, shapes, words)
}

/// Encodes one blob of a run on observation layout `layout` (its fingerprint); a UAV blob
/// carries `stations_m`, the hover stations of a layout-4 run.
#[allow(clippy::too_many_arguments)]
pub fn encode_blob_for(
    layout: UavLayout,
    stations_m: Option<[[f32; 3]; UAVS]>,
    agent: AgentKind,
    index: u8,
    scheme: Scheme,
    numeric: Numeric,
    shapes: &[LayerShape],
    words: &[f32],
) -> Result<Vec<u8>, String> {
    let bytes: Vec<u8> = match numeric {
        Numeric::F32 => words.iter().flat_map(|w| w.to_le_bytes()).collect(),
        Numeric::Q16_16 => words.iter().flat_map(|w| sixdma_core::mlp::to_q16(*w).to_bits().to_le_bytes()).collect(),
    };
    let meta = BlobMeta {
        agent,
        agent_index: index,
        scheme,
        numeric,
        fingerprint: layout.fingerprint(),
        layers: heapless::Vec::from_slice(shapes).map_err(|_| "too many layers".to_string())?,
        stations_m: if agent == AgentKind::Uav { stations_m } else { None },
        padding: &[],
        weights: &bytes,
    };
    let mut out = vec![0u8; blob::encoded_len_max(bytes.len())];
    let len = blob::encode(&meta, &mut out).map_err(|e| format!("{e:?}"))?;
    out.truncate(len);
    Ok(out)
}

/// Writes every agent's blob for a checkpoint into `dir/weights` and `dir/weights-q16`, on
/// the run's observation `layout` (`TrainConfig::uav_layout`), which every blob carries, and
/// with a layout-4 run's hover stations (`TrainConfig::stations_m`) in its UAV blobs.
pub fn export_run(run_dir: &Path, scheme: Scheme, layout: UavLayout, stations_m: Option<[[f32; 3]; UAVS]>) -> Result<Vec<PathBuf>, String> {
    let bytes =
        std::fs::read(run_dir.join("checkpoint.bin")).map_err(|e| format!("cannot read {}/checkpoint.bin: {e}", run_dir.display()))?;
    let ck = Checkpoint::from_bytes(&bytes)?;
    let (uav, beam) = (&ck.layer2.actors[0], &ck.layer2.actors[1]);
    let six = &ck.layer1.actors[0];
    if uav.shape.inputs != layout.obs_dim() {
        return Err(format!(
            "the checkpoint's UAV actors take {} inputs, observation layout {} has {}",
            uav.shape.inputs,
            layout.version(),
            layout.obs_dim()
        ));
    }
    let uav_shapes = layout.shapes();
    let mut written = Vec::new();
    for (sub, numeric) in [("weights", Numeric::F32), ("weights-q16", Numeric::Q16_16)] {
        let dir = run_dir.join(sub);
        std::fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        // (file name, agent, index, layer shapes, weight words)
        type Job<'a> = (String, AgentKind, u8, &'a [LayerShape], Vec<f32>);
        let mut jobs: Vec<Job> = Vec::new();
        for m in 0..UAVS {
            // A shared UAV actor (one member) goes into every UAV's blob, the same bytes each
            // (agent index SHARED_UAV_INDEX), so a firmware image stores it once.
            let (member, index) = if uav.shape.members == 1 { (0, sixdma_core::blob::SHARED_UAV_INDEX) } else { (m, m as u8) };
            jobs.push((format!("uav{m}.blob"), AgentKind::Uav, index, &uav_shapes, member_words(uav, member)));
        }
        // The structured head's blob differs only in its output width (how the core tells them apart).
        let beam_shapes: &[LayerShape] = &sixdma_core::beam_head::BeamHead::from_outputs(beam.shape.outputs)
            .unwrap_or(sixdma_core::beam_head::BeamHead::Direct)
            .shapes();
        jobs.push(("beam.blob".into(), AgentKind::Beam, 0, beam_shapes, member_words(beam, 0)));
        jobs.push(("sixdma.blob".into(), AgentKind::SixDma, 0, &SixDmaActor::SHAPES, member_words(six, 0)));
        for (name, kind, index, shapes, words) in jobs {
            let blob = encode_blob_for(layout, stations_m, kind, index, scheme, numeric, shapes, &words)?;
            let path = dir.join(name);
            write_atomic(&path, &blob)?;
            written.push(path);
        }
    }
    Ok(written)
}
