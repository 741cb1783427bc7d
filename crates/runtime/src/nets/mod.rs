//! The nets (ψ inverse, α affordance, π subroutine, and μ meta for goal tasks) behind the
//! model contract.
//!
//! This module knows ONNX and the contract, not the robot: each wrapper exposes its inputs as
//! preallocated buffers to fill and its outputs as slices, at a batch size fixed at load.

pub mod contract;
pub mod error;
pub mod model;

pub use contract::{Contract, GoalTask, InputSpec, Role, TrainingSamples};
pub use error::NetError;
pub use model::Model;

use crate::action::Action;
use std::path::{Path, PathBuf};

/// File names inside a model folder.
pub const INVERSE_FILE: &str = "inverse.onnx";
pub const AFFORDANCE_FILE: &str = "affordance.onnx";
pub const SUBROUTINE_FILE: &str = "subroutine.onnx";
/// The meta-controller of a goal-task folder (with `subroutine.onnx`; no ψ or α needed).
pub const META_FILE: &str = "meta.onnx";

/// ψ(o_t, o_t+1) → action logits, for pseudo-labelling videos.
#[derive(Debug)]
pub struct Inverse {
    model: Model,
}

impl Inverse {
    pub fn load(path: &Path, batch: usize) -> Result<Inverse, NetError> {
        Ok(Inverse {
            model: Model::load(path, Role::Inverse, batch)?,
        })
    }

    pub fn from_bytes(bytes: &[u8], path: &Path, batch: usize) -> Result<Inverse, NetError> {
        Ok(Inverse {
            model: Model::from_bytes(bytes, path, Role::Inverse, batch)?,
        })
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    /// First frames, NCHW normalised, [N,3,H,W].
    pub fn obs_t_mut(&mut self) -> Result<&mut [f32], NetError> {
        self.model.input_mut(0)
    }

    /// Next frames, NCHW normalised, [N,3,H,W].
    pub fn obs_next_mut(&mut self) -> Result<&mut [f32], NetError> {
        self.model.input_mut(1)
    }

    /// Runs ψ; returns action logits [N,4].
    pub fn run(&mut self) -> Result<&[f32], NetError> {
        self.model.run()?;
        Ok(self.model.output(0))
    }
}

/// α(o) → subroutine logits.
#[derive(Debug)]
pub struct Affordance {
    model: Model,
    k: usize,
    t: usize,
}

impl Affordance {
    pub fn load(path: &Path, batch: usize) -> Result<Affordance, NetError> {
        Affordance::new(Model::load(path, Role::Affordance, batch)?)
    }

    pub fn from_bytes(bytes: &[u8], path: &Path, batch: usize) -> Result<Affordance, NetError> {
        Affordance::new(Model::from_bytes(bytes, path, Role::Affordance, batch)?)
    }

    fn new(model: Model) -> Result<Affordance, NetError> {
        let c = model.contract();
        let (k, t) = (
            c.num_subroutines.unwrap_or(1),
            c.subroutine_length.unwrap_or(1),
        );
        Ok(Affordance { model, k, t })
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    /// K, the number of subroutines.
    pub fn num_subroutines(&self) -> usize {
        self.k
    }

    /// T, the steps per subroutine the affordance model was trained for.
    pub fn subroutine_length(&self) -> usize {
        self.t
    }

    /// Frames, NCHW normalised, [N,3,H,W].
    pub fn obs_mut(&mut self) -> Result<&mut [f32], NetError> {
        self.model.input_mut(0)
    }

    /// Runs α; returns subroutine logits [N,K].
    pub fn run(&mut self) -> Result<&[f32], NetError> {
        self.model.run()?;
        Ok(self.model.output(0))
    }
}

/// μ(o, goal) → subroutine logits: which subroutine π runs next in a goal task.
#[derive(Debug)]
pub struct Meta {
    model: Model,
    k: usize,
    l: usize,
    task: GoalTask,
}

impl Meta {
    pub fn load(path: &Path, batch: usize) -> Result<Meta, NetError> {
        Meta::new(Model::load(path, Role::Meta, batch)?)
    }

    pub fn from_bytes(bytes: &[u8], path: &Path, batch: usize) -> Result<Meta, NetError> {
        Meta::new(Model::from_bytes(bytes, path, Role::Meta, batch)?)
    }

