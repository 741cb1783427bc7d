//! The goal executor (paper §5.2, hierarchical RL): every L steps the meta-controller μ picks
//! which subroutine z runs next from the view and the goal, h is reset, and π runs z.
//!
//! Semantics, shared with the Python trainer (`tools/vmsr_train/train_hrl.py`) so their
//! success rates compare:
//! - episode start: prev_action = stay, h = 0, option counter 0;
//! - each step, if the counter is 0: z ~ softmax(μ(o, goal)) (argmax in argmax mode), h = 0;
//! - then a ~ softmax(π(o, onehot z, onehot prev_action, h)) (or argmax), h = h_next,
//!   prev_action = a, counter = (counter + 1) mod L, with L = μ's `vmsr.subroutine_length`.
//!
//! The policy (nets, RNG, buffers) is split from the per-episode [`OptionState`], so one
//! policy can run several episodes side by side (an evaluation over a vector environment)
//! while a robot runs one ([`GoalAgent`]). All randomness comes from one seeded ChaCha8 RNG;
//! nothing is allocated per step.

use crate::action::Action;
use crate::agent::{choose, softmax, step_subroutine, AgentError, AgentRing, Decision};
use crate::agent::{Executor, MAX_HIDDEN};
use crate::config::ActionMode;
use crate::nets::{self, GoalTask, InputSpec, Meta, Subroutine};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::Path;

/// How the goal executor takes z and actions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GoalSettings {
    /// Sample from the softmaxes (the trainer's way), or take their argmax (z and action).
    pub action: ActionMode,
    pub seed: u64,
}

/// One episode's option state: the current z, how far into it, the previous action, and the
/// hidden states (newest = the h π sees next).
pub struct OptionState {
    z: usize,
    steps_in_option: usize,
    prev_action: Action,
    ring: AgentRing,
}

impl OptionState {
    /// The state at an episode's start (μ chooses at the next step).
    pub fn reset(&mut self) {
        self.steps_in_option = 0;
        self.prev_action = Action::Stay;
        self.ring.clear();
    }

    /// The subroutine running (meaningless before the first step).
    pub fn z(&self) -> usize {
        self.z
    }

    /// Steps taken in the current option, mod L (0: μ chooses at the next step).
    pub fn steps_in_option(&self) -> usize {
        self.steps_in_option
    }

    pub fn prev_action(&self) -> Action {
        self.prev_action
    }

    /// The hidden-state ring.
    pub fn ring(&self) -> &AgentRing {
        &self.ring
    }
}

/// μ and π with the RNG and the buffers between them, for one robot (batch 1).
pub struct GoalPolicy {
    meta: Meta,
    subroutine: Subroutine,
    settings: GoalSettings,
    rng: ChaCha8Rng,
    l: usize,
    goal: [f32; 2],
    meta_probs: Vec<f32>,
    meta_fresh: bool,
}

impl GoalPolicy {
    /// Builds the policy; μ and π must agree (image, normalisation, K) and be at batch 1.
    pub fn new(
        meta: Meta,
        subroutine: Subroutine,
        settings: GoalSettings,
    ) -> Result<GoalPolicy, AgentError> {
        nets::check_meta_agree(meta.model(), subroutine.model())?;
        for batch in [meta.model().batch(), subroutine.model().batch()] {
            if batch != 1 {
                return Err(AgentError::Batch(batch));
            }
        }
        let k = meta.num_subroutines();
        Ok(GoalPolicy {
            l: meta.subroutine_length().max(1),
            meta,
            subroutine,
            rng: ChaCha8Rng::seed_from_u64(settings.seed),
            settings,
            goal: [0.0; 2],
            meta_probs: vec![0.0; k],
            meta_fresh: false,
        })
    }

    /// Loads `meta.onnx` and `subroutine.onnx` from a model folder.
    pub fn load(dir: &Path, settings: GoalSettings) -> Result<GoalPolicy, AgentError> {
        let meta = Meta::load(&dir.join(nets::META_FILE), 1)?;
        let subroutine = Subroutine::load(&dir.join(nets::SUBROUTINE_FILE), 1, MAX_HIDDEN)?;
        GoalPolicy::new(meta, subroutine, settings)
    }

    /// A fresh episode state for this policy's hidden size.
    pub fn new_state(&self) -> Result<OptionState, AgentError> {
        Ok(OptionState {
            z: 0,
            steps_in_option: 0,
            prev_action: Action::Stay,
            ring: AgentRing::new(self.subroutine.hidden_size())?,
        })
    }

