//! The paper's executor, written once (§3.3; §5.2 for goals): every L steps a [`Chooser`]
//! picks the subroutine z, the hidden state is reset to zero and the previous action to "stay"
//! (as every training clip starts), and π steps with the frame, z and the previous action; the
//! action is sampled from π's softmax (or its argmax).
//!
//! What varies is the chooser: α's softmax (the paper's exploration), uniform or fixed z
//! (ablations, the consistency study; [`ExploreChooser`]), or the meta-controller μ from the view and a goal. The
//! same [`Executor`] runs one robot (batch 1, [`Agent`]) and many episodes side by side
//! (batch N, the evaluations): each episode has its own [`EpisodeState`], each row draws from
//! the RNG it is handed, so a row's draws do not depend on its neighbours.
//!
//! Draw order, per row and per step: the chooser's draw (when z is due), then the action's. All
//! randomness is seeded ChaCha8; nothing is allocated per step.

use crate::action::Action;
use crate::config::{ActionMode, PrevAction, ZMode};
use crate::hal::Outcome;
use crate::nets::{self, Affordance, GoalTask, InputSpec, Meta, NetError, Subroutine};
use crate::ring::{HiddenRing, RingError};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;

/// Ring capacity: how many past hidden states are kept for inspection.
pub const RING_CAPACITY: usize = 16;
/// Widest hidden state the runtime accepts.
pub const MAX_HIDDEN: usize = 512;

/// An episode's hidden-state ring: fixed-size, no heap of its own (on the robot it lives in
/// the agent; a batch of episodes keeps one per row).
pub type AgentRing = HiddenRing<RING_CAPACITY, MAX_HIDDEN>;

