//! `sixdma beams`'s text entry point, `sixdma_host::slot::beams::beams_command`. Never panics;
//! errors are fine.
//!
//! The optimiser behind it (multistart augmented Lagrangian + L-BFGS) costs milliseconds
//! even on a small geometry, so the whole command runs only on small documents (M ≤
//! `MAX_UAVS` UAVs, N ≤ `MAX_ANTENNAS` elements, J ≤ `MAX_TARGETS` targets). Larger ones
//! go through the part of `beams_command` before the optimiser, `state::parse` and
//! `state::geometry` (validation and channels), and stop there.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sixdma_host::slot::state;

const MAX_UAVS: usize = 2;
const MAX_ANTENNAS: usize = 4;
const MAX_TARGETS: usize = 2;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(parsed) = state::parse(text) else { return };
    let Ok(geo) = state::geometry(&parsed) else { return };
    if geo.uavs_m.len() <= MAX_UAVS && geo.antennas() <= MAX_ANTENNAS && geo.targets_m.len() <= MAX_TARGETS {
        let _ = sixdma_host::slot::beams::beams_command(text);
    }
});
