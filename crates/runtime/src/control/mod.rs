//! The control loop over a camera, the agent and a base, with preprocessing and the run log.
//! It knows the agent and the hardware traits, not the nets' internals or any concrete device.

pub mod goal_loop;
pub mod preprocess;
pub mod run_log;
pub mod run_loop;

pub use goal_loop::{AreaGoal, Goal, GoalReport, PointGoal};
pub use preprocess::{PreprocessError, Preprocessor};
pub use run_log::{ReadLog, RunLog, StepEntry, StepRecord};
pub use run_loop::{
    Acted, ControlLoop, EpisodeReport, FrameSink, LoopError, Progress, Tick, CAPTURE_RETRIES,
    NOMINAL_TICK_S,
};