/// Why the executor could not act.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    #[error(transparent)]
    Net(#[from] NetError),
    #[error(transparent)]
    Ring(#[from] RingError),
    #[error("fixed z = {z} but the models have only K = {k} subroutines")]
    FixedZOutOfRange { z: usize, k: usize },
    #[error("z from the affordance model, but no affordance model is loaded (a policy alone runs uniform or fixed z)")]
    NoAffordance,
    #[error("the agent runs one robot: models must be loaded at batch 1, found {0}")]
    Batch(usize),
    #[error("the chooser runs at batch {chooser}, π at batch {subroutine}")]
    BatchMismatch { chooser: usize, subroutine: usize },
    #[error("the chooser picks among K = {chooser} subroutines, π has K = {subroutine}")]
    KMismatch { chooser: usize, subroutine: usize },
    #[error("the chooser's frames hold {expected} values, π's {found}")]
    FrameLength { expected: usize, found: usize },
    #[error("a step of {rows} episodes with {rngs} RNGs and room for {decisions} decisions on a batch of {batch}")]
    Rows {
        rows: usize,
        rngs: usize,
        decisions: usize,
        batch: usize,
    },
}

/// What the executor decided for one episode in one step.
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

impl Decision {
    /// A placeholder to fill decision buffers with.
    pub const NONE: Decision = Decision {
        action: Action::Stay,
        z: 0,
        new_subroutine: false,
        action_probs: [0.0; Action::COUNT],
    };
}

/// Where one episode is: the running z, steps taken in it, the previous action, and the
/// hidden states (newest = the h π sees next).
pub struct EpisodeState {
    z: usize,
    steps_in_subroutine: usize,
    prev_action: Action,
    ring: AgentRing,
}

impl EpisodeState {
    /// An episode's start for π's hidden size: z is chosen at the next step.
    pub fn new(hidden_size: usize) -> Result<EpisodeState, AgentError> {
        Ok(EpisodeState {
            z: 0,
            steps_in_subroutine: 0,
            prev_action: Action::Stay,
            ring: AgentRing::new(hidden_size)?,
        })
    }

    /// Back to an episode's start (prev_action = stay, h = 0, z chosen at the next step).
    pub fn reset(&mut self) {
        self.steps_in_subroutine = 0;
        self.prev_action = Action::Stay;
        self.ring.clear();
    }

    /// The subroutine running (meaningless before the first step).
    pub fn z(&self) -> usize {
        self.z
    }

    /// Steps taken in the current subroutine, mod L (0: z is chosen at the next step).
    pub fn steps_in_subroutine(&self) -> usize {
        self.steps_in_subroutine
    }

    pub fn prev_action(&self) -> Action {
        self.prev_action
    }

    pub fn ring(&self) -> &AgentRing {
        &self.ring
    }
}

/// Picks z for the episodes whose subroutine is due. Implemented by α, uniform, fixed and μ.
pub trait Chooser {
    /// K: how many subroutines it picks among.
    fn num_subroutines(&self) -> usize;
    /// The batch it runs at, if a net fixes one.
    fn batch(&self) -> Option<usize> {
        None
    }
    /// Steps per chosen subroutine, given π's T (μ was trained with its own L).
    fn period(&self, subroutine_length: usize) -> usize {
        subroutine_length
    }
    /// Checks it agrees with π beyond K (α: image, normalisation, T; μ: image, normalisation).
    fn check(&self, _subroutine: &Subroutine) -> Result<(), AgentError> {
        Ok(())
    }
    /// Picks `z[b]` for every row `b` with `due[b]`, from the frames `obs` (π's input,
    /// [N,3,H,W]), drawing from `rngs[b]`. Rows not due are left alone, and so are rows past
    /// the shortest of `due`, `rngs`, `z` and the batch.
    fn choose(
        &mut self,
        obs: &[f32],
        due: &[bool],
        rngs: &mut [ChaCha8Rng],
        z: &mut [usize],
    ) -> Result<(), AgentError>;
    /// Row `b`'s softmax at its last pick, if a net made it.
    fn probs(&self, row: usize) -> Option<&[f32]>;
}

/// α: z sampled from the affordance model's softmax (the paper's method).
pub struct AffordanceChooser {
    net: Affordance,
    k: usize,
    probs: Vec<f32>,
}

impl AffordanceChooser {
    pub fn new(net: Affordance) -> AffordanceChooser {
        let (k, batch) = (net.num_subroutines().max(1), net.model().batch());
        AffordanceChooser {
            net,
            k,
            probs: vec![0.0; batch * k],
        }
    }

    pub fn net(&self) -> &Affordance {
        &self.net
    }

    /// α's softmax for frames already in its input (every row): [N,K]. For pictures of α.
    pub fn softmax(&mut self, obs: &[f32]) -> Result<&[f32], AgentError> {
        copy_frames(obs, self.net.obs_mut()?)?;
        softmax_rows(self.net.run()?, &mut self.probs, self.k);
        Ok(&self.probs)
    }
}

impl Chooser for AffordanceChooser {
    fn num_subroutines(&self) -> usize {
        self.k
    }
    fn batch(&self) -> Option<usize> {
        Some(self.net.model().batch())
    }
    fn check(&self, subroutine: &Subroutine) -> Result<(), AgentError> {
        Ok(nets::check_agree(self.net.model(), subroutine.model())?)
    }
    fn choose(
        &mut self,
        obs: &[f32],
        due: &[bool],
        rngs: &mut [ChaCha8Rng],
        z: &mut [usize],
    ) -> Result<(), AgentError> {
        self.softmax(obs)?;
        draw_due(&self.probs, self.k, ActionMode::Sample, due, rngs, z);
        Ok(())
    }
    fn probs(&self, row: usize) -> Option<&[f32]> {
        let k = self.k;
        self.probs.get(row * k..(row + 1) * k)
    }
}

/// How the exploration chooser picks z: the config's `[agent] z`, or per method in the
/// evaluations.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ZRule {
    /// Sampled from α's softmax (the paper's method).
    Affordance,
    /// Uniform over K (the ablation).
    Uniform,
    /// Row `b` always runs `z[b]`, rows past the list z = 0 (ablations, consistency study).
    Fixed(Vec<usize>),
}

impl From<&ZMode> for ZRule {
    fn from(mode: &ZMode) -> ZRule {
        match *mode {
            ZMode::Affordance => ZRule::Affordance,
            ZMode::Uniform => ZRule::Uniform,
            ZMode::Fixed(z) => ZRule::Fixed(vec![z]),
        }
    }
}

