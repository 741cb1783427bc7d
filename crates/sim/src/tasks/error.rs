//! Why a goal task refused a request: each variant names the input at fault and what was
//! expected, so the message alone (also shown to Python callers) says what to fix.

use crate::render::RenderError;
use crate::SimError;

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TaskError {
    #[error("unknown {what} `{name}` (known: {known})")]
    UnknownName {
        /// `task`, `reward` or `scoring`.
        what: &'static str,
        name: String,
        known: &'static str,
    },

    #[error("env {env}: action {value} out of range (expected 0..=3: stay, left, right, forward)")]
    Action { env: usize, value: i64 },

    #[error("actions: {len} given for {expected} environments")]
    ActionCount { len: usize, expected: usize },

    #[error("building `{building}` has no {kind} region for the AreaGoal task")]
    NoRegion { building: String, kind: String },

    #[error("building `{building}`: no {task} episode with the goal {range} after {tries} tries")]
    NoEpisode {
        building: String,
        task: &'static str,
        range: String,
        tries: usize,
    },

    #[error("setting `{key}` = {value}: expected {expected}")]
    Setting {
        key: &'static str,
        value: String,
        expected: &'static str,
    },

    #[error("{what} buffer of {len} elements: expected {expected}")]
    Buffer {
        what: &'static str,
        len: usize,
        expected: usize,
    },

    #[error("step after the episode ended: call reset first")]
    EpisodeOver,

    #[error(transparent)]
    Sim(#[from] SimError),

    #[error("renderer: {0}")]
    Render(#[from] RenderError),
}
