//! N goal environments stepped together over one shared building, writing into contiguous
//! buffers: frames `[N, H, W, 3]` u8, goals `[N, 2]` f32, rewards `[N]` f32, dones `[N]` u8.
//!
//! Gym vector-environment convention: an environment whose episode ends is reset at once, so
//! the frame and goal returned with `done = 1` are the *first* of its next episode, the
//! reward is the last of the finished one, and the finished episode's [`EpisodeInfo`] is kept
//! in that environment's `last_episode` slot. Environment `i` is seeded `seed + i` (or the
//! seeds given to [`VecEnv::set_seeds`]), so a batch is reproducible and no two environments
//! share episodes.
//!
//! What the reset would otherwise throw away is kept too (Gymnasium's `final_obs`): before it
//! resets a finished environment, a step copies the episode's last frame and goal into
//! [`VecEnv::final_frames`] / [`VecEnv::final_goals`] (slots of environments that did not
//! finish keep what they held), and says why it ended in [`VecEnv::terminated`] (the task
//! ended it) and [`VecEnv::truncated`] (the step budget ran out first).
//!
//! The batch can live in the vector environment's own buffers ([`VecEnv::step`], with slice
//! accessors) or in the caller's ([`VecEnv::step_into`], e.g. numpy arrays allocated once).
//! Either way the vector environment allocates nothing per step (its buffers, the final ones
//! included, come from [`VecEnv::new`]); only a PointGoal reset's goal search may.

