//! `vmsr_env`: the goal-task vector environment (PointGoal, AreaGoal) for Python learners.
//!
//! Zero copy: the `VecEnv` allocates its numpy arrays once (frames `[n, H, W, 3]` uint8, goals
//! `[n, 2]` float32, rewards `[n]` float32, dones `[n]` uint8) and every `reset` / `step`
//! renders and writes into their memory in place, returning the same array objects. So the
//! arrays a step returns are overwritten by the next one: copy what you want to keep. Stepping
//! releases the GIL. Every refused input is a `ValueError` carrying the Rust message, which
//! names the argument.

use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArray4, PyArrayLike1, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::sync::Arc;
use vmsr_sim::splits;
use vmsr_sim::tasks::vec_env::{action_from, Batch};
use vmsr_sim::tasks::{EpisodeInfo, GoalEnvConfig, RewardKind, Scoring, Task};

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

/// N PointGoal / AreaGoal environments in one building, stepped together (gym vector-env
/// convention: a finished environment is reset at once; its frame is the new episode's first
/// and its finished episode is reported in `infos`).
#[pyclass(module = "vmsr_env", name = "VecEnv")]
struct VecEnv {
    inner: vmsr_sim::tasks::VecEnv,
    frames: Py<PyArray4<u8>>,
    goals: Py<PyArray2<f32>>,
    rewards: Py<PyArray1<f32>>,
    dones: Py<PyArray1<u8>>,
}

#[pymethods]
impl VecEnv {
    #[new]
    #[pyo3(signature = (task="pointgoal", building="test", n=8, width=80, height=60, seed=0, reward="dense", scoring="paper", budget=None))]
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
    ) -> PyResult<VecEnv> {
        let mut config = GoalEnvConfig::new(Task::parse(task).map_err(value_error)?);
        config.reward = RewardKind::parse(reward).map_err(value_error)?;
        config.scoring = Scoring::parse(scoring).map_err(value_error)?;
        config.camera.width = ranged("width", width, 1, 8192)? as u32;
        config.camera.height = ranged("height", height, 1, 8192)? as u32;
        config.budget = budget
            .map(|b| ranged("budget", b, 1, 100_000).map(|b| b as u32))
            .transpose()?;
        let n = ranged("n", n, 1, vmsr_sim::tasks::vec_env::MAX_ENVS as i64)? as usize;
        let seed = ranged("seed", seed, 0, i64::MAX)?;
        let building = Arc::new(
            splits::building(building)
                .map_err(|e| PyValueError::new_err(format!("building: {e}")))?,
        );
        let inner = py
            .detach(|| vmsr_sim::tasks::VecEnv::new(building, config, n, seed))
            .map_err(value_error)?;
        let (h, w, c) = inner.frame_shape();
        Ok(VecEnv {
            inner,
            frames: PyArray4::zeros(py, [n, h, w, c], false).unbind(),
            goals: PyArray2::zeros(py, [n, 2], false).unbind(),
            rewards: PyArray1::zeros(py, n, false).unbind(),
            dones: PyArray1::zeros(py, n, false).unbind(),
        })
    }

    /// Number of environments.
    #[getter]
    fn n(&self) -> usize {
        self.inner.len()
    }

    /// Starts every environment's first episode (env i seeded `seed + i`); returns
    /// `(frames, goals, rewards, dones, infos)` with zero rewards and dones, empty infos.
    fn reset(&mut self, py: Python<'_>) -> PyResult<Arrays> {
        self.run(py, None)
    }

    /// Steps env i with `actions[i]` (0 stay, 1 left, 2 right, 3 forward; under the habitat
    /// rule 0 is STOP). Returns `(frames, goals, rewards, dones, infos)`: the same arrays
    /// every call, overwritten in place; `infos` is a list of dicts, one per episode that
    /// ended in this step (`env`, `success`, `spl`, `steps`, `collisions`, `geodesic_start`,
    /// `path_length`, `distance_left`).
    fn step(
        &mut self,
        py: Python<'_>,
        actions: PyArrayLike1<'_, i64, AllowTypeChange>,
    ) -> PyResult<Arrays> {
        let actions = actions
            .as_slice()
            .map_err(|e| PyValueError::new_err(format!("actions: {e}")))?;
        if actions.len() != self.inner.len() {
            return Err(PyValueError::new_err(format!(
                "actions: {} given for {} environments",
                actions.len(),
                self.inner.len()
            )));
        }
        let actions = actions
            .iter()
            .enumerate()
            .map(|(i, &a)| action_from(i, a).map(|a| a as u8))
            .collect::<Result<Vec<u8>, _>>()
            .map_err(|e| PyValueError::new_err(format!("actions: {e}")))?;
        self.run(py, Some(actions))
    }
}

impl VecEnv {
    /// Resets (`None`) or steps into the numpy arrays' memory with the GIL released.
    fn run(&mut self, py: Python<'_>, actions: Option<Vec<u8>>) -> PyResult<Arrays> {
        let VecEnv {
            inner,
            frames,
            goals,
            rewards,
            dones,
        } = self;
        {
            let mut f = frames.bind(py).readwrite();
            let mut g = goals.bind(py).readwrite();
            let mut r = rewards.bind(py).readwrite();
            let mut d = dones.bind(py).readwrite();
            let batch = Batch {
                frames: f.as_slice_mut().map_err(value_error)?,
                goals: g.as_slice_mut().map_err(value_error)?,
                rewards: r.as_slice_mut().map_err(value_error)?,
                dones: d.as_slice_mut().map_err(value_error)?,
            };
            py.detach(|| match &actions {
                None => inner.reset_into(batch),
                Some(a) => inner.step_into(a, batch),
            })
            .map_err(value_error)?;
        }
        let infos = PyList::empty(py);
        if actions.is_some() {
            let dones = self.dones.bind(py).readonly();
            let dones = dones.as_slice().map_err(value_error)?;
            for (i, (&done, last)) in dones.iter().zip(self.inner.last_episode()).enumerate() {
                if let (1, Some(info)) = (done, last) {
                    infos.append(info_dict(py, i, info)?)?;
                }
            }
        }
        Ok((
            self.frames.clone_ref(py),
            self.goals.clone_ref(py),
            self.rewards.clone_ref(py),
            self.dones.clone_ref(py),
            infos.unbind(),
        ))
    }
}

fn info_dict<'py>(py: Python<'py>, env: usize, info: &EpisodeInfo) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("env", env)?;
    d.set_item("success", info.success)?;
    d.set_item("spl", info.spl)?;
    d.set_item("steps", info.steps)?;
    d.set_item("collisions", info.collisions)?;
    d.set_item("geodesic_start", info.geodesic_start)?;
    d.set_item("path_length", info.path_length)?;
    d.set_item("distance_left", info.distance_left)?;
    Ok(d)
}

#[pymodule]
fn vmsr_env(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<VecEnv>()?;
    Ok(())
}
