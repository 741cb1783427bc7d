//! N goal environments stepped together over one shared building, writing into contiguous
//! buffers: frames `[N, H, W, 3]` u8, goals `[N, 2]` f32, rewards `[N]` f32, dones `[N]` u8.
//!
//! Gym vector-environment convention: an environment whose episode ends is reset at once, so
//! the frame and goal returned with `done = 1` are the *first* of its next episode, the
//! reward is the last of the finished one, and the finished episode's [`EpisodeInfo`] is kept
//! in that environment's `last_episode` slot. Environment `i` is seeded `seed + i`, so a batch
//! is reproducible and no two environments share episodes.
//!
//! The batch can live in the vector environment's own buffers ([`VecEnv::step`], with slice
//! accessors) or in the caller's ([`VecEnv::step_into`], e.g. numpy arrays allocated once).

use crate::render::Renderer;
use crate::tasks::env::{EpisodeInfo, GoalEnv, GoalEnvConfig};
use crate::tasks::error::TaskError;
use crate::tasks::goal::{area_field, Task};
use crate::Building;
use std::sync::Arc;
use vmsr_runtime::action::Action;

/// Most environments one vector environment holds (each PointGoal one keeps a search buffer
/// the size of the building's grid, about 11 bytes a cell).
pub const MAX_ENVS: usize = 1024;

/// Mutable views of a batch laid out as [`VecEnv`] lays out its own buffers.
pub struct Batch<'a> {
    pub frames: &'a mut [u8],
    pub goals: &'a mut [f32],
    pub rewards: &'a mut [f32],
    pub dones: &'a mut [u8],
}

pub struct VecEnv {
    envs: Vec<GoalEnv>,
    seed: u64,
    frame_len: usize,
    own: OwnBatch,
    last_episode: Vec<Option<EpisodeInfo>>,
}

/// The buffers of [`VecEnv::step`], laid out as [`Batch`].
#[derive(Default)]
struct OwnBatch {
    frames: Vec<u8>,
    goals: Vec<f32>,
    rewards: Vec<f32>,
    dones: Vec<u8>,
}

/// The action with index `value` for environment `env`, or an error naming both.
pub fn action_from(env: usize, value: i64) -> Result<Action, TaskError> {
    usize::try_from(value)
        .ok()
        .and_then(Action::from_index)
        .ok_or(TaskError::Action { env, value })
}