    fn new(model: Model) -> Result<Meta, NetError> {
        let c = model.contract();
        let (k, l) = (
            c.num_subroutines.unwrap_or(1),
            c.subroutine_length.unwrap_or(1),
        );
        let task = c.task.unwrap_or(GoalTask::PointGoal);
        Ok(Meta { model, k, l, task })
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    /// K, the number of subroutines μ chooses from.
    pub fn num_subroutines(&self) -> usize {
        self.k
    }

    /// L, the steps each chosen subroutine runs before μ chooses again (not necessarily π's T).
    pub fn subroutine_length(&self) -> usize {
        self.l
    }

    /// The task μ was trained for.
    pub fn task(&self) -> GoalTask {
        self.task
    }

    /// Frames, NCHW normalised, [N,3,H,W].
    pub fn obs_mut(&mut self) -> Result<&mut [f32], NetError> {
        self.model.input_mut(0)
    }

    /// Goal vectors [N,2]: (distance m, angle rad counter-clockwise from the heading); zeros
    /// for AreaGoal.
    pub fn goal_mut(&mut self) -> Result<&mut [f32], NetError> {
        self.model.input_mut(1)
    }

    /// Runs μ on the inputs already written; returns subroutine logits [N,K].
    pub fn run(&mut self) -> Result<&[f32], NetError> {
        self.model.run()?;
        Ok(self.model.output(0))
    }

    /// Runs μ on one normalised frame ([3,H,W], every batch row the same) and one goal vector;
    /// returns subroutine logits [N,K]. Copies into the preallocated inputs: no allocation
    /// outside tract's own run.
    pub fn logits(&mut self, frame: &[f32], goal: [f32; 2]) -> Result<&[f32], NetError> {
        let batch = self.model.batch();
        let obs = self.model.input_mut(0)?;
        let row_len = obs.len() / batch;
        if frame.len() != row_len {
            return Err(NetError::InputLength {
                path: self.model.path().to_owned(),
                role: Role::Meta.name(),
                input: "obs",
                expected: row_len,
                found: frame.len(),
            });
        }
        for row in obs.chunks_exact_mut(row_len) {
            row.copy_from_slice(frame);
        }
        for row in self.goal_mut()?.chunks_exact_mut(2) {
            row.copy_from_slice(&goal);
        }
        self.run()
    }
}

/// π(o, z, a_prev, h) → (action logits, h_next). The recurrent state is an explicit input and
/// output, never kept inside tract, so the caller's ring buffer owns it.
#[derive(Debug)]
pub struct Subroutine {
    model: Model,
    k: usize,
    hidden: usize,
    t: usize,
}

impl Subroutine {
    /// Loads π, refusing a hidden size above `max_hidden` (the ring buffer's slot width).
    pub fn load(path: &Path, batch: usize, max_hidden: usize) -> Result<Subroutine, NetError> {
        let bytes = model::read_model(path, Role::Subroutine)?;
        Subroutine::from_bytes(&bytes, path, batch, max_hidden)
    }