use crate::render::Renderer;
use crate::tasks::env::{EpisodeInfo, GoalEnv, GoalEnvConfig};
use crate::tasks::error::TaskError;
use crate::tasks::goal::{area_field, Task};
use crate::tasks::scoring::Scoring;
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
    /// Environment `i`'s seed: what [`reset`](VecEnv::reset) restarts it from.
    seeds: Vec<u64>,
    frame_len: usize,
    scoring: Scoring,
    task: Task,
    own: OwnBatch,
    last_episode: Vec<Option<EpisodeInfo>>,
    /// `[N, H, W, 3]`: each environment's last finished episode's last frame.
    final_frames: Vec<u8>,
    /// `[N, 2]`: and its last goal vector.
    final_goals: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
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
        VecEnv::across(&[building], config, n, seed)
    }

    /// `n` environments spread over `buildings` (environment `i` in building `i % len`, so
    /// a training split's floors take turns), seeded `seed + i`; each building's scene and
    /// AreaGoal field are computed once. At least one building.
    pub fn across(
        buildings: &[Arc<Building>],
        config: GoalEnvConfig,
        n: usize,
        seed: u64,
    ) -> Result<VecEnv, TaskError> {
        if buildings.is_empty() {
            return Err(TaskError::Setting {
                key: "buildings",
                value: "none".into(),
                expected: "at least one building",
            });
        }
        if n == 0 || n > MAX_ENVS {
            return Err(TaskError::Setting {
                key: "n",
                value: n.to_string(),
                expected: "1..=1024 environments",
            });
        }
        config.validate()?;
        let parts = buildings
            .iter()
            .map(|building| {
                let renderer = Renderer::new(Arc::clone(building), config.camera)?;
                let shared = match config.task {
                    Task::AreaGoal(kind) => Some(area_field(building, kind)?),
                    Task::PointGoal | Task::Explore => None,
                };
                Ok((renderer, shared))
            })
            .collect::<Result<Vec<_>, TaskError>>()?;
        let envs = (0..n)
            .map(|i| {
                let b = i % buildings.len();
                GoalEnv::with_parts(
                    Arc::clone(&buildings[b]),
                    config.clone(),
                    seed.wrapping_add(i as u64),
                    parts[b].0.clone(),
                    parts[b].1.clone(),
                )
            })
            .collect::<Result<Vec<_>, _>>()?;
        let frame_len = config.frame_len();
        Ok(VecEnv {
            envs,
            seeds: (0..n).map(|i| seed.wrapping_add(i as u64)).collect(),
            frame_len,
            scoring: config.scoring,
            task: config.task,
            own: OwnBatch {
                frames: vec![0; n * frame_len],
                goals: vec![0.0; n * 2],
                rewards: vec![0.0; n],
                dones: vec![0; n],
            },
            last_episode: vec![None; n],
            final_frames: vec![0; n * frame_len],
            final_goals: vec![0.0; n * 2],
            terminated: vec![false; n],
            truncated: vec![false; n],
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

    /// Reseeds environment `i` with its seed (`seed + i` of [`new`](Self::new), or the last
    /// [`set_seeds`](Self::set_seeds)) and starts its first episode, into the own buffers
    /// (rewards, dones, terminated and truncated cleared).
    pub fn reset(&mut self) -> Result<(), TaskError> {
        self.with_own(|env, batch| env.reset_into(batch))
    }

    /// Starts the next episode of every environment's stream, without reseeding (Gymnasium's
    /// `reset()` without a seed), into the own buffers; cleared as by [`reset`](Self::reset).
    pub fn reset_next(&mut self) -> Result<(), TaskError> {
        self.with_own(|env, batch| env.reset_next_into(batch))
    }

    /// Environment `i`'s seed.
    pub fn seeds(&self) -> &[u64] {
        &self.seeds
    }

    /// Gives environment `i` the seed `seeds[i]`, in force from the next
    /// [`reset`](Self::reset) on (nothing moves now). One seed per environment.
    pub fn set_seeds(&mut self, seeds: &[u64]) -> Result<(), TaskError> {
        if seeds.len() != self.envs.len() {
            return Err(TaskError::Buffer {
                what: "seeds",
                len: seeds.len(),
                expected: self.envs.len(),
            });
        }
        self.seeds.copy_from_slice(seeds);
        Ok(())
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
        self.start_episodes(true, out)
    }

    /// As [`reset_next`](Self::reset_next), into the caller's buffers.
    pub fn reset_next_into(&mut self, out: Batch<'_>) -> Result<(), TaskError> {
        self.start_episodes(false, out)
    }

    /// Starts an episode in every environment, reseeding each first if `reseed`.
    fn start_episodes(&mut self, reseed: bool, out: Batch<'_>) -> Result<(), TaskError> {
        self.check(&out)?;
        for (i, env) in self.envs.iter_mut().enumerate() {
            if reseed {
                env.reseed(self.seeds[i]);
            }
            let frame = &mut out.frames[i * self.frame_len..(i + 1) * self.frame_len];
            env.reset(frame, &mut out.goals[i * 2..i * 2 + 2])?;
        }
        out.rewards.fill(0.0);
        out.dones.fill(0);
        self.terminated.fill(false);
        self.truncated.fill(false);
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
            let frames = i * self.frame_len..(i + 1) * self.frame_len;
            let goals = i * 2..i * 2 + 2;
            let frame = &mut out.frames[frames.clone()];
            let goal = &mut out.goals[goals.clone()];
            let step = env.step(action, frame, goal)?;
            out.rewards[i] = step.reward;
            out.dones[i] = u8::from(step.done);
            let terminated =
                step.done && ended_by_task(self.task, self.scoring, action, &step.info);
            self.terminated[i] = terminated;
            self.truncated[i] = step.done && !terminated;
            if step.done {
                // The episode's last frame and goal, before the reset draws over them.
                self.final_frames[frames].copy_from_slice(frame);
                self.final_goals[goals].copy_from_slice(goal);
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

    /// `[N]`: true where the last step ended an episode through the task (paper rule: the
    /// goal reached; habitat rule: STOP, at the goal or not). Cleared by a reset.
    pub fn terminated(&self) -> &[bool] {
        &self.terminated
    }

    /// `[N]`: true where the last step ended an episode because the step budget ran out (and
    /// the task did not end it in that step). Never both; `done` is either. Cleared by a reset.
    pub fn truncated(&self) -> &[bool] {
        &self.truncated
    }

    /// Final frames `[N, H, W, 3]`: where the last step ended environment `i`'s episode, that
    /// episode's last frame (what the step rendered before the reset); elsewhere whatever the
    /// slot held (the last earlier episode's, or zeros). Steps of the own and the caller's
    /// buffers alike write here; a reset leaves it alone.
    pub fn final_frames(&self) -> &[u8] {
        &self.final_frames
    }

    /// Final goal vectors `[N, 2]`, as [`final_frames`](Self::final_frames).
    pub fn final_goals(&self) -> &[f32] {
        &self.final_goals
    }

    /// Per environment, the last finished episode (since the last reset).
    pub fn last_episode(&self) -> &[Option<EpisodeInfo>] {
        &self.last_episode
    }

    pub fn envs(&self) -> &[GoalEnv] {
        &self.envs
    }
}

/// Whether a step that ended its episode ended it through the task rather than the budget
/// (the two ways [`Scoring::judge`] ends one): success, or habitat's STOP. Explore ends only
/// with its budget.
fn ended_by_task(task: Task, scoring: Scoring, action: Action, info: &EpisodeInfo) -> bool {
    task != Task::Explore
        && (info.success || (scoring == Scoring::Habitat && action == Action::Stay))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{splits, RegionKind};
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::cell::Cell;
    use std::sync::OnceLock;

    /// Counts this thread's heap allocations (the test harness runs tests on threads of their
    /// own, so one test's count is its own).
    struct Counting;

    thread_local! {
        static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
    }

    fn count() {
        // `try_with`: the thread's slot may be gone while it exits.
        let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
    }

    unsafe impl GlobalAlloc for Counting {
        unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
            count();
            unsafe { System.alloc(layout) }
        }
        unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
            unsafe { System.dealloc(ptr, layout) }
        }
        unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
            count();
            unsafe { System.alloc_zeroed(layout) }
        }
        unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
            count();
            unsafe { System.realloc(ptr, layout, new_size) }
        }
    }

    #[global_allocator]
    static ALLOCATOR: Counting = Counting;

    fn allocations() -> u64 {
        ALLOCATIONS.with(Cell::get)
    }

    fn building() -> Arc<Building> {
        static B: OnceLock<Arc<Building>> = OnceLock::new();
        Arc::clone(B.get_or_init(|| Arc::new(splits::building("test").unwrap())))
    }

    /// A single environment with its own buffers, seeded as a vector environment's.
    struct Twin {
        env: GoalEnv,
        frame: Vec<u8>,
        goal: [f32; 2],
    }

    impl Twin {
        fn new(config: &GoalEnvConfig, seed: u64) -> Twin {
            Twin {
                env: GoalEnv::new(building(), config.clone(), seed).unwrap(),
                frame: vec![0; config.frame_len()],
                goal: [0.0; 2],
            }
        }

        fn reset(&mut self) {
            self.env.reset(&mut self.frame, &mut self.goal).unwrap();
        }

        /// Asserts that environment `i` of `env` shows what this one does.
        fn assert_shown_by(&self, env: &VecEnv, i: usize) {
            let len = self.frame.len();
            assert!(
                env.frames()[i * len..(i + 1) * len] == self.frame[..],
                "env {i}"
            );
            assert_eq!(env.goals()[i * 2..i * 2 + 2], self.goal, "env {i}");
        }
    }

    #[test]
    fn final_frame_is_the_twin_envs_last_frame_and_other_slots_are_untouched() {
        for task in [Task::PointGoal, Task::AreaGoal(RegionKind::Washroom)] {
            let mut config = GoalEnvConfig::new(task);
            config.scoring = Scoring::Habitat;
            config.budget = Some(4);
            let len = config.frame_len();
            let mut env = VecEnv::new(building(), config.clone(), 3, 7).unwrap();
            env.reset().unwrap();
            let mut twins: Vec<Twin> = env.seeds().iter().map(|&s| Twin::new(&config, s)).collect();
            for (i, t) in twins.iter_mut().enumerate() {
                t.reset();
                t.assert_shown_by(&env, i);
            }
            // Habitat's STOP (0) ends an episode at once, the budget after 4 steps: env 0
            // stops, env 1 stops, env 2 runs out of steps, env 0 stops on its 4th step
            // (terminated, not truncated) as env 2 stops, env 1 runs out.
            let plan = [
                [0, 3, 1],
                [3, 0, 2],
                [1, 3, 3],
                [2, 1, 3],
                [0, 3, 0],
                [3, 3, 3],
            ];
            let (mut terminated, mut truncated, mut kept, mut differ) = (0, 0, 0, 0);
            for actions in plan {
                let final_frames = env.final_frames().to_vec();
                let final_goals = env.final_goals().to_vec();
                env.step(&actions).unwrap();
                for (i, t) in twins.iter_mut().enumerate() {
                    let action = Action::from_index(usize::from(actions[i])).unwrap();
                    let step = t.env.step(action, &mut t.frame, &mut t.goal).unwrap();
                    let (frame, goal) = (i * len..(i + 1) * len, i * 2..i * 2 + 2);
                    assert_eq!(env.dones()[i], u8::from(step.done), "{task:?} env {i}");
                    assert_eq!(env.rewards()[i], step.reward, "{task:?} env {i}");
                    if step.done {
                        assert!(env.final_frames()[frame.clone()] == t.frame[..], "env {i}");
                        assert_eq!(env.final_goals()[goal], t.goal, "env {i}");
                        assert_eq!(env.last_episode()[i], Some(step.info));
                        let by_budget = action != Action::Stay;
                        assert!(!by_budget || step.info.steps == 4, "the plan's premise");
                        assert_eq!(env.truncated()[i], by_budget, "env {i}");
                        assert_eq!(env.terminated()[i], !by_budget, "env {i}");
                        terminated += usize::from(!by_budget);
                        truncated += usize::from(by_budget);
                        differ += usize::from(env.frames()[frame] != t.frame[..]);
                        t.reset();
                    } else {
                        assert!(env.final_frames()[frame.clone()] == final_frames[frame]);
                        assert_eq!(env.final_goals()[goal.clone()], final_goals[goal]);
                        assert!(!env.terminated()[i] && !env.truncated()[i], "env {i}");
                        kept += 1;
                    }
                    // The frame returned is the new episode's first where one ended.
                    t.assert_shown_by(&env, i);
                }
            }
            assert_eq!((terminated, truncated, kept), (4, 2, 12), "{task:?}");
            assert!(differ > 0, "final frames equal to the next episodes' first");
            env.reset().unwrap();
            assert!(env.terminated().iter().chain(env.truncated()).all(|&b| !b));
        }
    }

    #[test]
    fn set_seeds_and_reset_next_play_the_streams_of_twin_envs() {
        let config = GoalEnvConfig::new(Task::PointGoal);
        let mut env = VecEnv::new(building(), config.clone(), 2, 3).unwrap();
        assert_eq!(env.seeds(), &[3, 4]);
        env.set_seeds(&[9, 1]).unwrap();
        assert_eq!(env.seeds(), &[9, 1]);
        env.reset().unwrap();
        let mut twins = [Twin::new(&config, 9), Twin::new(&config, 1)];
        for (i, t) in twins.iter_mut().enumerate() {
            t.reset();
            t.assert_shown_by(&env, i);
        }
        env.step(&[3, 3]).unwrap();
        env.reset_next().unwrap();
        assert!(env.dones().iter().all(|&d| d == 0) && env.rewards().iter().all(|&r| r == 0.0));
        for (i, t) in twins.iter_mut().enumerate() {
            t.reset(); // the stream's next episode
            t.assert_shown_by(&env, i);
        }
        env.reset().unwrap(); // the seeds' first episodes again
        for (i, t) in twins.iter_mut().enumerate() {
            t.env.reseed(env.seeds()[i]);
            t.reset();
            t.assert_shown_by(&env, i);
        }
        let e = env.set_seeds(&[5]).unwrap_err().to_string();
        assert!(e.contains("seeds buffer of 1 elements: expected 2"), "{e}");
        assert_eq!(env.seeds(), &[9, 1]);
    }

    /// A caller's buffers, as `step_into` takes them.
    struct Caller {
        frames: Vec<u8>,
        goals: Vec<f32>,
        rewards: Vec<f32>,
        dones: Vec<u8>,
    }

    impl Caller {
        fn batch(&mut self) -> Batch<'_> {
            Batch {
                frames: &mut self.frames,
                goals: &mut self.goals,
                rewards: &mut self.rewards,
                dones: &mut self.dones,
            }
        }
    }

    #[test]
    fn steps_allocate_nothing() {
        for task in [Task::PointGoal, Task::AreaGoal(RegionKind::Washroom)] {
            let mut config = GoalEnvConfig::new(task);
            config.budget = Some(6);
            let n = 4;
            let mut env = VecEnv::new(building(), config, n, 0).unwrap();
            let mut caller = Caller {
                frames: vec![0; env.frames().len()],
                goals: vec![0.0; n * 2],
                rewards: vec![0.0; n],
                dones: vec![0; n],
            };
            env.reset_into(caller.batch()).unwrap();
            env.reset().unwrap();
            let (mut moving, mut ending, mut ends) = (0, 0, 0);
            for t in 0..18u8 {
                let actions = [1 + t % 3, 3, 3, 2];
                let before = allocations();
                env.step_into(&actions, caller.batch()).unwrap();
                let between = allocations();
                env.step(&actions).unwrap();
                let after = allocations();
                for (count, dones) in [
                    (between - before, &caller.dones),
                    (after - between, &env.own.dones),
                ] {
                    if dones.contains(&1) {
                        ending += count;
                        ends += 1;
                    } else {
                        moving += count;
                    }
                }
            }
            eprintln!("{task:?}: {moving} allocations in steps, {ending} in the {ends} that reset");
            assert!(ends >= 4, "{task:?}: {ends} steps ended episodes");
            assert_eq!(moving, 0, "{task:?}");
            // AreaGoal's resets draw only a start (its field is shared): a step that ends
            // episodes, keeping their final frames, allocates nothing either. (PointGoal's
            // resets allocate inside its goal search, `GoalSampler::sample`.)
            if matches!(task, Task::AreaGoal(_)) {
                assert_eq!(ending, 0, "{task:?}");
            }
        }
    }
}
