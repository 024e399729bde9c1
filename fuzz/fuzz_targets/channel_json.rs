//! `sixdma channel`'s whole text entry point, `sixdma_host::slot::state::channel_command`: parse
//! the state JSON, validate it, compute the channels, check the beams, evaluate. Never
//! panics; errors are fine. The work is linear in the input (M·N channel entries, N² element
//! pairs), so libFuzzer's input-length limit keeps each execution short.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let _ = sixdma_host::slot::state::channel_command(text);
});
