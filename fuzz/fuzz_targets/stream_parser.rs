//! `cargo fuzz run stream_parser`: see `bodies::stream_parser`.
#![no_main]

use libfuzzer_sys::fuzz_target;

#[path = "../bodies.rs"]
#[allow(dead_code)]
mod bodies;

fuzz_target!(|data: &[u8]| bodies::stream_parser(data));
