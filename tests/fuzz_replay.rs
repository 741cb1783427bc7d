//! The fuzzers' findings, re-checked on every CI run without running a fuzzer: each target's
//! body (`fuzz/bodies.rs`, the same code `cargo fuzz run` calls) over its saved corpus
//! (`fuzz/corpus/<target>/`) and any crash cases kept beside it (`fuzz/artifacts/<target>/`).

#[path = "../fuzz/bodies.rs"]
mod bodies;

use std::path::{Path, PathBuf};

fn files(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut out: Vec<PathBuf> = entries
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    out.sort();
    out
}

/// Runs `body` on every saved input of `target`; a target with no corpus fails (a corpus that
/// went missing must not pass for one that holds no crash).
fn replay(target: &str, body: fn(&[u8])) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz");
    let corpus = files(&root.join("corpus").join(target));
    assert!(
        !corpus.is_empty(),
        "fuzz/corpus/{target}/ is empty or missing"
    );
    let crashes = files(&root.join("artifacts").join(target));
    for path in corpus.iter().chain(&crashes) {
        let bytes = std::fs::read(path).unwrap();
        let result = std::panic::catch_unwind(|| body(&bytes));
        assert!(result.is_ok(), "{} fails `{target}`", path.display());
    }
}

#[test]
fn stream_parser_corpus() {
    replay("stream_parser", bodies::stream_parser);
}

#[test]
fn command_decoder_corpus() {
    replay("command_decoder", bodies::command_decoder);
}

#[test]
fn rosmap_corpus() {
    replay("rosmap", bodies::rosmap);
}

#[test]
fn npy_corpus() {
    replay("npy", bodies::npy);
}

#[test]
fn contract_corpus() {
    replay("contract", bodies::contract);
}