    /// Re-seeds the RNG.
    pub fn reseed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.settings.seed = seed;
    }

    pub fn settings(&self) -> &GoalSettings {
        &self.settings
    }

    /// The image size and normalisation the frame buffer expects.
    pub fn input_spec(&self) -> InputSpec {
        self.subroutine.model().contract().input
    }

    /// K.
    pub fn num_subroutines(&self) -> usize {
        self.meta.num_subroutines()
    }

    /// L: steps per chosen subroutine (μ's, not π's T).
    pub fn option_length(&self) -> usize {
        self.l
    }

    /// The task μ was trained for.
    pub fn task(&self) -> GoalTask {
        self.meta.task()
    }

    /// The nets, for their contracts.
    pub fn meta(&self) -> &Meta {
        &self.meta
    }

    pub fn subroutine(&self) -> &Subroutine {
        &self.subroutine
    }

    /// The goal vector for the next step: (distance m, angle rad counter-clockwise from the
    /// heading), zeros for AreaGoal.
    pub fn set_goal(&mut self, goal: [f32; 2]) {
        self.goal = goal;
    }

    pub fn goal(&self) -> [f32; 2] {
        self.goal
    }

    /// The frame buffer for the next step ([1,3,H,W], normalised): preprocess into it.
    pub fn frame_mut(&mut self) -> Result<&mut [f32], AgentError> {
        Ok(self.subroutine.obs_mut()?)
    }

    /// μ's softmax from the step that last drew z in the last [`step`](Self::step).
    pub fn meta_probs(&self) -> Option<&[f32]> {
        self.meta_fresh.then_some(&self.meta_probs[..])
    }

    /// One step of episode `state` on the frame in [`frame_mut`](Self::frame_mut) and the
    /// goal from [`set_goal`](Self::set_goal).
    pub fn step(&mut self, state: &mut OptionState) -> Result<Decision, AgentError> {
        let new_subroutine = state.steps_in_option == 0;
        self.meta_fresh = false;
        if new_subroutine {
            state.z = self.choose_z()?;
            state.ring.push_zeros();
        }
        let (action, action_probs) = step_subroutine(
            &mut self.subroutine,
            &mut state.ring,
            state.z,
            state.prev_action,
            self.settings.action,
            &mut self.rng,
        )?;
        state.prev_action = action;
        state.steps_in_option = (state.steps_in_option + 1) % self.l;
        Ok(Decision {
            action,
            z: state.z,
            new_subroutine,
            action_probs,
        })
    }

    fn choose_z(&mut self) -> Result<usize, AgentError> {
        let frame = self.subroutine.obs_mut()?;
        let logits = self.meta.logits(frame, self.goal)?;
        softmax(logits, &mut self.meta_probs);
        self.meta_fresh = true;
        Ok(choose(
            &self.meta_probs,
            self.settings.action,
            &mut self.rng,
        ))
    }
}

/// The goal executor for one robot: a policy and its one episode, as the control loop
/// drives it (set the goal, then tick).
pub struct GoalAgent {
    policy: GoalPolicy,
    state: OptionState,
}

impl GoalAgent {
    pub fn new(policy: GoalPolicy) -> Result<GoalAgent, AgentError> {
        let state = policy.new_state()?;
        Ok(GoalAgent { policy, state })
    }

    /// Loads `meta.onnx` and `subroutine.onnx` from a model folder.
    pub fn load(dir: &Path, settings: GoalSettings) -> Result<GoalAgent, AgentError> {
        GoalAgent::new(GoalPolicy::load(dir, settings)?)
    }

    pub fn policy(&self) -> &GoalPolicy {
        &self.policy
    }

    /// The policy alone, to run several episodes side by side.
    pub fn into_policy(self) -> GoalPolicy {
        self.policy
    }

    pub fn state(&self) -> &OptionState {
        &self.state
    }

    pub fn set_goal(&mut self, goal: [f32; 2]) {
        self.policy.set_goal(goal);
    }

    /// Re-seeds the RNG and starts a new episode.
    pub fn reseed(&mut self, seed: u64) {
        self.policy.reseed(seed);
        self.state.reset();
    }
}

impl Executor for GoalAgent {
    fn input_spec(&self) -> InputSpec {
        self.policy.input_spec()
    }
    fn frame_mut(&mut self) -> Result<&mut [f32], AgentError> {
        self.policy.frame_mut()
    }
    fn step(&mut self) -> Result<Decision, AgentError> {
        self.policy.step(&mut self.state)
    }
    fn reset(&mut self) {
        self.state.reset();
    }
    fn chooser_probs(&self) -> Option<&[f32]> {
        self.policy.meta_probs()
    }
}
