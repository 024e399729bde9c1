//! The scenario reader (`sixdma_host::scenario::file`): `ScenarioFile::parse` on any UTF-8
//! text, then `to_scenario` (the conversion to the core's units and `Scenario::validate`).
//! Never panics; errors are fine.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sixdma_host::scenario::file::ScenarioFile;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(file) = ScenarioFile::parse(text) else { return };
    let _ = file.to_scenario();
});
