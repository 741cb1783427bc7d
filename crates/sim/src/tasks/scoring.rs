//! When an episode ends, whether it succeeded, its SPL and its rewards.
//!
//! Two success rules:
//! - `paper`: success as soon as the robot is within the goal radius (PointGoal: one forward
//!   step, 0.4 m by default, the finest position the agent controls: from 0.2 m too many goals
//!   sit between reachable positions; AreaGoal: inside the region), within the step budget.
//!   The episode ends on success or when the budget is spent.
//! - `habitat` (Anderson et al. 2018): the agent must say it is done. `Action::Stay` is STOP
//!   under this rule (staying put has no other use in a goal task): it ends the episode, and it
//!   succeeds iff the robot is within 0.2 m of the goal (AreaGoal: inside the region). Passing
//!   through the goal without stopping is not success.
//!
//! SPL = S · l / max(p, l), with l the geodesic shortest path from the start and p the length of
//! the path travelled (Anderson et al. 2018), under both rules.
//!
//! Rewards: `dense` = geodesic progress towards the goal (metres) per step − 0.01 slack, + 10 on
//! success; `sparse` = 10 on success only; `sparse-slack` = sparse − 0.01 per step.

use crate::tasks::error::TaskError;
use vmsr_runtime::action::Action;

/// Reward on success.
pub const SUCCESS_REWARD: f32 = 10.0;
/// Cost of every step under the rewards that have one (it favours short paths).
pub const SLACK_PER_STEP: f32 = 0.01;
/// Habitat's success distance, metres.
pub const HABITAT_RADIUS_M: f32 = 0.2;

/// Which success rule ends and judges episodes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scoring {
    Paper,
    Habitat,
}

/// How a step is rewarded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RewardKind {
    Dense,
    Sparse,
    SparseSlack,
}

impl Scoring {
    pub const NAMES: &'static str = "paper, habitat";

    pub fn parse(name: &str) -> Result<Scoring, TaskError> {
        match name {
            "paper" => Ok(Scoring::Paper),
            "habitat" => Ok(Scoring::Habitat),
            _ => Err(TaskError::UnknownName {
                what: "scoring",
                name: name.to_string(),
                known: Scoring::NAMES,
            }),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Scoring::Paper => "paper",
            Scoring::Habitat => "habitat",
        }
    }

    /// PointGoal's success radius for a robot whose forward step is `step_m`.
    pub fn point_radius_m(self, step_m: f32) -> f32 {
        match self {
            Scoring::Paper => step_m,
            Scoring::Habitat => HABITAT_RADIUS_M,
        }
    }

    /// Judges the step that was the `steps`-th of a `budget`, after which the robot is
    /// `at_goal` (or not).
    pub fn judge(self, action: Action, at_goal: bool, steps: u32, budget: u32) -> Verdict {
        let out_of_steps = steps >= budget;
        match self {
            Scoring::Paper => Verdict {
                done: at_goal || out_of_steps,
                success: at_goal,
            },
            Scoring::Habitat => {
                let stop = action == Action::Stay;
                Verdict {
                    done: stop || out_of_steps,
                    success: stop && at_goal,
                }
            }
        }
    }
}

/// What a scoring rule made of one step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Verdict {
    pub done: bool,
    pub success: bool,
}

impl RewardKind {
    pub const NAMES: &'static str = "dense, sparse, sparse-slack";

    pub fn parse(name: &str) -> Result<RewardKind, TaskError> {
        match name {
            "dense" => Ok(RewardKind::Dense),
            "sparse" => Ok(RewardKind::Sparse),
            "sparse-slack" => Ok(RewardKind::SparseSlack),
            _ => Err(TaskError::UnknownName {
                what: "reward",
                name: name.to_string(),
                known: RewardKind::NAMES,
            }),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            RewardKind::Dense => "dense",
            RewardKind::Sparse => "sparse",
            RewardKind::SparseSlack => "sparse-slack",
        }
    }

    /// The reward of a step that brought the robot `progress_m` closer (geodesically) to the
    /// goal; a non-finite progress (the goal unreachable from one end) counts as none.
    pub fn reward(self, progress_m: f32, success: bool) -> f32 {
        let bonus = if success { SUCCESS_REWARD } else { 0.0 };
        match self {
            RewardKind::Dense => {
                let progress = if progress_m.is_finite() {
                    progress_m
                } else {
                    0.0
                };
                progress - SLACK_PER_STEP + bonus
            }
            RewardKind::Sparse => bonus,
            RewardKind::SparseSlack => bonus - SLACK_PER_STEP,
        }
    }
}

/// Success weighted by path length: S · l / max(p, l); 0 on failure, 1 for a shortest path.
pub fn spl(success: bool, shortest_m: f32, path_m: f32) -> f32 {
    if !success {
        return 0.0;
    }
    let longest = path_m.max(shortest_m);
    if longest > 0.0 && longest.is_finite() {
        shortest_m / longest
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spl_is_one_on_a_shortest_path_and_zero_on_failure() {
        assert_eq!(spl(true, 4.0, 4.0), 1.0);
        assert_eq!(spl(true, 4.0, 3.6), 1.0);
        assert!((spl(true, 4.0, 8.0) - 0.5).abs() < 1e-6);
        assert_eq!(spl(false, 4.0, 4.0), 0.0);
    }

    #[test]
    fn habitat_needs_stop_and_paper_does_not() {
        let paper = Scoring::Paper.judge(Action::Forward, true, 3, 50);
        assert_eq!(
            paper,
            Verdict {
                done: true,
                success: true
            }
        );
        let passing = Scoring::Habitat.judge(Action::Forward, true, 3, 50);
        assert_eq!(
            passing,
            Verdict {
                done: false,
                success: false
            }
        );
        let stop_far = Scoring::Habitat.judge(Action::Stay, false, 3, 50);
        assert_eq!(
            stop_far,
            Verdict {
                done: true,
                success: false
            }
        );
        let out = Scoring::Paper.judge(Action::Forward, false, 50, 50);
        assert_eq!(
            out,
            Verdict {
                done: true,
                success: false
            }
        );
    }

    #[test]
    fn rewards_follow_their_definitions() {
        assert!((RewardKind::Dense.reward(0.4, false) - 0.39).abs() < 1e-6);
        assert!((RewardKind::Dense.reward(f32::NAN, true) - 9.99).abs() < 1e-5);
        assert_eq!(RewardKind::Sparse.reward(0.4, false), 0.0);
        assert_eq!(RewardKind::Sparse.reward(0.4, true), 10.0);
        assert!((RewardKind::SparseSlack.reward(0.0, false) + 0.01).abs() < 1e-6);
        let e = RewardKind::parse("shaped").unwrap_err().to_string();
        assert!(e.contains("reward `shaped`") && e.contains("dense"), "{e}");
    }
}
