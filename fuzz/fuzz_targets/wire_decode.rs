//! The frame decoder on any bytes: `wire::FrameReader` splits them at delimiters, and each
//! frame is decoded both as a host and as a device message. Never panics; a frame that
//! decodes re-encodes within the frame limit and decodes to the same message (compared as
//! text: NaN fields are never `==` themselves).
#![no_main]

use libfuzzer_sys::fuzz_target;
use sixdma_core::wire::{self, DeviceMessage, ENCODED_BYTES_MAX, FrameReader, HostMessage, Pushed};

fn round_trip<T: serde::Serialize + for<'de> serde::Deserialize<'de> + core::fmt::Debug>(frame: &[u8]) {
    let mut copy = frame.to_vec();
    let Ok((seq, message)) = wire::decode::<T>(&mut copy) else { return };
    let mut out = [0u8; ENCODED_BYTES_MAX];
    let n = wire::encode(seq, &message, &mut out).expect("a decoded message re-encodes");
    let (seq2, again) = wire::decode::<T>(&mut out[..n - 1]).expect("a re-encoded frame decodes");
    assert_eq!((seq, format!("{message:?}")), (seq2, format!("{again:?}")));
}

fuzz_target!(|data: &[u8]| {
    let mut reader = FrameReader::new();
    for &b in data {
        if let Pushed::Frame(len) = reader.push(b) {
            let frame = reader.frame(len).to_vec();
            round_trip::<HostMessage>(&frame);
            round_trip::<DeviceMessage>(&frame);
        }
    }
});