/// The exploration chooser: α, uniform or fixed z by its [`ZRule`]. α stays loaded whatever
/// the rule, so one set of nets runs every method of the evaluation; a chooser made with
/// [`uniform`](Self::uniform) has no α (a learned baseline's policy alone) and refuses the
/// affordance rule.
pub struct ExploreChooser {
    affordance: Option<AffordanceChooser>,
    k: usize,
    rule: ZRule,
}

impl ExploreChooser {
    /// Refuses a fixed z that is not one of α's K subroutines.
    pub fn new(affordance: Affordance, rule: ZRule) -> Result<ExploreChooser, AgentError> {
        let affordance = AffordanceChooser::new(affordance);
        let mut c = ExploreChooser {
            k: affordance.k,
            affordance: Some(affordance),
            rule: ZRule::Affordance,
        };
        c.set_rule(rule)?;
        Ok(c)
    }

    /// Uniform z over `k` subroutines, no α.
    pub fn uniform(k: usize) -> ExploreChooser {
        ExploreChooser {
            affordance: None,
            k: k.max(1),
            rule: ZRule::Uniform,
        }
    }

    pub fn set_rule(&mut self, rule: ZRule) -> Result<(), AgentError> {
        let k = self.k;
        if let ZRule::Fixed(zs) = &rule {
            if let Some(&z) = zs.iter().find(|&&z| z >= k) {
                return Err(AgentError::FixedZOutOfRange { z, k });
            }
        }
        if rule == ZRule::Affordance && self.affordance.is_none() {
            return Err(AgentError::NoAffordance);
        }
        self.rule = rule;
        Ok(())
    }

    pub fn rule(&self) -> &ZRule {
        &self.rule
    }

    /// α, unless this chooser was made without one.
    pub fn affordance(&self) -> Option<&AffordanceChooser> {
        self.affordance.as_ref()
    }

    pub fn affordance_mut(&mut self) -> Result<&mut AffordanceChooser, AgentError> {
        self.affordance.as_mut().ok_or(AgentError::NoAffordance)
    }
}

impl Chooser for ExploreChooser {
    fn num_subroutines(&self) -> usize {
        self.k
    }
    fn batch(&self) -> Option<usize> {
        self.affordance.as_ref().and_then(|a| a.batch())
    }
    fn check(&self, subroutine: &Subroutine) -> Result<(), AgentError> {
        match &self.affordance {
            Some(a) => a.check(subroutine),
            None => Ok(()),
        }
    }
    fn choose(
        &mut self,
        obs: &[f32],
        due: &[bool],
        rngs: &mut [ChaCha8Rng],
        z: &mut [usize],
    ) -> Result<(), AgentError> {
        let k = self.k;
        let zs = match (&self.rule, &mut self.affordance) {
            (ZRule::Affordance, Some(a)) => return a.choose(obs, due, rngs, z),
            (ZRule::Affordance, None) => return Err(AgentError::NoAffordance),
            (ZRule::Uniform, _) => None,
            (ZRule::Fixed(zs), _) => Some(zs),
        };
        for (b, ((&due, rng), z)) in due.iter().zip(rngs).zip(z).enumerate() {
            if due {
                *z = match zs {
                    None => rng.random_range(0..k),
                    Some(zs) => zs.get(b).copied().unwrap_or(0),
                };
            }
        }
        Ok(())
    }
    fn probs(&self, row: usize) -> Option<&[f32]> {
        match (&self.rule, &self.affordance) {
            (ZRule::Affordance, Some(a)) => a.probs(row),
            _ => None,
        }
    }
}

/// μ: z from the meta-controller's softmax over the view and the goal vector (sampled, or the
/// argmax in argmax mode), every L = μ's `vmsr.subroutine_length` steps. The semantics are the
/// Python trainer's (`tools/vmsr_train/train_hrl.py`), so success rates compare.
pub struct MetaChooser {
    net: Meta,
    mode: ActionMode,
    k: usize,
    goals: Vec<[f32; 2]>,
    probs: Vec<f32>,
}

impl MetaChooser {
    pub fn new(net: Meta, mode: ActionMode) -> MetaChooser {
        let (k, batch) = (net.num_subroutines().max(1), net.model().batch());
        MetaChooser {
            net,
            mode,
            k,
            goals: vec![[0.0; 2]; batch],
            probs: vec![0.0; batch * k],
        }
    }

