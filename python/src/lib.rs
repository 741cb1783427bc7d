//! `vmsr_env`: the goal-task vector environment (PointGoal, AreaGoal) for Python learners.
//!
//! Zero copy: the `VecEnv` allocates its numpy arrays once (frames `[n, H, W, 3]` uint8, goals
//! `[n, 2]` float32, rewards `[n]` float32, dones `[n]` uint8; for Gymnasium also terminated and
//! truncated `[n]` bool, final frames `[n, H, W, 3]` uint8 and final goals `[n, 2]` float32)
//! and every `reset` / `step` renders and writes into their memory in place, returning the
//! same array objects. So the arrays a step returns are overwritten by the next one: copy what
//! you want to keep. Stepping releases the GIL. Every refused input is a `ValueError` carrying
//! the Rust message, which names the argument.
//!
//! Underneath is one `vmsr_sim::tasks::VecEnv` (one renderer scene and AreaGoal field shared
//! by every environment), stepped into the numpy arrays' memory. What it keeps of the
//! episodes a step ends before resetting them at once (the episode's last frame and goal, and
//! why it ended: `terminated`, the task ended it; `truncated`, the step budget ran out first)
//! is copied into the arrays `final_frames`, `final_goals`, `terminated` and `truncated`.

use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArray4, PyArrayLike1, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::sync::Arc;
use vmsr_sim::splits;
use vmsr_sim::tasks::vec_env::{action_from, Batch, MAX_ENVS};
use vmsr_sim::tasks::{EpisodeInfo, GoalEnvConfig, RewardKind, Scoring, Task, TaskError};

type Arrays = (
    Py<PyArray4<u8>>,
    Py<PyArray2<f32>>,
    Py<PyArray1<f32>>,
    Py<PyArray1<u8>>,
    Py<PyList>,
);

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// `name` as a count in `lo..=hi`, or a ValueError naming it.
fn ranged(name: &str, value: i64, lo: i64, hi: i64) -> PyResult<u64> {
    if value < lo || value > hi {
        return Err(PyValueError::new_err(format!(
            "{name} = {value}: expected {lo}..={hi}"
        )));
    }
    Ok(value as u64)
}

/// The numpy arrays a `VecEnv` writes into, allocated once.
struct Buffers {
    frames: Py<PyArray4<u8>>,
    goals: Py<PyArray2<f32>>,
    rewards: Py<PyArray1<f32>>,
    dones: Py<PyArray1<u8>>,
    terminated: Py<PyArray1<bool>>,
    truncated: Py<PyArray1<bool>>,
    final_frames: Py<PyArray4<u8>>,
    final_goals: Py<PyArray2<f32>>,
}

/// One finished episode of a step: which environment, how it went, whether the budget ended it.
struct Finished {
    env: usize,
    info: EpisodeInfo,
    truncated: bool,
}

/// The buildings of `building` (one named building, or every floor of a split such as
/// `train-inverse`), or the ROS map `map` (its YAML file) instead, and the name to report.
fn load_buildings(
    building: &str,
    map: Option<std::path::PathBuf>,
) -> PyResult<(Vec<Arc<vmsr_sim::Building>>, String)> {
    if let Some(map) = map {
        let b = vmsr_sim::rosmap::load(&map)
            .map_err(|e| PyValueError::new_err(format!("map {}: {e}", map.display())))?;
        let name = b.name.clone();
        return Ok((vec![Arc::new(b)], name));
    }
    let names = if splits::SPLITS.contains(&building) {
        splits::buildings_in(building)
            .map_err(|e| PyValueError::new_err(format!("building: {e}")))?
    } else {
        vec![building.to_string()]
    };
    let buildings = names
        .iter()
        .map(|n| {
            splits::building(n)
                .map(Arc::new)
                .map_err(|e| PyValueError::new_err(format!("building: {e}")))
        })
        .collect::<PyResult<Vec<_>>>()?;
    Ok((buildings, building.to_string()))
}

/// N PointGoal / AreaGoal / Explore environments in one building (or across a split's floors),
/// stepped together (gym vector-env convention: a finished environment is reset at once; its
/// frame is the new episode's first, its finished episode is reported in `infos` and its last
/// frame and goal are kept in `final_frames` / `final_goals`).
#[pyclass(module = "vmsr_env", name = "VecEnv")]
struct VecEnv {
    env: vmsr_sim::tasks::VecEnv,
    /// The last step's actions, checked (reused: no allocation per step).
    actions: Vec<u8>,
    frame_len: usize,
    shape: (usize, usize, usize),
    task: Task,
    scoring: Scoring,
    reward: RewardKind,
    budget: u32,
    diagonal_m: f32,
    building: String,
    buffers: Buffers,
    finished: Vec<Finished>,
}

