//! The controller-only image's receive path on any bytes: `FrameReader` then
//! `Responder::answer` (safe mode, after a valid mission), as the UART feeds them. Never
//! panics; every reply encodes into a frame; a refused frame leaves the controller's state
//! as it was.
//!
//! Input: byte 0 is a mode. Bit 0 set: the rest is frames' raw contents (header and message),
//! split at 0xFF, each given a correct CRC-32 and COBS, so mutations reach the message
//! decoder and the exchange's rules; clear: the rest goes to the reader as it is.
#![no_main]

use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use sixdma_core::controller::InferenceMode;
use sixdma_core::scenario::Scenario;
use sixdma_core::wire::{self, DeviceMessage, ENCODED_BYTES_MAX, FRAME_BYTES_MAX, FrameReader, HostMessage, NoClock, Pushed, Responder};

fn feed(responder: &mut Responder<'_, InferenceMode, NoClock>, reader: &mut FrameReader, bytes: &[u8]) {
    let mut out = [0u8; ENCODED_BYTES_MAX];
    for &b in bytes {
        let Pushed::Frame(len) = reader.push(b) else { continue };
        // Compared as text: a state may hold NaN (from NaN inputs), which is never `==` itself.
        let before = format!("{:?}", responder.state());
        let (seq, reply) = responder.answer(reader.frame(len));
        assert!(wire::encode(seq, &reply, &mut out).is_some(), "every reply fits a frame: {reply:?}");
        if let DeviceMessage::Refused(_) = reply {
            assert_eq!(format!("{:?}", responder.state()), before, "a refused frame changed the state");
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else { return };
    // Every input starts from the same responder, the mission already set (its planning is
    // the same every time, and would dominate each run).
    static MISSION_SET: OnceLock<Responder<'static, InferenceMode, NoClock>> = OnceLock::new();
    let mut responder = MISSION_SET
        .get_or_init(|| {
            let mut r = Responder::new(None, NoClock);
            let mut first = [0u8; ENCODED_BYTES_MAX];
            let n = wire::encode(0, &HostMessage::Mission(Scenario::paper_default()), &mut first).expect("the mission fits");
            feed(&mut r, &mut FrameReader::new(), &first[..n]);
            r
        })
        .clone();
    let mut reader = FrameReader::new();
    if mode & 1 == 0 {
        feed(&mut responder, &mut reader, rest);
        return;
    }
    for raw in rest.split(|b| *b == 0xFF) {
        let mut framed = [0u8; FRAME_BYTES_MAX];
        let len = raw.len().min(FRAME_BYTES_MAX - 4);
        framed[..len].copy_from_slice(&raw[..len]);
        let crc = sixdma_core::blob::crc32(&framed[..len]).to_le_bytes();
        framed[len..len + 4].copy_from_slice(&crc);
        let mut encoded = [0u8; ENCODED_BYTES_MAX + 8];
        if let Some(m) = wire::encode_raw(&framed[..len + 4], &mut encoded) {
            feed(&mut responder, &mut reader, &encoded[..m]);
        }
    }
});