    /// Row `row`'s goal for the next step: (distance m, angle rad counter-clockwise from the
    /// heading); zeros for AreaGoal.
    /// (A row past the batch has no goal to set.)
    pub fn set_goal(&mut self, row: usize, goal: [f32; 2]) {
        if let Some(g) = self.goals.get_mut(row) {
            *g = goal;
        }
    }

    pub fn goal(&self, row: usize) -> [f32; 2] {
        self.goals.get(row).copied().unwrap_or_default()
    }

    pub fn net(&self) -> &Meta {
        &self.net
    }

    /// The task μ was trained for.
    pub fn task(&self) -> GoalTask {
        self.net.task()
    }
}

impl Chooser for MetaChooser {
    fn num_subroutines(&self) -> usize {
        self.k
    }
    fn batch(&self) -> Option<usize> {
        Some(self.net.model().batch())
    }
    fn period(&self, _subroutine_length: usize) -> usize {
        self.net.subroutine_length().max(1)
    }
    fn check(&self, subroutine: &Subroutine) -> Result<(), AgentError> {
        Ok(nets::check_meta_agree(
            self.net.model(),
            subroutine.model(),
        )?)
    }
    fn choose(
        &mut self,
        obs: &[f32],
        due: &[bool],
        rngs: &mut [ChaCha8Rng],
        z: &mut [usize],
    ) -> Result<(), AgentError> {
        let k = self.k;
        copy_frames(obs, self.net.obs_mut()?)?;
        for (row, goal) in self.net.goal_mut()?.chunks_exact_mut(2).zip(&self.goals) {
            row.copy_from_slice(goal);
        }
        softmax_rows(self.net.run()?, &mut self.probs, k);
        draw_due(&self.probs, k, self.mode, due, rngs, z);
        Ok(())
    }
    fn probs(&self, row: usize) -> Option<&[f32]> {
        let k = self.k;
        self.probs.get(row * k..(row + 1) * k)
    }
}

/// π and a chooser at one batch size: "pick z every L steps, reset h, step π".
pub struct Executor<C: Chooser> {
    subroutine: Subroutine,
    chooser: C,
    action: ActionMode,
    batch: usize,
    k: usize,
    hidden: usize,
    period: usize,
    /// Rows whose z was due at the last step (and so drawn then).
    due: Vec<bool>,
    z: Vec<usize>,
    prev_rule: PrevAction,
}

impl<C: Chooser> Executor<C> {
    /// Pairs π with `chooser`; they must agree (image, normalisation, K, batch).
    pub fn new(subroutine: Subroutine, chooser: C, action: ActionMode) -> Result<Self, AgentError> {
        chooser.check(&subroutine)?;
        let batch = subroutine.model().batch();
        if let Some(b) = chooser.batch().filter(|&b| b != batch) {
            return Err(AgentError::BatchMismatch {
                chooser: b,
                subroutine: batch,
            });
        }
        let k = subroutine.num_subroutines().max(1);
        if chooser.num_subroutines() != k {
            return Err(AgentError::KMismatch {
                chooser: chooser.num_subroutines(),
                subroutine: k,
            });
        }
        Ok(Executor {
            period: chooser.period(subroutine.subroutine_length().max(1)).max(1),
            hidden: subroutine.hidden_size(),
            subroutine,
            chooser,
            action,
            batch,
            k,
            due: vec![false; batch],
            z: vec![0; batch],
            prev_rule: PrevAction::Chosen,
        })
    }

    /// What π is shown as its previous action after a collision, from the next
    /// [`Executor::observe`] on.
    pub fn set_prev_action(&mut self, rule: PrevAction) {
        self.prev_rule = rule;
    }

    /// Tells `episode` how its last move ended: under [`PrevAction::Happened`] a forward step
    /// that collided becomes "stay" for π's next step; under `Chosen` nothing changes.
    pub fn observe(&self, episode: &mut EpisodeState, outcome: Outcome) {
        if self.prev_rule == PrevAction::Happened
            && episode.prev_action == Action::Forward
            && outcome.is_collision()
        {
            episode.prev_action = Action::Stay;
        }
    }

