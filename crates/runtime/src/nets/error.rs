//! Why a model was refused or a net step failed.
//!
//! Every load error names the file and the role it was loaded as, and says what was expected
//! and what was found, so a person can tell a wrong file from a broken one.

use std::path::PathBuf;

/// A model could not be loaded, or a loaded model misbehaved.
#[derive(Debug, thiserror::Error)]
pub enum NetError {
    /// The I/O error is shown in the message, not chained, so it prints once.
    #[error("cannot read model {path} ({role}): {cause}")]
    Read {
        path: PathBuf,
        role: &'static str,
        cause: std::io::Error,
    },
    /// A path that is not a regular file, or one over the model size limit.
    #[error("{role} model {cause}")]
    Input {
        role: &'static str,
        cause: crate::input::InputError,
    },
    #[error("model {path} ({role}) is empty (0 bytes): not an ONNX file")]
    Empty { path: PathBuf, role: &'static str },
    #[error("model {path} ({role}) is not a readable ONNX file ({len} bytes; truncated or corrupt?): {message}")]
    Decode {
        path: PathBuf,
        role: &'static str,
        len: usize,
        message: String,
    },
    #[error("model {path} ({role}): metadata `{key}`: expected {expected}, found {found}")]
    Metadata {
        path: PathBuf,
        role: &'static str,
        key: &'static str,
        expected: String,
        found: String,
    },
    #[error("model {path} ({role}): {what}: expected {expected}, found {found}")]
    Graph {
        path: PathBuf,
        role: &'static str,
        what: String,
        expected: String,
        found: String,
    },
    /// A header field of the ONNX file (IR version, operator set, external data) this runtime
    /// does not handle.
    #[error("model {path} ({role}): {field}: {message}")]
    Unsupported {
        path: PathBuf,
        role: &'static str,
        field: &'static str,
        message: String,
    },
    /// A size from the file (metadata or a tensor's dims) over what may be allocated.
    #[error("model {path} ({role}): {what} is {found}, above the limit of {max}")]
    TooLarge {
        path: PathBuf,
        role: &'static str,
        what: String,
        found: u64,
        max: u64,
    },
    #[error("model {path} ({role}): tract failed to {stage}: {message}")]
    Tract {
        path: PathBuf,
        role: &'static str,
        stage: &'static str,
        message: String,
    },
    #[error("model {path} ({role}): hidden size {hidden} exceeds the runtime's maximum of {max}")]
    HiddenTooLarge {
        path: PathBuf,
        role: &'static str,
        hidden: usize,
        max: usize,
    },
    #[error("models disagree: {what}: {first} says {first_value}, {second} says {second_value}")]
    Mismatch {
        what: &'static str,
        first: PathBuf,
        first_value: String,
        second: PathBuf,
        second_value: String,
    },
    #[error("model {path} ({role}): running failed: {message}")]
    Run {
        path: PathBuf,
        role: &'static str,
        message: String,
    },
    #[error(
        "model {path} ({role}): output `{output}` has a non-finite value {value} at index {index}"
    )]
    NonFinite {
        path: PathBuf,
        role: &'static str,
        output: &'static str,
        index: usize,
        value: f32,
    },
    #[error("model {path} ({role}): input `{input}` expects {expected} values, given {found}")]
    InputLength {
        path: PathBuf,
        role: &'static str,
        input: &'static str,
        expected: usize,
        found: usize,
    },
}