#[pymethods]
impl VecEnv {
    #[new]
    #[pyo3(signature = (task="pointgoal", building="test", n=8, width=80, height=60, seed=0, reward="dense", scoring="paper", budget=None, map=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        task: &str,
        building: &str,
        n: i64,
        width: i64,
        height: i64,
        seed: i64,
        reward: &str,
        scoring: &str,
        budget: Option<i64>,
        map: Option<std::path::PathBuf>,
    ) -> PyResult<VecEnv> {
        let mut config = GoalEnvConfig::new(Task::parse(task).map_err(value_error)?);
        config.reward = RewardKind::parse(reward).map_err(value_error)?;
        config.scoring = Scoring::parse(scoring).map_err(value_error)?;
        config.camera.width = ranged("width", width, 1, 8192)? as u32;
        config.camera.height = ranged("height", height, 1, 8192)? as u32;
        config.budget = budget
            .map(|b| ranged("budget", b, 1, 100_000).map(|b| b as u32))
            .transpose()?;
        let n = ranged("n", n, 1, MAX_ENVS as i64)? as usize;
        let seed = ranged("seed", seed, 0, i64::MAX)?;
        let (buildings, name) = load_buildings(building, map)?;
        let env = py
            .detach(|| vmsr_sim::tasks::VecEnv::across(&buildings, config.clone(), n, seed))
            .map_err(value_error)?;
        let diagonal_m = buildings
            .iter()
            .map(|b| {
                let grid = &b.grid;
                (grid.width() as f32 * grid.cell_m()).hypot(grid.height() as f32 * grid.cell_m())
            })
            .fold(0.0, f32::max);
        let (h, w) = (config.camera.height as usize, config.camera.width as usize);
        Ok(VecEnv {
            env,
            actions: vec![0; n],
            frame_len: config.frame_len(),
            shape: (h, w, 3),
            task: config.task,
            scoring: config.scoring,
            reward: config.reward,
            budget: config.budget(),
            diagonal_m,
            building: name,
            buffers: Buffers {
                frames: PyArray4::zeros(py, [n, h, w, 3], false).unbind(),
                goals: PyArray2::zeros(py, [n, 2], false).unbind(),
                rewards: PyArray1::zeros(py, n, false).unbind(),
                dones: PyArray1::zeros(py, n, false).unbind(),
                terminated: PyArray1::zeros(py, n, false).unbind(),
                truncated: PyArray1::zeros(py, n, false).unbind(),
                final_frames: PyArray4::zeros(py, [n, h, w, 3], false).unbind(),
                final_goals: PyArray2::zeros(py, [n, 2], false).unbind(),
            },
            finished: Vec::with_capacity(n),
        })
    }

    /// Number of environments.
    #[getter]
    fn n(&self) -> usize {
        self.env.len()
    }

    /// The task's name: `pointgoal`, `areagoal` or `explore`.
    #[getter]
    fn task(&self) -> &'static str {
        self.task.name()
    }

    /// True where the task gives a goal vector (PointGoal); AreaGoal's goals are zeros.
    #[getter]
    fn has_goal(&self) -> bool {
        self.task.has_goal()
    }

    /// The success rule's name: `paper` or `habitat`.
    #[getter]
    fn scoring(&self) -> &'static str {
        self.scoring.name()
    }

    /// The reward's name: `dense`, `sparse` or `sparse-slack`.
    #[getter]
    fn reward(&self) -> &'static str {
        self.reward.name()
    }

    /// Steps per episode in force (the task's default unless `budget` was given).
    #[getter]
    fn budget(&self) -> u32 {
        self.budget
    }

    /// The building's name (a split's name for the environments spread over its floors; a
    /// ROS map's for `map=`).
    #[getter]
    fn building(&self) -> &str {
        &self.building
    }

    /// (height, width, 3) of one frame.
    #[getter]
    fn frame_shape(&self) -> (usize, usize, usize) {
        self.shape
    }

    /// The diagonal of the building's grid, metres: no goal distance is longer.
    #[getter]
    fn diagonal_m(&self) -> f32 {
        self.diagonal_m
    }

    /// Each environment's seed at its last reseed (construction or `reset`).
    #[getter]
    fn seeds(&self) -> Vec<u64> {
        self.env.seeds().to_vec()
    }

    /// `[n]` bool: the last step ended env i's episode through the task (paper rule: the goal
    /// reached; habitat rule: STOP, at the goal or not). The array is reused by every step.
    #[getter]
    fn terminated(&self, py: Python<'_>) -> Py<PyArray1<bool>> {
        self.buffers.terminated.clone_ref(py)
    }

    /// `[n]` bool: the last step ended env i's episode because the step budget ran out (and
    /// the task did not end it in that step). The array is reused by every step.
    #[getter]
    fn truncated(&self, py: Python<'_>) -> Py<PyArray1<bool>> {
        self.buffers.truncated.clone_ref(py)
    }

    /// `[n, H, W, 3]` uint8: where the last step ended env i's episode (`dones[i]`), the
    /// episode's last frame, seen before the reset; elsewhere stale. Reused by every step.
    #[getter]
    fn final_frames(&self, py: Python<'_>) -> Py<PyArray4<u8>> {
        self.buffers.final_frames.clone_ref(py)
    }

    /// `[n, 2]` float32: as `final_frames`, the finished episode's last goal vector.
    #[getter]
    fn final_goals(&self, py: Python<'_>) -> Py<PyArray2<f32>> {
        self.buffers.final_goals.clone_ref(py)
    }

    /// Starts an episode in every environment; returns `(frames, goals, rewards, dones, infos)`
    /// with zero rewards and dones, empty infos.
    ///
    /// `seed=None, reseed=True` (as `reset()` always did): env i restarts from the seed it had
    /// (`seed + i` of the constructor), so every such reset plays the same episodes.
    /// `seed=s`: env i is reseeded with `s + i` (from now on, its seed); `seed=[s0, s1, ...]`:
    /// env i with `s_i`. `reseed=False` (no seed): each env starts the next episode of its
    /// stream instead (Gymnasium's `reset()` without a seed).
    #[pyo3(signature = (seed=None, reseed=true))]
    fn reset(
        &mut self,
        py: Python<'_>,
        seed: Option<&Bound<'_, PyAny>>,
        reseed: bool,
    ) -> PyResult<Arrays> {
        let n = self.env.len();
        let seeds = match seed {
            None => None,
            Some(s) if !reseed => {
                return Err(PyValueError::new_err(format!(
                    "seed = {s}: reseed=False starts each stream's next episode, give no seed"
                )))
            }
            Some(s) => Some(if let Ok(base) = s.extract::<i64>() {
                let base = ranged("seed", base, 0, i64::MAX)?;
                (0..n).map(|i| base.wrapping_add(i as u64)).collect()
            } else {
                let list: Vec<i64> = s.extract().map_err(|_| {
                    PyValueError::new_err(format!(
                        "seed = {s}: expected an integer or a sequence of {n} integers"
                    ))
                })?;
                if list.len() != n {
                    return Err(PyValueError::new_err(format!(
                        "seed: {} seeds given for {n} environments",
                        list.len()
                    )));
                }
                list.iter()
                    .map(|&v| ranged("seed", v, 0, i64::MAX))
                    .collect::<PyResult<Vec<u64>>>()?
            }),
        };
        if let Some(seeds) = seeds {
            self.env.set_seeds(&seeds).map_err(value_error)?;
        }
        self.run(py, if reseed { Run::Reset } else { Run::ResetNext })
    }

    /// Steps env i with `actions[i]` (0 stay, 1 left, 2 right, 3 forward; under the habitat
    /// rule 0 is STOP). Returns `(frames, goals, rewards, dones, infos)`: the same arrays
    /// every call, overwritten in place; `infos` is a list of dicts, one per episode that
    /// ended in this step (`env`, `success`, `spl`, `steps`, `collisions`, `geodesic_start`,
    /// `path_length`, `distance_left`, `truncated`). `terminated`, `truncated`,
    /// `final_frames` and `final_goals` are updated too.
    fn step(
        &mut self,
        py: Python<'_>,
        actions: PyArrayLike1<'_, i64, AllowTypeChange>,
    ) -> PyResult<Arrays> {
        let actions = actions
            .as_slice()
            .map_err(|e| PyValueError::new_err(format!("actions: {e}")))?;
        if actions.len() != self.env.len() {
            return Err(PyValueError::new_err(format!(
                "actions: {} given for {} environments",
                actions.len(),
                self.env.len()
            )));
        }
        // All checked before any environment moves.
        for (i, (slot, &a)) in self.actions.iter_mut().zip(actions).enumerate() {
            *slot = action_from(i, a).map_err(|e| PyValueError::new_err(format!("actions: {e}")))?
                as u8;
        }
        self.run(py, Run::Step)
    }
}

