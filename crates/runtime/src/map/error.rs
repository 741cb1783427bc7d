//! Why a map was refused: every variant names the file and what was expected, so a person can
//! fix the input without a debugger.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MapError {
    /// The YAML or image is not a regular file, or is over its size limit.
    #[error(transparent)]
    Input(#[from] crate::input::InputError),

    /// The map YAML is not the flat `key: value` file map_server writes.
    #[error("{path}:{line}: {message}")]
    MapYaml {
        path: PathBuf,
        line: usize,
        message: String,
    },

    /// A map YAML key is missing or has a value map_server would refuse.
    #[error("{path}: key `{key}`: {message}")]
    MapKey {
        path: PathBuf,
        key: &'static str,
        message: String,
    },

    /// The map image is malformed; `offset` is the byte where reading stopped making sense.
    #[error("{path}: byte {offset}: {message}")]
    MapImage {
        path: PathBuf,
        offset: usize,
        message: String,
    },

    #[error("{source_name}: the map has no free space (every cell is occupied or unknown)")]
    NoFreeSpace { source_name: String },
}