    /// A fresh episode for this executor's π.
    pub fn new_episode(&self) -> Result<EpisodeState, AgentError> {
        EpisodeState::new(self.hidden)
    }

    /// The image size and normalisation the frames expect.
    pub fn input_spec(&self) -> InputSpec {
        self.subroutine.model().contract().input
    }

    /// The frames for the next step ([N,3,H,W], normalised): preprocess row b into it.
    pub fn frames_mut(&mut self) -> Result<&mut [f32], AgentError> {
        Ok(self.subroutine.obs_mut()?)
    }

    /// The frames and the chooser together (a chooser that runs on the frames, outside a step).
    pub fn frames_and_chooser(&mut self) -> Result<(&[f32], &mut C), AgentError> {
        Ok((self.subroutine.obs_mut()?, &mut self.chooser))
    }

    pub fn batch(&self) -> usize {
        self.batch
    }

    /// K.
    pub fn num_subroutines(&self) -> usize {
        self.k
    }

    /// L: steps per chosen subroutine.
    pub fn period(&self) -> usize {
        self.period
    }

    pub fn action_mode(&self) -> ActionMode {
        self.action
    }

    pub fn chooser(&self) -> &C {
        &self.chooser
    }

    pub fn chooser_mut(&mut self) -> &mut C {
        &mut self.chooser
    }

    pub fn subroutine(&self) -> &Subroutine {
        &self.subroutine
    }

    /// Row `row`'s chooser softmax, on the step that drew its z (and until the next step).
    pub fn chooser_probs(&self, row: usize) -> Option<&[f32]> {
        match self.due.get(row) {
            Some(true) => self.chooser.probs(row),
            _ => None,
        }
    }

    /// One step of `episodes[b]` on frame row `b` (b < batch), drawing from `rngs[b]`;
    /// `decisions[b]` is what it did. Rows past `episodes.len()` are computed and ignored.
    pub fn step(
        &mut self,
        episodes: &mut [EpisodeState],
        rngs: &mut [ChaCha8Rng],
        decisions: &mut [Decision],
    ) -> Result<(), AgentError> {
        let rows = episodes.len();
        if rows > self.batch || rngs.len() != rows || decisions.len() < rows {
            return Err(AgentError::Rows {
                rows,
                rngs: rngs.len(),
                decisions: decisions.len(),
                batch: self.batch,
            });
        }
        self.due.fill(false);
        for (due, e) in self.due.iter_mut().zip(episodes.iter()) {
            *due = e.steps_in_subroutine == 0;
        }
        if self.due[..rows].iter().any(|&d| d) {
            let obs = self.subroutine.obs_mut()?;
            self.chooser
                .choose(obs, &self.due[..rows], rngs, &mut self.z[..rows])?;
            for (b, e) in episodes.iter_mut().enumerate() {
                if self.due[b] {
                    // A new subroutine starts afresh: h = 0 and previous action "stay", as
                    // every training clip starts (the paper's code does the same).
                    e.z = self.z[b];
                    e.ring.push_zeros();
                    e.prev_action = Action::Stay;
                }
            }
        }
        let (k, hidden) = (self.k, self.hidden);
        let zs = self.subroutine.z_mut()?;
        zs.fill(0.0);
        for (b, e) in episodes.iter().enumerate() {
            zs[b * k + e.z.min(k - 1)] = 1.0;
        }
        let prev = self.subroutine.prev_action_mut()?;
        prev.fill(0.0);
        for (b, e) in episodes.iter().enumerate() {
            prev[b * Action::COUNT + e.prev_action.index()] = 1.0;
        }
        let h = self.subroutine.h_mut()?;
        for (b, e) in episodes.iter().enumerate() {
            let dst = &mut h[b * hidden..(b + 1) * hidden];
            match e.ring.newest() {
                Some(src) if src.len() == hidden => dst.copy_from_slice(src),
                Some(src) => {
                    return Err(RingError::WrongLength {
                        expected: hidden,
                        found: src.len(),
                    }
                    .into())
                }
                None => dst.fill(0.0),
            }
        }
        let (logits, h_next) = self.subroutine.run()?;
        for (b, e) in episodes.iter_mut().enumerate() {
            let mut action_probs = [0f32; Action::COUNT];
            softmax(
                &logits[b * Action::COUNT..(b + 1) * Action::COUNT],
                &mut action_probs,
            );
            e.ring.push(&h_next[b * hidden..(b + 1) * hidden])?;
            let action = Action::from_index(choose(&action_probs, self.action, &mut rngs[b]))
                .unwrap_or(Action::Stay);
            decisions[b] = Decision {
                action,
                z: e.z,
                new_subroutine: self.due[b],
                action_probs,
            };
            e.prev_action = action;
            e.steps_in_subroutine = (e.steps_in_subroutine + 1) % self.period;
        }
        Ok(())
    }
}

