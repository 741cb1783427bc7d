//! Goal-task (PointGoal, AreaGoal) success rate of the goal executor over episodes sampled
//! as the Python trainer samples them: one [`VecEnv`] of `min(episodes, envs)` environments seeded `seed + i`,
//! stepped in lockstep, every environment with its own episode state and one shared policy
//! (and RNG); finished episodes are collected in the order they end (environment index
//! order within a step) and the first `episodes` kept, as `train_hrl.evaluate` does. The
//! executor sees exactly the environment's goal vector.

use super::stats::{bootstrap_mean_ci, mean, MeanCi, BOOTSTRAP_RESAMPLES};
use crate::tasks::{EpisodeInfo, GoalEnvConfig, Task, TaskError, VecEnv};
use crate::Building;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::sync::Arc;
use vmsr_runtime::control::{PreprocessError, Preprocessor};
use vmsr_runtime::executor::AgentError;
use vmsr_runtime::executor::{Decision, Executor, MetaChooser};

/// Why the evaluation stopped.
#[derive(Debug, thiserror::Error)]
pub enum GotoEvalError {
    #[error("environment: {0}")]
    Task(#[from] TaskError),
    #[error("agent: {0}")]
    Agent(#[from] AgentError),
    #[error("preprocess: {0}")]
    Preprocess(#[from] PreprocessError),
    #[error("--episodes must be at least 1, found 0")]
    NoEpisodes,
}

/// What to run.
#[derive(Clone, Debug)]
pub struct GotoEvalSettings {
    pub episodes: usize,
    /// Environments stepped together (the trainer's `envs`); the batch is the smaller of this
    /// and `episodes`.
    pub envs: usize,
    pub seed: u64,
    /// Steps per episode; `None` for the task's (PointGoal 50, AreaGoal 100).
    pub budget: Option<u32>,
}

/// The figures of an evaluation: success rate and SPL with 95 % bootstrap intervals (the
/// episode is the unit), mean steps and collisions per episode.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GotoSummary {
    pub episodes: usize,
    pub success_rate: MeanCi,
    pub spl: MeanCi,
    pub mean_steps: f64,
    pub mean_collisions: f64,
    pub collisions: u64,
}

/// Runs `policy` (μ and π at batch 1) with `rng` on `task`'s episodes in `building`;
/// returns the finished episodes in the order described above.
pub fn run_goal_task(
    policy: &mut Executor<MetaChooser>,
    rng: &mut ChaCha8Rng,
    building: Arc<Building>,
    task: Task,
    settings: &GotoEvalSettings,
) -> Result<Vec<EpisodeInfo>, GotoEvalError> {
    if settings.episodes == 0 {
        return Err(GotoEvalError::NoEpisodes);
    }
    let mut config = GoalEnvConfig::new(task);
    config.budget = settings.budget;
    let n = settings.envs.clamp(1, settings.episodes);
    let (h, w) = (config.camera.height, config.camera.width);
    let frame_len = config.frame_len();
    let mut env = VecEnv::new(building, config, n, settings.seed)?;
    env.reset()?;
    let preprocessor = Preprocessor::new(policy.input_spec());
    let mut states = (0..n)
        .map(|_| policy.new_episode())
        .collect::<Result<Vec<_>, _>>()?;
    let mut decision = [Decision::NONE];
    let mut actions = vec![0u8; n];
    let mut finished = Vec::with_capacity(settings.episodes + n);
    while finished.len() < settings.episodes {
        for (i, state) in states.iter_mut().enumerate() {
            let frame = &env.frames()[i * frame_len..(i + 1) * frame_len];
            preprocessor.write_rgb(frame, w, h, policy.frames_mut()?)?;
            let goal = [env.goals()[2 * i], env.goals()[2 * i + 1]];
            policy.chooser_mut().set_goal(0, goal);
            policy.step(
                std::slice::from_mut(state),
                std::slice::from_mut(rng),
                &mut decision,
            )?;
            actions[i] = decision[0].action as u8;
        }
        env.step(&actions)?;
        for (i, state) in states.iter_mut().enumerate() {
            if env.dones()[i] == 1 {
                finished.extend(env.last_episode()[i]);
                state.reset();
            }
        }
    }
    finished.truncate(settings.episodes);
    Ok(finished)
}

/// Summarises episodes; the intervals are seeded with `seed` (same episodes, same figures).
pub fn summarise(episodes: &[EpisodeInfo], seed: u64) -> GotoSummary {
    let column = |f: fn(&EpisodeInfo) -> f64| episodes.iter().map(f).collect::<Vec<f64>>();
    let success = column(|e| f64::from(u8::from(e.success)));
    let spl = column(|e| f64::from(e.spl));
    let collisions: u64 = episodes.iter().map(|e| u64::from(e.collisions)).sum();
    GotoSummary {
        episodes: episodes.len(),
        success_rate: bootstrap_mean_ci(&success, seed, BOOTSTRAP_RESAMPLES),
        spl: bootstrap_mean_ci(&spl, seed.wrapping_add(1), BOOTSTRAP_RESAMPLES),
        mean_steps: mean(&column(|e| f64::from(e.steps))),
        mean_collisions: mean(&column(|e| f64::from(e.collisions))),
        collisions,
    }
}

/// The summary as a Markdown table.
pub fn markdown(s: &GotoSummary) -> String {
    let ci = |m: &MeanCi| format!("{:.3} | [{:.3}, {:.3}]", m.mean, m.lo, m.hi);
    format!(
        "| metric | value | 95 % CI |\n|---|---|---|\n\
         | success rate | {} |\n| SPL | {} |\n\
         | mean steps | {:.2} | |\n| collisions per episode | {:.2} | |\n",
        ci(&s.success_rate),
        ci(&s.spl),
        s.mean_steps,
        s.mean_collisions
    )
}
