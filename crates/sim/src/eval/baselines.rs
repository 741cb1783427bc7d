//! The three hand-made exploration policies of Table 1. They see only what the base reports
//! (the outcome of their last action), never the map or the camera.
//!
//! - `random`: uniform over the four actions;
//! - `forward-bias`: stay 0, left 0.17, right 0.17, forward 0.66 (the paper's figures, which
//!   sum to 1.0);
//! - `always-forward`: forward until a forward step collides, then rotate by an angle drawn
//!   uniformly from (-π, π], executed as a run of the robot's discrete θ turns (the angle
//!   divided by θ, rounded; left for positive angles), then forward again.
//!
//! The paper's code ran always-forward differently, and its published 72 % collision rate
//! comes from that: the rollouts of a start ran as one batch, each first turned by its own
//! multiple of 30° ([`opening_turns`]) and rotating 1 to 6 turns of 30° either way, and the
//! bump flag a rollout was given was the whole batch's (every rollout's pose unchanged by its
//! last move), so a rollout rotated only when all of them were blocked at once
//! ([`BaselinePolicy::paper_code`], [`BaselinePolicy::act_after`]).

use rand::Rng;
use std::f32::consts::PI;
use vmsr_runtime::action::Action;
use vmsr_runtime::executor::sample;
use vmsr_runtime::hal::Outcome;

/// The forward-bias distribution over (stay, left, right, forward).
pub const FORWARD_BIAS_PROBS: [f32; 4] = [0.0, 0.17, 0.17, 0.66];

/// Which baseline.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BaselineKind {
    Random,
    ForwardBias,
    AlwaysForward,
}

/// One baseline's state for one rollout.
#[derive(Clone, Debug)]
pub struct BaselinePolicy {
    kind: BaselineKind,
    turn_rad: f32,
    /// Turns left to make before going forward again (always-forward), and their direction.
    pending_turns: u32,
    turn: Action,
    /// Rotations as the paper's code drew them (1 to 6 turns of 30°, either way), not the
    /// text's uniform angle.
    code_rotation: bool,
}

impl BaselinePolicy {
    /// A policy for a robot whose turns are `turn_rad` each.
    pub fn new(kind: BaselineKind, turn_rad: f32) -> BaselinePolicy {
        BaselinePolicy {
            kind,
            turn_rad,
            pending_turns: 0,
            turn: Action::Left,
            code_rotation: false,
        }
    }

    /// Always-forward as the paper's code ran rollout `index` of a batch of `batch`: its
    /// [`opening_turns`] first, and rotations of 1 to 6 turns of 30° either way.
    pub fn paper_code(turn_rad: f32, index: usize, batch: usize) -> BaselinePolicy {
        let (turn, count) = opening_turns(index, batch, turn_rad);
        BaselinePolicy {
            pending_turns: count,
            turn,
            code_rotation: true,
            ..BaselinePolicy::new(BaselineKind::AlwaysForward, turn_rad)
        }
    }

    /// The next action, given the outcome of the previous one (`None` at the first step).
    pub fn act(&mut self, last: Option<Outcome>, rng: &mut impl Rng) -> Action {
        self.act_after(last.is_some_and(Outcome::is_collision), rng)
    }

    /// The next action, told whether to react to a bump (always-forward rotates).
    pub fn act_after(&mut self, bumped: bool, rng: &mut impl Rng) -> Action {
        match self.kind {
            BaselineKind::Random => Action::ALL[rng.random_range(0..Action::COUNT)],
            BaselineKind::ForwardBias => {
                let i = sample(&FORWARD_BIAS_PROBS, rng.random::<f32>());
                Action::from_index(i).unwrap_or(Action::Forward)
            }
            BaselineKind::AlwaysForward => {
                if bumped {
                    self.draw_rotation(rng);
                }
                if self.pending_turns > 0 {
                    self.pending_turns -= 1;
                    self.turn
                } else {
                    Action::Forward
                }
            }
        }
    }

    /// A uniform angle in (-π, π] (the paper's code: 30° to 180° either way) as a run of
    /// discrete turns.
    fn draw_rotation(&mut self, rng: &mut impl Rng) {
        let angle = if self.code_rotation {
            let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            sign * (rng.random_range(1..=6) as f32) * 30f32.to_radians()
        } else {
            // random_range(-π..π) is [-π, π); negate it for (-π, π].
            -rng.random_range(-PI..PI)
        };
        let turns = if self.turn_rad > 0.0 {
            (angle / self.turn_rad).round()
        } else {
            0.0
        };
        self.turn = if turns >= 0.0 {
            Action::Left
        } else {
            Action::Right
        };
        self.pending_turns = turns.abs() as u32;
    }
}

