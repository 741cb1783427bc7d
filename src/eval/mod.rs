//! Evaluation: exploration metrics over episode tracks and simulated rollouts (used by
//! `vmsr explore` and the Table 1 evaluation).

pub mod metrics;
pub mod rollout;

pub use metrics::{
    average_distance_to_trajectory, collision_rate, max_geodesic_from_start, ExplorationMetrics,
};
pub use rollout::{run_sim_episode, start_pose, Rollout, RolloutError};
