//! Fuzz the decoders of untrusted bytes (issue 7): the frame decoder (`decode_any`, which
//! checks the header and decodes the body of any kind) and the message-log reader. Neither
//! may panic, and a frame that decodes must encode back to the same bytes (the encoding is
//! canonical, which `memas replay`'s byte comparison relies on).
//!
//! Run: `cd bus/fuzz && RUSTC_BOOTSTRAP=1 cargo fuzz run decode_frame -- -max_total_time=600`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use memas_bus::messages::{decode_any, Body};

fuzz_target!(|data: &[u8]| {
    if let Ok((h, body)) = decode_any(data) {
        let again = match &body {
            Body::Hello(b) => memas_bus::encode(&h, b),
            Body::Obs(b) => memas_bus::encode(&h, b),
            Body::Act(b) => memas_bus::encode(&h, b),
            Body::Report(b) => memas_bus::encode(&h, b),
            Body::DemoRequest(b) => memas_bus::encode(&h, b),
            Body::Demo(b) => memas_bus::encode(&h, b),
            Body::Control(b) => memas_bus::encode(&h, b),
            Body::Status(b) => memas_bus::encode(&h, b),
            Body::Tuples(b) => memas_bus::encode(&h, b),
            Body::Heartbeat(b) => memas_bus::encode(&h, b),
        }
        .expect("a decoded frame encodes");
        assert_eq!(again, data, "decode then encode changed the frame");
    }
    let _ = memas_bus::record::read_log(data);
});
