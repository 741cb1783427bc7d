//! Why the simulator refused a request: every variant names the split, building or setting at
//! fault and what was expected.

use vmsr_runtime::map::MapError;

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    #[error("unknown split `{name}` (known splits: {known})")]
    UnknownSplit { name: String, known: String },

    #[error("unknown building `{name}` (known buildings: {known})")]
    UnknownBuilding { name: String, known: String },

    /// A building has free space, but not enough of the kind a request needs.
    #[error("building `{building}`: {message}")]
    NotEnoughSpace { building: String, message: String },

    /// A setting handed to the simulator is out of its range.
    #[error("setting `{key}` = {value}: {expected}")]
    Setting {
        key: &'static str,
        value: String,
        expected: &'static str,
    },

    #[error(transparent)]
    Map(#[from] MapError),
}

/// The simulated robot never fails for a device's reasons.
impl vmsr_runtime::hal::Error for SimError {
    fn kind(&self) -> vmsr_runtime::hal::ErrorKind {
        vmsr_runtime::hal::ErrorKind::Other
    }
}
