//! Any bytes: the parsers never panic, and a frame the strict parser accepts is present in
//! the input byte for byte (so it passed its checksum; no value comes from a bad frame).
#![no_main]

use libfuzzer_sys::fuzz_target;
use vmsr_runtime::create2::{encode_frame, StreamParser, STREAM_IDS};

fuzz_target!(|data: &[u8]| {
    let mut any = StreamParser::new();
    any.feed(data, |_| {});
    let mut strict = StreamParser::expecting(&STREAM_IDS);
    let mut accepted = Vec::new();
    // Split at an input-chosen point: chunking must not change what is found.
    let cut = data.first().map_or(0, |&b| b as usize % (data.len() + 1));
    strict.feed(&data[..cut], |v| accepted.push(*v));
    strict.feed(&data[cut..], |v| accepted.push(*v));
    for v in accepted {
        let frame = encode_frame(&STREAM_IDS, &v).expect("accepted values re-encode");
        assert!(data.windows(frame.len()).any(|w| w == &frame[..]));
    }
});
