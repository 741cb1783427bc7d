//! What each fuzz target does with one input, in one place: `fuzz_targets/*.rs` call these
//! under libFuzzer, and `tests/fuzz_replay.rs` calls them on every saved corpus and crash
//! file, so CI re-checks what the fuzzer found without running it.

use std::path::Path;
use vmsr_runtime::create2::{encode_frame, CommandDecoder, Decoded, StreamParser, STREAM_IDS};
use vmsr_runtime::nets::{Contract, Model, Role};

/// Any bytes into the emulator's command decoder: no panic, and every decoded command
/// re-encodes to bytes that decode to the same command.
pub fn command_decoder(data: &[u8]) {
    let mut dec = CommandDecoder::new();
    for &b in data {
        if let Decoded::Command(cmd) = dec.push(b) {
            let bytes = cmd.encode().expect("a decoded command is valid");
            let mut again = CommandDecoder::new();
            let last = bytes.iter().map(|&b| again.push(b)).last();
            assert_eq!(last, Some(Decoded::Command(cmd)));
        }
    }
}

/// Any bytes: the parsers never panic, and a frame the strict parser accepts is present in
/// the input byte for byte (so it passed its checksum; no value comes from a bad frame).
pub fn stream_parser(data: &[u8]) {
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
}

/// Any bytes as a ROS map (YAML text, a NUL byte, then the image): a building or an error,
/// never a panic, an abort or an allocation the map did not earn.
pub fn rosmap(data: &[u8]) {
    let (yaml, image) = match data.iter().position(|&b| b == 0) {
        Some(i) => (&data[..i], &data[i + 1..]),
        None => (data, &[][..]),
    };
    let text = String::from_utf8_lossy(yaml);
    if let Ok(building) =
        vmsr_runtime::map::rosmap::from_bytes(Path::new("fuzz.yaml"), &text, image)
    {
        let g = &building.grid;
        assert!(g.width() > 0 && g.height() > 0, "a loaded map has cells");
    }
}

/// Any bytes as a `.npy` of unsigned bytes: (shape, values) that agree, or an error.
pub fn npy(data: &[u8]) {
    if let Ok((shape, values)) = vmsr_sim::npy::read_u8(data) {
        let n = shape.iter().try_fold(1usize, |n, &d| n.checked_mul(d));
        assert_eq!(
            n,
            Some(values.len()),
            "shape {shape:?} and {} values",
            values.len()
        );
    }
}

/// Any bytes as model metadata (first byte even: `key=value` lines, checked for every role)
/// or as a model file (odd: the rest loaded as the role the first byte picks): a contract,
/// a model or an error, never a panic escaping the loading boundary.
pub fn contract(data: &[u8]) {
    let Some((&first, rest)) = data.split_first() else {
        return;
    };
    let path = Path::new("fuzz.onnx");
    let roles = [
        Role::Inverse,
        Role::Affordance,
        Role::Subroutine,
        Role::Meta,
    ];
    if first % 2 == 0 {
        let props: Vec<(String, String)> = String::from_utf8_lossy(rest)
            .lines()
            .filter_map(|l| l.split_once('='))
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        for role in roles {
            let _ = Contract::from_metadata(path, role, &props);
        }
    } else {
        let role = roles[usize::from(first / 2) % roles.len()];
        let _ = Model::from_bytes(rest, path, role, 1);
    }
}