/// How an agent chooses z and actions.
#[derive(Clone, Debug, PartialEq)]
pub struct AgentSettings {
    pub z: ZMode,
    pub action: ActionMode,
    /// What π is shown as its previous action after a collision.
    pub prev_action: PrevAction,
    pub seed: u64,
}

/// How the goal agent takes z and actions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GoalSettings {
    /// Sample from the softmaxes (the trainer's way), or take their argmax (z and action).
    pub action: ActionMode,
    pub seed: u64,
}

/// One robot's agent: an executor at batch 1, its episode, and its RNG (which goes on across
/// episodes). This is what the control loop drives.
pub struct Agent<C: Chooser> {
    executor: Executor<C>,
    episode: EpisodeState,
    rng: ChaCha8Rng,
    seed: u64,
}

/// The exploration agent: α (or uniform, or fixed z) and π.
pub type ExploreAgent = Agent<ExploreChooser>;
/// The goal agent: μ and π.
pub type GoalAgent = Agent<MetaChooser>;

impl<C: Chooser> Agent<C> {
    /// One robot's agent: π and `chooser`, both at batch 1 (checked before anything else).
    pub fn with_chooser(
        subroutine: Subroutine,
        chooser: C,
        action: ActionMode,
        seed: u64,
    ) -> Result<Self, AgentError> {
        let batches = [chooser.batch().unwrap_or(1), subroutine.model().batch()];
        if let Some(&b) = batches.iter().find(|&&b| b != 1) {
            return Err(AgentError::Batch(b));
        }
        let executor = Executor::new(subroutine, chooser, action)?;
        Ok(Agent {
            episode: executor.new_episode()?,
            executor,
            rng: ChaCha8Rng::seed_from_u64(seed),
            seed,
        })
    }

    /// Starts a new episode: prev_action = stay, a new z at the next step. The RNG continues.
    pub fn reset(&mut self) {
        self.episode.reset();
        self.executor.due[0] = false;
    }

    /// Re-seeds the RNG (a new rollout with its own seed) and resets the episode.
    pub fn reseed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.seed = seed;
        self.reset();
    }

    pub fn seed(&self) -> u64 {
        self.seed
    }

    pub fn input_spec(&self) -> InputSpec {
        self.executor.input_spec()
    }

    /// The frame buffer for the next step ([1,3,H,W], normalised): preprocess into it.
    pub fn frame_mut(&mut self) -> Result<&mut [f32], AgentError> {
        self.executor.frames_mut()
    }

    /// One step on the frame already in [`Agent::frame_mut`].
    pub fn step(&mut self) -> Result<Decision, AgentError> {
        let mut decision = [Decision::NONE];
        self.executor.step(
            std::slice::from_mut(&mut self.episode),
            std::slice::from_mut(&mut self.rng),
            &mut decision,
        )?;
        Ok(decision[0])
    }

    /// How the last move ended (see [`Executor::observe`]).
    pub fn observe(&mut self, outcome: Outcome) {
        self.executor.observe(&mut self.episode, outcome);
    }

    /// The chooser's softmax, on the step that drew z, if a net drew it.
    pub fn chooser_probs(&self) -> Option<&[f32]> {
        self.executor.chooser_probs(0)
    }

    pub fn episode(&self) -> &EpisodeState {
        &self.episode
    }

    /// The hidden-state ring (newest = the h π will see next, within a subroutine).
    pub fn ring(&self) -> &AgentRing {
        self.episode.ring()
    }

    pub fn executor(&self) -> &Executor<C> {
        &self.executor
    }

    pub fn executor_mut(&mut self) -> &mut Executor<C> {
        &mut self.executor
    }

    /// K.
    pub fn num_subroutines(&self) -> usize {
        self.executor.num_subroutines()
    }

    /// L: steps per chosen subroutine.
    pub fn subroutine_length(&self) -> usize {
        self.executor.period()
    }

    /// The executor and the RNG, to run several episodes on one policy and one RNG.
    pub fn into_parts(self) -> (Executor<C>, ChaCha8Rng) {
        (self.executor, self.rng)
    }
}

