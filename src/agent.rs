//! The subroutine executor (paper §3.3): every T steps pick z (from the affordance softmax, or
//! uniformly, or fixed, for ablations), reset the hidden state, then step π with the frame, z
//! and the previous action, and take an action (sampled, or the argmax).
//!
//! The agent knows the nets' roles, not tract. All randomness comes from one seeded ChaCha RNG,
//! so a run is reproducible. Nothing is allocated per step: buffers are sized at construction.

use crate::action::Action;
use crate::config::{ActionMode, ZMode};
use crate::nets::{self, Affordance, InputSpec, NetError, Subroutine};
use crate::ring::{HiddenRing, RingError};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Ring capacity: how many past hidden states are kept for inspection.
pub const RING_CAPACITY: usize = 16;
/// Widest hidden state the runtime accepts.
pub const MAX_HIDDEN: usize = 512;

/// The agent's hidden-state ring.
pub type AgentRing = HiddenRing<RING_CAPACITY, MAX_HIDDEN>;

/// Why the agent could not act.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    #[error(transparent)]
    Net(#[from] NetError),
    #[error(transparent)]
    Ring(#[from] RingError),
    #[error("fixed z = {z} but the models have only K = {k} subroutines")]
    FixedZOutOfRange { z: usize, k: usize },
    #[error("the agent runs one robot: models must be loaded at batch 1, found {0}")]
    Batch(usize),
}

/// How the agent chooses z and actions.
#[derive(Clone, Debug, PartialEq)]
pub struct AgentSettings {
    pub z: ZMode,
    pub action: ActionMode,
    pub seed: u64,
}

/// What the agent decided in one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decision {
    pub action: Action,
    /// The subroutine that chose it.
    pub z: usize,
    /// True when z was (re)drawn this step and h reset.
    pub new_subroutine: bool,
    /// π's softmax over actions.
    pub action_probs: [f32; Action::COUNT],
}

/// The executor over α and π, for one robot (batch 1).
pub struct Agent {
    affordance: Affordance,
    subroutine: Subroutine,
    ring: AgentRing,
    settings: AgentSettings,
    rng: ChaCha8Rng,
    k: usize,
    t: usize,
    steps_in_subroutine: usize,
    z: usize,
    prev_action: Action,
    affordance_probs: Vec<f32>,
    affordance_fresh: bool,
}

impl Agent {
    /// Builds the executor; α and π must agree (image, normalisation, K, T) and be at batch 1.
    pub fn new(
        affordance: Affordance,
        subroutine: Subroutine,
        settings: AgentSettings,
    ) -> Result<Agent, AgentError> {
        nets::check_agree(affordance.model(), subroutine.model())?;
        for batch in [affordance.model().batch(), subroutine.model().batch()] {
            if batch != 1 {
                return Err(AgentError::Batch(batch));
            }
        }
        let k = subroutine.num_subroutines();
        if let ZMode::Fixed(z) = settings.z {
            if z >= k {
                return Err(AgentError::FixedZOutOfRange { z, k });
            }
        }
        let ring = AgentRing::new(subroutine.hidden_size())?;
        let t = subroutine.subroutine_length().max(1);
        let rng = ChaCha8Rng::seed_from_u64(settings.seed);
        Ok(Agent {
            affordance,
            subroutine,
            ring,
            settings,
            rng,
            k,
            t,
            steps_in_subroutine: 0,
            z: 0,
            prev_action: Action::Stay,
            affordance_probs: vec![0.0; k],
            affordance_fresh: false,
        })
    }

    /// Starts a new episode: prev_action = stay, a new z at the next step. The RNG continues.
    pub fn reset(&mut self) {
        self.steps_in_subroutine = 0;
        self.prev_action = Action::Stay;
        self.ring.clear();
        self.affordance_fresh = false;
    }

    /// Re-seeds the RNG (a new rollout with its own seed) and resets the episode.
    pub fn reseed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.settings.seed = seed;
        self.reset();
    }

    /// The image size and normalisation the frame buffer expects.
    pub fn input_spec(&self) -> InputSpec {
        self.subroutine.model().contract().input
    }

    /// K.
    pub fn num_subroutines(&self) -> usize {
        self.k
    }

    /// T.
    pub fn subroutine_length(&self) -> usize {
        self.t
    }

    /// The frame buffer for the next step ([1,3,H,W], normalised): preprocess into it.
    pub fn frame_mut(&mut self) -> Result<&mut [f32], AgentError> {
        Ok(self.subroutine.obs_mut()?)
    }

    /// The hidden-state ring (newest = the h π will see next, within a subroutine).
    pub fn ring(&self) -> &AgentRing {
        &self.ring
    }

    /// α's softmax from the step that last drew z, if it ran (it does not for uniform/fixed z).
    pub fn affordance_probs(&self) -> Option<&[f32]> {
        self.affordance_fresh.then_some(&self.affordance_probs[..])
    }

    pub fn settings(&self) -> &AgentSettings {
        &self.settings
    }

    /// One step on the frame already in [`Agent::frame_mut`].
    pub fn step(&mut self) -> Result<Decision, AgentError> {
        let new_subroutine = self.steps_in_subroutine == 0;
        if new_subroutine {
            self.z = self.choose_z()?;
            self.ring.push_zeros();
        }
        let (action, action_probs) = step_subroutine(
            &mut self.subroutine,
            &mut self.ring,
            self.z,
            self.prev_action,
            self.settings.action,
            &mut self.rng,
        )?;
        self.prev_action = action;
        self.steps_in_subroutine = (self.steps_in_subroutine + 1) % self.t;
        Ok(Decision {
            action,
            z: self.z,
            new_subroutine,
            action_probs,
        })
    }

    fn choose_z(&mut self) -> Result<usize, AgentError> {
        match self.settings.z {
            ZMode::Fixed(z) => {
                self.affordance_fresh = false;
                Ok(z)
            }
            ZMode::Uniform => {
                self.affordance_fresh = false;
                Ok(self.rng.random_range(0..self.k))
            }
            ZMode::Affordance => {
                let frame = self.subroutine.obs_mut()?;
                let dst = self.affordance.obs_mut()?;
                dst.copy_from_slice(frame);
                let logits = self.affordance.run()?;
                softmax(logits, &mut self.affordance_probs);
                self.affordance_fresh = true;
                Ok(sample(&self.affordance_probs, self.rng.random::<f32>()))
            }
        }
    }
}

