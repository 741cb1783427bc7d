//! Evaluation: exploration metrics over episode tracks and simulated rollouts (used by
//! `vmsr explore`), and the Table 1 protocol (`vmsr eval explore`): baselines, batched
//! subroutine rollouts, statistics, the table, pictures and the consistency study; and the
//! PointGoal success rate of the goal executor (`vmsr eval goto`).

pub mod baselines;
pub mod consistency;
pub mod explore;
pub mod goto;
pub mod metrics;
pub mod pictures;
pub mod rollout;
pub mod stats;
pub mod table;

pub use metrics::{
    average_distance_to_trajectory, collision_rate, max_geodesic_from_start, ExplorationMetrics,
    GeodesicSolver,
};
pub use rollout::{run_sim_episode, start_pose, Rollout, RolloutError};