impl ExploreAgent {
    /// α and π at batch 1, z and actions as `settings` say.
    pub fn new(
        affordance: Affordance,
        subroutine: Subroutine,
        settings: AgentSettings,
    ) -> Result<ExploreAgent, AgentError> {
        let chooser = ExploreChooser::new(affordance, ZRule::from(&settings.z))?;
        let mut agent = Agent::with_chooser(subroutine, chooser, settings.action, settings.seed)?;
        agent.executor.set_prev_action(settings.prev_action);
        Ok(agent)
    }

    /// α's softmax on the step that drew z (not for uniform or fixed z).
    pub fn affordance_probs(&self) -> Option<&[f32]> {
        self.chooser_probs()
    }
}

impl GoalAgent {
    /// μ and π at batch 1; z and actions sampled or argmax as `settings` say.
    pub fn new(
        meta: Meta,
        subroutine: Subroutine,
        settings: GoalSettings,
    ) -> Result<GoalAgent, AgentError> {
        let chooser = MetaChooser::new(meta, settings.action);
        Agent::with_chooser(subroutine, chooser, settings.action, settings.seed)
    }

    /// Loads `meta.onnx` and `subroutine.onnx` from a model folder.
    pub fn load(dir: &Path, settings: GoalSettings) -> Result<GoalAgent, AgentError> {
        let meta = Meta::load(&dir.join(nets::META_FILE), 1)?;
        let subroutine = Subroutine::load(&dir.join(nets::SUBROUTINE_FILE), 1, MAX_HIDDEN)?;
        GoalAgent::new(meta, subroutine, settings)
    }

    /// The goal vector for the next step: (distance m, angle rad counter-clockwise from the
    /// heading), zeros for AreaGoal.
    pub fn set_goal(&mut self, goal: [f32; 2]) {
        self.executor.chooser_mut().set_goal(0, goal);
    }

    pub fn goal(&self) -> [f32; 2] {
        self.executor.chooser().goal(0)
    }

    /// The task μ was trained for.
    pub fn task(&self) -> GoalTask {
        self.executor.chooser().task()
    }
}

/// Row-wise softmax of `logits` [N,K] into `probs` [N,K].
fn softmax_rows(logits: &[f32], probs: &mut [f32], k: usize) {
    for (l, p) in logits.chunks(k).zip(probs.chunks_mut(k)) {
        softmax(l, p);
    }
}

/// `z[b]` drawn by `mode` from row `b` of `probs` [N,K] with `rngs[b]`, for every due row.
fn draw_due(
    probs: &[f32],
    k: usize,
    mode: ActionMode,
    due: &[bool],
    rngs: &mut [ChaCha8Rng],
    z: &mut [usize],
) {
    let rows = due.iter().zip(rngs).zip(z).zip(probs.chunks(k));
    for (((&due, rng), z), p) in rows {
        if due {
            *z = choose(p, mode, rng);
        }
    }
}

/// π's frames into a chooser's input, refused (not a panic) where the sizes differ.
fn copy_frames(src: &[f32], dst: &mut [f32]) -> Result<(), AgentError> {
    if src.len() != dst.len() {
        return Err(AgentError::FrameLength {
            expected: dst.len(),
            found: src.len(),
        });
    }
    dst.copy_from_slice(src);
    Ok(())
}

/// An index from `probs` by `mode`: a sample draws one uniform from `rng`, argmax none.
pub fn choose(probs: &[f32], mode: ActionMode, rng: &mut ChaCha8Rng) -> usize {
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