/// What the control loop needs of an executor: a frame buffer to preprocess into, one step
/// per tick, an episode reset, and the chooser's softmax for the run log. The exploration
/// [`Agent`] (α chooses z) and the goal agent (μ chooses z) both are one.
pub trait Executor {
    /// The image size and normalisation the frame buffer expects.
    fn input_spec(&self) -> InputSpec;
    /// The frame buffer for the next step ([1,3,H,W], normalised).
    fn frame_mut(&mut self) -> Result<&mut [f32], AgentError>;
    /// One step on the frame already in [`Executor::frame_mut`].
    fn step(&mut self) -> Result<Decision, AgentError>;
    /// Starts a new episode (a new z at the next step); the RNG continues.
    fn reset(&mut self);
    /// The softmax of whatever drew z at the last subroutine start, if a net did.
    fn chooser_probs(&self) -> Option<&[f32]>;
}

impl Executor for Agent {
    fn input_spec(&self) -> InputSpec {
        Agent::input_spec(self)
    }
    fn frame_mut(&mut self) -> Result<&mut [f32], AgentError> {
        Agent::frame_mut(self)
    }
    fn step(&mut self) -> Result<Decision, AgentError> {
        Agent::step(self)
    }
    fn reset(&mut self) {
        Agent::reset(self)
    }
    fn chooser_probs(&self) -> Option<&[f32]> {
        self.affordance_probs()
    }
}

/// One π step within a subroutine, shared by every executor: z and the previous action as
/// one-hots, h from the ring's newest state, h_next pushed, and the action taken by `mode`
/// (a sample draws one uniform from `rng`; argmax draws nothing). Returns the action and π's
/// softmax.
pub(crate) fn step_subroutine(
    subroutine: &mut Subroutine,
    ring: &mut AgentRing,
    z: usize,
    prev_action: Action,
    mode: ActionMode,
    rng: &mut ChaCha8Rng,
) -> Result<(Action, [f32; Action::COUNT]), AgentError> {
    subroutine.set_z_and_prev_action(z, prev_action)?;
    let h = ring.newest().unwrap_or(&[]);
    let dst = subroutine.h_mut()?;
    if dst.len() != h.len() {
        return Err(RingError::WrongLength {
            expected: dst.len(),
            found: h.len(),
        }
        .into());
    }
    dst.copy_from_slice(h);
    let (logits, h_next) = subroutine.run()?;
    let mut action_probs = [0f32; Action::COUNT];
    softmax(logits, &mut action_probs);
    ring.push(h_next)?;
    let index = choose(&action_probs, mode, rng);
    Ok((
        Action::from_index(index).unwrap_or(Action::Stay),
        action_probs,
    ))
}

/// An index from `probs` by `mode`: a sample draws one uniform from `rng`, argmax none.
pub(crate) fn choose(probs: &[f32], mode: ActionMode, rng: &mut ChaCha8Rng) -> usize {
    match mode {
        ActionMode::Argmax => argmax(probs),
        ActionMode::Sample => sample(probs, rng.random::<f32>()),
    }
}

/// Numerically stable softmax of `logits` into `out` (same length).
pub fn softmax(logits: &[f32], out: &mut [f32]) {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut sum = 0.0;
    for (o, &l) in out.iter_mut().zip(logits) {
        *o = (l - max).exp();
        sum += *o;
    }
    for o in out.iter_mut() {
        *o /= sum;
    }
}

/// Index of the largest probability (the first on ties).
pub fn argmax(probs: &[f32]) -> usize {
    let mut best = 0;
    for (i, &p) in probs.iter().enumerate() {
        if p > probs[best] {
            best = i;
        }
    }
    best
}

/// Inverse-CDF draw from `probs` with a uniform `u` in [0, 1).
pub fn sample(probs: &[f32], u: f32) -> usize {
    let mut acc = 0.0;
    for (i, &p) in probs.iter().enumerate() {
        acc += p;
        if u < acc {
            return i;
        }
    }
    // Rounding left the sum just under u: take the last action with any mass.
    probs.iter().rposition(|&p| p > 0.0).unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn softmax_sums_to_one_and_is_stable() {
        let mut out = [0.0; 3];
        softmax(&[1000.0, 1000.0, -1000.0], &mut out);
        assert!((out[0] - 0.5).abs() < 1e-6 && out[2] == 0.0);
    }

    #[test]
    fn sample_follows_cdf_and_argmax_takes_first_max() {
        let p = [0.1, 0.0, 0.6, 0.3];
        assert_eq!(sample(&p, 0.05), 0);
        assert_eq!(sample(&p, 0.1), 2);
        assert_eq!(sample(&p, 0.69), 2);
        assert_eq!(sample(&p, 0.95), 3);
        assert_eq!(sample(&p, 1.0), 3);
        assert_eq!(argmax(&[0.2, 0.4, 0.4]), 1);
    }
}
