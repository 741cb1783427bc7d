//! `cargo fuzz run command_decoder`: see `bodies::command_decoder`.
#![no_main]

use libfuzzer_sys::fuzz_target;

#[path = "../bodies.rs"]
#[allow(dead_code)]
mod bodies;

fuzz_target!(|data: &[u8]| bodies::command_decoder(data));
