//! The three hand-made exploration policies of Table 1. They see only what the base reports
//! (the outcome of their last action), never the map or the camera.
//!
//! - `random`: uniform over the four actions;
//! - `forward-bias`: stay 0, left 0.17, right 0.17, forward 0.66 (the paper's figures, which
//!   sum to 1.0);
//! - `always-forward`: forward until a forward step collides, then rotate by an angle drawn
//!   uniformly from (-π, π], executed as a run of the robot's discrete θ turns (the angle
//!   divided by θ, rounded; left for positive angles), then forward again.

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
}

impl BaselinePolicy {
    /// A policy for a robot whose turns are `turn_rad` each.
    pub fn new(kind: BaselineKind, turn_rad: f32) -> BaselinePolicy {
        BaselinePolicy {
            kind,
            turn_rad,
            pending_turns: 0,
            turn: Action::Left,
        }
    }

    /// The next action, given the outcome of the previous one (`None` at the first step).
    pub fn act(&mut self, last: Option<Outcome>, rng: &mut impl Rng) -> Action {
        match self.kind {
            BaselineKind::Random => Action::ALL[rng.random_range(0..Action::COUNT)],
            BaselineKind::ForwardBias => {
                let i = sample(&FORWARD_BIAS_PROBS, rng.random::<f32>());
                Action::from_index(i).unwrap_or(Action::Forward)
            }
            BaselineKind::AlwaysForward => {
                if last.is_some_and(Outcome::is_collision) {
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

    /// A uniform angle in (-π, π] as a run of discrete turns.
    fn draw_rotation(&mut self, rng: &mut impl Rng) {
        // random_range(-π..π) is [-π, π); negate it for (-π, π].
        let angle = -rng.random_range(-PI..PI);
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
}