/// What [`VecEnv::run`] does.
#[derive(Clone, Copy, PartialEq)]
enum Run {
    /// Each environment restarts from its seed.
    Reset,
    /// Each environment starts its stream's next episode.
    ResetNext,
    /// Steps with the checked `actions`.
    Step,
}

impl VecEnv {
    /// Resets or steps the vector environment into the numpy arrays' memory with the GIL
    /// released, then copies what it kept of the episodes that ended (why, and where one
    /// did, its last frame and goal) into the Gymnasium arrays.
    fn run(&mut self, py: Python<'_>, what: Run) -> PyResult<Arrays> {
        let VecEnv {
            env,
            actions,
            frame_len,
            buffers,
            finished,
            ..
        } = self;
        let frame_len = *frame_len;
        finished.clear();
        {
            let b = &*buffers;
            let mut f = b.frames.bind(py).readwrite();
            let mut g = b.goals.bind(py).readwrite();
            let mut r = b.rewards.bind(py).readwrite();
            let mut d = b.dones.bind(py).readwrite();
            let mut term = b.terminated.bind(py).readwrite();
            let mut trunc = b.truncated.bind(py).readwrite();
            let mut ff = b.final_frames.bind(py).readwrite();
            let mut fg = b.final_goals.bind(py).readwrite();
            let frames = f.as_slice_mut().map_err(value_error)?;
            let goals = g.as_slice_mut().map_err(value_error)?;
            let rewards = r.as_slice_mut().map_err(value_error)?;
            let dones = d.as_slice_mut().map_err(value_error)?;
            let terminated = term.as_slice_mut().map_err(value_error)?;
            let truncated = trunc.as_slice_mut().map_err(value_error)?;
            let final_frames = ff.as_slice_mut().map_err(value_error)?;
            let final_goals = fg.as_slice_mut().map_err(value_error)?;
            py.detach(|| -> Result<(), TaskError> {
                let out = Batch {
                    frames,
                    goals,
                    rewards,
                    dones: &mut *dones,
                };
                match what {
                    Run::Reset => env.reset_into(out)?,
                    Run::ResetNext => env.reset_next_into(out)?,
                    Run::Step => env.step_into(actions, out)?,
                }
                terminated.copy_from_slice(env.terminated());
                truncated.copy_from_slice(env.truncated());
                if what == Run::Step {
                    for (i, _) in dones.iter().enumerate().filter(|(_, &d)| d == 1) {
                        let (frame, goal) = (i * frame_len..(i + 1) * frame_len, i * 2..i * 2 + 2);
                        final_frames[frame.clone()].copy_from_slice(&env.final_frames()[frame]);
                        final_goals[goal.clone()].copy_from_slice(&env.final_goals()[goal]);
                        let info = env.last_episode()[i].expect("a finished episode is kept");
                        finished.push(Finished {
                            env: i,
                            info,
                            truncated: env.truncated()[i],
                        });
                    }
                }
                Ok(())
            })
            .map_err(value_error)?;
        }
        let infos = PyList::empty(py);
        for done in finished.iter() {
            infos.append(info_dict(py, done)?)?;
        }
        Ok((
            buffers.frames.clone_ref(py),
            buffers.goals.clone_ref(py),
            buffers.rewards.clone_ref(py),
            buffers.dones.clone_ref(py),
            infos.unbind(),
        ))
    }
}

fn info_dict<'py>(py: Python<'py>, done: &Finished) -> PyResult<Bound<'py, PyDict>> {
    let (d, info) = (PyDict::new(py), &done.info);
    d.set_item("env", done.env)?;
    d.set_item("success", info.success)?;
    d.set_item("spl", info.spl)?;
    d.set_item("steps", info.steps)?;
    d.set_item("collisions", info.collisions)?;
    d.set_item("geodesic_start", info.geodesic_start)?;
    d.set_item("path_length", info.path_length)?;
    d.set_item("distance_left", info.distance_left)?;
    d.set_item("truncated", done.truncated)?;
    Ok(d)
}

#[pymodule]
fn vmsr_env(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<VecEnv>()?;
    Ok(())
}