/// The turns rollout `index` of a batch of `batch` makes before its first forward in the
/// paper's code: multiples of 30° spaced by `ceil(12 / batch)`, left up to 180°, right past
/// it, as a run of the robot's `turn_rad` turns. A batch of 5: 0°, 90° left, 180°, 90° right,
/// 0°.
pub fn opening_turns(index: usize, batch: usize, turn_rad: f32) -> (Action, u32) {
    let step = 12usize.div_ceil(batch.max(1));
    let r = step * index;
    let (turn, thirties) = if r > 6 {
        (Action::Right, 12i64 - r as i64)
    } else {
        (Action::Left, r as i64)
    };
    // Past 360° the count is negative, and the paper's code turns nothing (the last rollout
    // of a batch of 8).
    let angle = (thirties.max(0) as f32) * 30f32.to_radians();
    let count = if turn_rad > 0.0 {
        (angle / turn_rad).round() as u32
    } else {
        0
    };
    (turn, count)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn frequencies(kind: BaselineKind) -> [f64; 4] {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut p = BaselinePolicy::new(kind, 30f32.to_radians());
        let mut counts = [0f64; 4];
        let n = 20_000;
        for _ in 0..n {
            counts[p.act(Some(Outcome::Moved), &mut rng).index()] += 1.0;
        }
        counts.map(|c| c / n as f64)
    }

    #[test]
    fn random_and_forward_bias_follow_their_distributions() {
        for f in frequencies(BaselineKind::Random) {
            assert!((f - 0.25).abs() < 0.015, "{f}");
        }
        let f = frequencies(BaselineKind::ForwardBias);
        for (got, want) in f.iter().zip(FORWARD_BIAS_PROBS) {
            assert!((got - want as f64).abs() < 0.015, "{f:?}");
        }
    }

    #[test]
    fn always_forward_turns_a_run_after_each_collision() {
        let turn = 30f32.to_radians();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut p = BaselinePolicy::new(BaselineKind::AlwaysForward, turn);
        assert_eq!(p.act(None, &mut rng), Action::Forward);
        assert_eq!(p.act(Some(Outcome::Moved), &mut rng), Action::Forward);
        let mut runs = Vec::new();
        for _ in 0..400 {
            // Collide, then count the turns before the next forward.
            let mut a = p.act(Some(Outcome::Collided), &mut rng);
            let mut run = 0i32;
            while a != Action::Forward {
                run += if a == Action::Left { 1 } else { -1 };
                assert!(matches!(a, Action::Left | Action::Right));
                a = p.act(Some(Outcome::Turned), &mut rng);
            }
            runs.push(run);
        }
        // 180° / 30° = 6 turns at most each way; both directions and a straight-on draw occur.
        assert!(runs.iter().all(|r| r.abs() <= 6), "{runs:?}");
        assert!(runs.iter().any(|&r| r > 0) && runs.iter().any(|&r| r < 0));
        assert!(runs.contains(&0));
    }

    #[test]
    fn opening_turns_spread_a_batch_as_the_paper_code_did() {
        let t = 30f32.to_radians();
        let got: Vec<(Action, u32)> = (0..5).map(|i| opening_turns(i, 5, t)).collect();
        assert_eq!(
            got,
            [
                (Action::Left, 0),
                (Action::Left, 3),
                (Action::Left, 6),
                (Action::Right, 3),
                (Action::Right, 0)
            ]
        );
        // A batch of 8 (the paper code's default): 0, 60, 120, 180° left, 120, 60, 0° right,
        // and nothing for the eighth (its count is negative there).
        let counts: Vec<u32> = (0..8).map(|i| opening_turns(i, 8, t).1).collect();
        assert_eq!(counts, [0, 2, 4, 6, 4, 2, 0, 0]);
        // 45° turns: 90° is two of them.
        assert_eq!(opening_turns(1, 5, 45f32.to_radians()), (Action::Left, 2));
    }

    #[test]
    fn paper_code_always_forward_turns_first_then_only_when_told() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut p = BaselinePolicy::paper_code(30f32.to_radians(), 3, 5);
        for _ in 0..3 {
            assert_eq!(p.act_after(false, &mut rng), Action::Right);
        }
        // Blocked but not told: it goes on forward.
        for _ in 0..5 {
            assert_eq!(p.act_after(false, &mut rng), Action::Forward);
        }
        // Told: 1 to 6 turns, never none, both ways over many bumps.
        let mut runs = Vec::new();
        for _ in 0..300 {
            let mut a = p.act_after(true, &mut rng);
            let mut run = 0i32;
            while a != Action::Forward {
                run += if a == Action::Left { 1 } else { -1 };
                a = p.act_after(false, &mut rng);
            }
            runs.push(run);
        }
        assert!(runs.iter().all(|r| (1..=6).contains(&r.abs())), "{runs:?}");
        assert!(runs.iter().any(|&r| r > 0) && runs.iter().any(|&r| r < 0));
    }
}
