//! Goal-driven navigation tasks in the simulator (paper §"PointGoal and AreaGoal via HRL",
//! after Anderson et al. 2018), for training RL policies on top of the subroutines.
//!
//! `goal` samples episodes (start, goal, geodesic field), `scoring` turns a step into a reward
//! and decides success and SPL, `env` is one environment rendering into a caller's buffer, and
//! `vec_env` batches N of them over one shared building into contiguous buffers (the layout a
//! learner and the Python binding want).

pub mod env;
pub mod error;
pub mod goal;
pub mod scoring;
pub mod vec_env;

pub use env::{EpisodeInfo, GoalEnv, GoalEnvConfig, Step};
pub use error::TaskError;
pub use goal::{Episode, GoalSampler, Task};
pub use scoring::{RewardKind, Scoring};
pub use vec_env::VecEnv;