impl VecEnv {
    /// `n` environments over `building`, seeded `seed + i`. The renderer's scene and the
    /// AreaGoal field are computed once and shared. Call [`reset`](Self::reset) first.
    pub fn new(
        building: Arc<Building>,
        config: GoalEnvConfig,
        n: usize,
        seed: u64,
    ) -> Result<VecEnv, TaskError> {
        if n == 0 || n > MAX_ENVS {
            return Err(TaskError::Setting {
                key: "n",
                value: n.to_string(),
                expected: "1..=1024 environments",
            });
        }
        config.validate()?;
        let renderer = Renderer::new(Arc::clone(&building), config.camera)?;
        let shared = match config.task {
            Task::AreaGoal(kind) => Some(area_field(&building, kind)?),
            Task::PointGoal => None,
        };
        let envs = (0..n)
            .map(|i| {
                GoalEnv::with_parts(
                    Arc::clone(&building),
                    config.clone(),
                    seed.wrapping_add(i as u64),
                    renderer.clone(),
                    shared.clone(),
                )
            })
            .collect::<Result<Vec<_>, _>>()?;
        let frame_len = config.frame_len();
        Ok(VecEnv {
            envs,
            seed,
            frame_len,
            own: OwnBatch {
                frames: vec![0; n * frame_len],
                goals: vec![0.0; n * 2],
                rewards: vec![0.0; n],
                dones: vec![0; n],
            },
            last_episode: vec![None; n],
        })
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// (height, width, 3) of one frame.
    pub fn frame_shape(&self) -> (usize, usize, usize) {
        let c = &self.envs[0].config().camera;
        (c.height as usize, c.width as usize, 3)
    }

    /// Reseeds environment `i` with `seed + i` and starts its first episode, into the own
    /// buffers (rewards and dones zeroed).
    pub fn reset(&mut self) -> Result<(), TaskError> {
        self.with_own(|env, batch| env.reset_into(batch))
    }

    /// Steps environment `i` with `actions[i]` (0 stay, 1 left, 2 right, 3 forward) into the
    /// own buffers. Every action is checked before any environment moves.
    pub fn step(&mut self, actions: &[u8]) -> Result<(), TaskError> {
        self.with_own(|env, batch| env.step_into(actions, batch))
    }

    /// Runs `f` on the own buffers, lent out as a [`Batch`] for the time of the call.
    fn with_own(
        &mut self,
        f: impl FnOnce(&mut Self, Batch<'_>) -> Result<(), TaskError>,
    ) -> Result<(), TaskError> {
        let mut own = std::mem::take(&mut self.own);
        let result = f(
            self,
            Batch {
                frames: &mut own.frames,
                goals: &mut own.goals,
                rewards: &mut own.rewards,
                dones: &mut own.dones,
            },
        );
        self.own = own;
        result
    }

    /// As [`reset`](Self::reset), into the caller's buffers.
    pub fn reset_into(&mut self, out: Batch<'_>) -> Result<(), TaskError> {
        self.check(&out)?;
        for (i, env) in self.envs.iter_mut().enumerate() {
            env.reseed(self.seed.wrapping_add(i as u64));
            let frame = &mut out.frames[i * self.frame_len..(i + 1) * self.frame_len];
            env.reset(frame, &mut out.goals[i * 2..i * 2 + 2])?;
        }
        out.rewards.fill(0.0);
        out.dones.fill(0);
        self.last_episode.fill(None);
        Ok(())
    }

    /// As [`step`](Self::step), into the caller's buffers.
    pub fn step_into(&mut self, actions: &[u8], out: Batch<'_>) -> Result<(), TaskError> {
        self.check(&out)?;
        if actions.len() != self.envs.len() {
            return Err(TaskError::ActionCount {
                len: actions.len(),
                expected: self.envs.len(),
            });
        }
        // All checked before any environment moves; no allocation per step.
        for (i, &a) in actions.iter().enumerate() {
            action_from(i, i64::from(a))?;
        }
        for (i, (env, &a)) in self.envs.iter_mut().zip(actions).enumerate() {
            let action = action_from(i, i64::from(a))?;
            let frame = &mut out.frames[i * self.frame_len..(i + 1) * self.frame_len];
            let goal = &mut out.goals[i * 2..i * 2 + 2];
            let step = env.step(action, frame, goal)?;
            out.rewards[i] = step.reward;
            out.dones[i] = u8::from(step.done);
            if step.done {
                self.last_episode[i] = Some(step.info);
                env.reset(frame, goal)?;
            }
        }
        Ok(())
    }

    fn check(&self, out: &Batch<'_>) -> Result<(), TaskError> {
        let n = self.envs.len();
        let sizes = [
            ("frames", out.frames.len(), n * self.frame_len),
            ("goals", out.goals.len(), n * 2),
            ("rewards", out.rewards.len(), n),
            ("dones", out.dones.len(), n),
        ];
        for (what, len, expected) in sizes {
            if len != expected {
                return Err(TaskError::Buffer {
                    what,
                    len,
                    expected,
                });
            }
        }
        Ok(())
    }

    /// Frames `[N, H, W, 3]`, row-major RGB.
    pub fn frames(&self) -> &[u8] {
        &self.own.frames
    }

    /// Goal vectors `[N, 2]`: (distance m, angle rad); zeros for AreaGoal.
    pub fn goals(&self) -> &[f32] {
        &self.own.goals
    }

    pub fn rewards(&self) -> &[f32] {
        &self.own.rewards
    }

    /// 1 where the last step ended an episode (and the environment was reset).
    pub fn dones(&self) -> &[u8] {
        &self.own.dones
    }

    /// Per environment, the last finished episode (since the last reset).
    pub fn last_episode(&self) -> &[Option<EpisodeInfo>] {
        &self.last_episode
    }

    pub fn envs(&self) -> &[GoalEnv] {
        &self.envs
    }
}