    pub fn from_bytes(
        bytes: &[u8],
        path: &Path,
        batch: usize,
        max_hidden: usize,
    ) -> Result<Subroutine, NetError> {
        // Checked before the model makes its tensors: a hostile hidden size must not size one.
        let fits = |c: &Contract| match c.hidden_size.unwrap_or(0) {
            hidden if hidden > max_hidden => Err(NetError::HiddenTooLarge {
                path: path.to_owned(),
                role: Role::Subroutine.name(),
                hidden,
                max: max_hidden,
            }),
            _ => Ok(()),
        };
        let model = Model::from_bytes_checked(bytes, path, Role::Subroutine, batch, fits)?;
        let c = model.contract();
        let hidden = c.hidden_size.unwrap_or(0);
        let (k, t) = (
            c.num_subroutines.unwrap_or(1),
            c.subroutine_length.unwrap_or(1),
        );
        Ok(Subroutine {
            model,
            k,
            hidden,
            t,
        })
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    pub fn num_subroutines(&self) -> usize {
        self.k
    }

    /// Hd, the width of h.
    pub fn hidden_size(&self) -> usize {
        self.hidden
    }

    /// T, steps per subroutine.
    pub fn subroutine_length(&self) -> usize {
        self.t
    }

    /// Frames, NCHW normalised, [N,3,H,W].
    pub fn obs_mut(&mut self) -> Result<&mut [f32], NetError> {
        self.model.input_mut(0)
    }

    /// z one-hot [N,K].
    pub fn z_mut(&mut self) -> Result<&mut [f32], NetError> {
        self.model.input_mut(1)
    }

    /// Previous action one-hot [N,4].
    pub fn prev_action_mut(&mut self) -> Result<&mut [f32], NetError> {
        self.model.input_mut(2)
    }

    /// Hidden state [N,Hd].
    pub fn h_mut(&mut self) -> Result<&mut [f32], NetError> {
        self.model.input_mut(3)
    }

    /// Writes z and the previous action as one-hots for batch row 0..N (all rows the same).
    pub fn set_z_and_prev_action(&mut self, z: usize, prev: Action) -> Result<(), NetError> {
        let k = self.k;
        for (i, v) in self.z_mut()?.iter_mut().enumerate() {
            *v = if i % k == z { 1.0 } else { 0.0 };
        }
        for (i, v) in self.prev_action_mut()?.iter_mut().enumerate() {
            *v = if i % Action::COUNT == prev.index() {
                1.0
            } else {
                0.0
            };
        }
        Ok(())
    }

    /// Runs π; returns (action logits [N,4], h_next [N,Hd]).
    pub fn run(&mut self) -> Result<(&[f32], &[f32]), NetError> {
        self.model.run()?;
        Ok((self.model.output(0), self.model.output(1)))
    }
}

/// The three nets of a model folder, checked to agree with each other.
#[derive(Debug)]
pub struct Nets {
    pub inverse: Inverse,
    pub affordance: Affordance,
    pub subroutine: Subroutine,
}

/// The three file paths of a model folder.
pub fn model_paths(dir: &Path) -> [PathBuf; 3] {
    [
        dir.join(INVERSE_FILE),
        dir.join(AFFORDANCE_FILE),
        dir.join(SUBROUTINE_FILE),
    ]
}

impl Nets {
    /// Loads all three nets from `dir` at batch size `batch`; π's hidden size must fit `max_hidden`.
    pub fn load(dir: &Path, batch: usize, max_hidden: usize) -> Result<Nets, NetError> {
        let [inv, aff, sub] = model_paths(dir);
        let nets = Nets {
            inverse: Inverse::load(&inv, batch)?,
            affordance: Affordance::load(&aff, batch)?,
            subroutine: Subroutine::load(&sub, batch, max_hidden)?,
        };
        check_agree(nets.affordance.model(), nets.subroutine.model())?;
        Ok(nets)
    }
}

/// Checks that μ and π can share one preprocessed frame and one z: same image size,
/// normalisation and K. T may differ: μ's L is how long it lets each choice run.
pub fn check_meta_agree(meta: &Model, subroutine: &Model) -> Result<(), NetError> {
    check_chooser_agrees(meta, subroutine, false)
}

/// Checks that α and π can share one preprocessed frame and one z: same image size,
/// normalisation, K and T.
pub fn check_agree(affordance: &Model, subroutine: &Model) -> Result<(), NetError> {
    check_chooser_agrees(affordance, subroutine, true)
}

/// The net that chooses z against π: image and normalisation, K, and T when `same_t`.
fn check_chooser_agrees(chooser: &Model, subroutine: &Model, same_t: bool) -> Result<(), NetError> {
    let (a, s) = (chooser.contract(), subroutine.contract());
    let mismatch = |what: &'static str, first: String, second: String| NetError::Mismatch {
        what,
        first: chooser.path().to_owned(),
        first_value: first,
        second: subroutine.path().to_owned(),
        second_value: second,
    };
    if a.input != s.input {
        return Err(mismatch(
            "image size and normalisation",
            a.input.to_string(),
            s.input.to_string(),
        ));
    }
    if a.num_subroutines != s.num_subroutines {
        return Err(mismatch(
            "vmsr.num_subroutines",
            or_none(a.num_subroutines),
            or_none(s.num_subroutines),
        ));
    }
    if same_t && a.subroutine_length != s.subroutine_length {
        return Err(mismatch(
            "vmsr.subroutine_length",
            or_none(a.subroutine_length),
            or_none(s.subroutine_length),
        ));
    }
    Ok(())
}

/// A metadata number for a message, or "none" where the model does not declare it.
fn or_none(v: Option<usize>) -> String {
    v.map_or_else(|| "none".into(), |v| v.to_string())
}
