//! Any bytes into the emulator's command decoder: no panic, and every decoded command
//! re-encodes to bytes that decode to the same command.
#![no_main]

use libfuzzer_sys::fuzz_target;
use vmsr_runtime::create2::{CommandDecoder, Decoded};

fuzz_target!(|data: &[u8]| {
    let mut dec = CommandDecoder::new();
    for &b in data {
        if let Decoded::Command(cmd) = dec.push(b) {
            let bytes = cmd.encode().expect("a decoded command is valid");
            let mut again = CommandDecoder::new();
            let last = bytes.iter().map(|&b| again.push(b)).last();
            assert_eq!(last, Some(Decoded::Command(cmd)));
        }
    }
});
