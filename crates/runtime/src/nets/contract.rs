//! The model contract: what a vmsr ONNX file says about itself in `metadata_props`, and the
//! tensors each role must have.
//!
//! The metadata is read from the ONNX proto before tract parses the graph, so a wrong file is
//! refused with the key that is wrong rather than a deep graph error.

use super::error::NetError;
use crate::action::Action;
use std::path::Path;

/// The contract version this runtime implements (`vmsr.contract`).
pub const CONTRACT_VERSION: &str = "1";

/// Largest image side a model may ask for, pixels. Sizes come from the file, and every input
/// tensor and each frame's preprocessing is allocated from them, so they are bounded before
/// anything is made (the shipped models take 80 x 60; a camera delivers at most 4096 a side).
pub const MAX_IMAGE_SIDE: usize = 1024;
/// Most subroutines K a model may declare (the paper uses 4).
pub const MAX_SUBROUTINES: usize = 256;
/// Widest hidden state a contract may declare; the runtime's own limit (its ring buffer's
/// slot width) is smaller and checked at load, before any tensor is made.
pub const MAX_HIDDEN_SIZE: usize = 65_536;
/// Most steps per subroutine T (or L for meta) a model may declare.
pub const MAX_SUBROUTINE_LENGTH: usize = 100_000;
/// Pixel normalisation bounds: `(pixel/255 - mean) / std` must stay a sensible f32.
const MEAN_RANGE: std::ops::RangeInclusive<f32> = -10.0..=10.0;
const STD_RANGE: std::ops::RangeInclusive<f32> = 1e-3..=100.0;

/// Which net a file is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// ψ(o_t, o_t+1) → action logits.
    Inverse,
    /// α(o) → subroutine logits.
    Affordance,
    /// π(o, z, a_prev, h) → (action logits, h_next).
    Subroutine,
    /// μ(o, goal) → subroutine logits: the meta-controller of a goal task (paper §5.2).
    Meta,
}

/// The goal task a meta-controller was trained for (`vmsr.task`). It decides what the goal
/// input means: PointGoal's (distance, angle) to the goal, or AreaGoal's zeros.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GoalTask {
    PointGoal,
    AreaGoal,
}

impl GoalTask {
    /// Default step budget: about three times the longest shortest path, so a sensible policy
    /// has room for detours, and a random one rarely gets lucky.
    pub fn default_budget(self) -> u32 {
        match self {
            GoalTask::PointGoal => 50,
            GoalTask::AreaGoal => 100,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            GoalTask::PointGoal => "pointgoal",
            GoalTask::AreaGoal => "areagoal",
        }
    }

    fn from_name(s: &str) -> Option<GoalTask> {
        match s {
            "pointgoal" => Some(GoalTask::PointGoal),
            "areagoal" => Some(GoalTask::AreaGoal),
            _ => None,
        }
    }
}

impl std::fmt::Display for GoalTask {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One dimension of a contract tensor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dim {
    /// The batch dimension: dynamic in the file, fixed at load.
    Batch,
    /// A fixed size.
    Fixed(usize),
}

/// A tensor the contract requires: its name and shape.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TensorSpec {
    pub name: &'static str,
    pub shape: Vec<Dim>,
}

impl TensorSpec {
    /// Number of f32 values for a given batch size.
    pub fn len(&self, batch: usize) -> usize {
        self.concrete(batch).iter().product()
    }

    /// The shape with the batch dimension set.
    pub fn concrete(&self, batch: usize) -> Vec<usize> {
        self.shape
            .iter()
            .map(|d| match d {
                Dim::Batch => batch,
                Dim::Fixed(n) => *n,
            })
            .collect()
    }
}

/// Renders a shape as `[N,3,60,80]` for messages.
pub fn shape_text(shape: &[Dim]) -> String {
    let parts: Vec<String> = shape
        .iter()
        .map(|d| match d {
            Dim::Batch => "N".to_string(),
            Dim::Fixed(n) => n.to_string(),
        })
        .collect();
    format!("[{}]", parts.join(","))
}

impl Role {
    pub fn name(self) -> &'static str {
        match self {
            Role::Inverse => "inverse",
            Role::Affordance => "affordance",
            Role::Subroutine => "subroutine",
            Role::Meta => "meta",
        }
    }

    fn from_name(s: &str) -> Option<Role> {
        match s {
            "inverse" => Some(Role::Inverse),
            "affordance" => Some(Role::Affordance),
            "subroutine" => Some(Role::Subroutine),
            "meta" => Some(Role::Meta),
            _ => None,
        }
    }
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Image size and pixel normalisation a model expects: `(pixel/255 - mean[c]) / std[c]`, NCHW.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InputSpec {
    pub height: usize,
    pub width: usize,
    pub mean: [f32; 3],
    pub std: [f32; 3],
}

impl std::fmt::Display for InputSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let [m0, m1, m2] = self.mean;
        let [s0, s1, s2] = self.std;
        write!(
            f,
            "{}x{} pixels, mean {m0},{m1},{m2}, std {s0},{s1},{s2}",
            self.width, self.height
        )
    }
}

/// Everything a model file declares about itself.
#[derive(Clone, Debug, PartialEq)]
pub struct Contract {
    pub role: Role,
    pub input: InputSpec,
    /// K: number of subroutines (affordance, subroutine, meta).
    pub num_subroutines: Option<usize>,
    /// Hd: recurrent state width (subroutine).
    pub hidden_size: Option<usize>,
    /// T: steps per subroutine (affordance, subroutine). For meta it is L, the steps each
    /// chosen subroutine runs before μ chooses again, which need not be π's T.
    pub subroutine_length: Option<usize>,
    /// The goal task a meta-controller was trained for (meta only).
    pub task: Option<GoalTask>,
    /// Free text: how the model was made.
    pub producer: Option<String>,
    /// How much training data the model's method used, as Table 1 counts it (optional):
    /// environment steps of interaction (random interaction for ψ, reinforcement learning
    /// for the learned baselines) and video frames.
    pub samples: TrainingSamples,
}

/// `vmsr.interaction_samples` and `vmsr.video_frames`: what the method that made a model saw.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct TrainingSamples {
    pub interaction: Option<u64>,
    pub video_frames: Option<u64>,
}

impl Contract {
    /// Reads and checks the metadata of a model loaded as `expected` role.
    pub fn from_metadata(
        path: &Path,
        expected: Role,
        props: &[(String, String)],
    ) -> Result<Contract, NetError> {
        let role_name = expected.name();
        let err = |key: &'static str, exp: String, found: String| NetError::Metadata {
            path: path.to_owned(),
            role: role_name,
            key,
            expected: exp,
            found,
        };
        let get = |key: &'static str| {
            props
                .iter()
                .find(|(k, _)| k == key)
                .map(|(_, v)| v.as_str())
        };
        let require = |key: &'static str, what: &str| {
            get(key).ok_or_else(|| err(key, what.to_string(), "no such key".to_string()))
        };

        // A key given twice has two meanings; neither is silently dropped.
        let mut seen = std::collections::HashSet::new();
        for (key, _) in props {
            if key.starts_with("vmsr.") && !seen.insert(key.as_str()) {
                return Err(NetError::Metadata {
                    path: path.to_owned(),
                    role: role_name,
                    key: "metadata_props",
                    expected: "each vmsr key once".into(),
                    found: format!("`{key}` twice"),
                });
            }
        }
        let role_text = require("vmsr.role", "inverse | affordance | subroutine | meta")?;
        match Role::from_name(role_text) {
            Some(r) if r == expected => {}
            _ => {
                return Err(err(
                    "vmsr.role",
                    format!("\"{role_name}\""),
                    format!("\"{role_text}\""),
                ))
            }
        }
        let version = require("vmsr.contract", "\"1\"")?;
        if version != CONTRACT_VERSION {
            return Err(err(
                "vmsr.contract",
                format!("\"{CONTRACT_VERSION}\""),
                format!("\"{version}\""),
            ));
        }
        // Bounded here, before any tensor is sized by it.
        let positive = |key: &'static str, max: usize| -> Result<usize, NetError> {
            let text = require(key, "a positive integer")?;
            let expected = || format!("an integer in 1..={max}");
            match text.trim().parse::<u64>() {
                Ok(n) if n > 0 && n <= max as u64 => Ok(n as usize),
                _ => Err(err(key, expected(), format!("\"{text}\""))),
            }
        };
        let triple = |key: &'static str,
                      range: std::ops::RangeInclusive<f32>|
         -> Result<[f32; 3], NetError> {
            let text = require(key, "three comma-separated floats")?;
            let bad = || {
                err(
                    key,
                    format!(
                        "three comma-separated floats in {}..={}",
                        range.start(),
                        range.end()
                    ),
                    format!("\"{text}\""),
                )
            };
            let mut out = [0f32; 3];
            let mut parts = text.split(',');
            for slot in out.iter_mut() {
                let v: f32 = parts
                    .next()
                    .and_then(|p| p.trim().parse().ok())
                    .ok_or_else(bad)?;
                if !range.contains(&v) {
                    return Err(bad());
                }
                *slot = v;
            }
            if parts.next().is_some() {
                return Err(bad());
            }
            Ok(out)
        };
        let input = InputSpec {
            height: positive("vmsr.image_height", MAX_IMAGE_SIDE)?,
            width: positive("vmsr.image_width", MAX_IMAGE_SIDE)?,
            mean: triple("vmsr.pixel_mean", MEAN_RANGE)?,
            std: triple("vmsr.pixel_std", STD_RANGE)?,
        };
        let actions = require("vmsr.actions", "\"stay,left,right,forward\"")?;
        let expected_actions = Action::NAMES.join(",");
        if actions
            .split(',')
            .map(str::trim)
            .ne(Action::NAMES.iter().copied())
        {
            return Err(err(
                "vmsr.actions",
                format!("\"{expected_actions}\""),
                format!("\"{actions}\""),
            ));
        }
        let (num_subroutines, hidden_size, subroutine_length) = match expected {
            Role::Inverse => (None, None, None),
            Role::Affordance => (
                Some(positive("vmsr.num_subroutines", MAX_SUBROUTINES)?),
                None,
                Some(positive("vmsr.subroutine_length", MAX_SUBROUTINE_LENGTH)?),
            ),
            Role::Subroutine => (
                Some(positive("vmsr.num_subroutines", MAX_SUBROUTINES)?),
                Some(positive("vmsr.hidden_size", MAX_HIDDEN_SIZE)?),
                Some(positive("vmsr.subroutine_length", MAX_SUBROUTINE_LENGTH)?),
            ),
            Role::Meta => (
                Some(positive("vmsr.num_subroutines", MAX_SUBROUTINES)?),
                None,
                Some(positive("vmsr.subroutine_length", MAX_SUBROUTINE_LENGTH)?),
            ),
        };
        let task = match expected {
            Role::Meta => {
                let text = require("vmsr.task", "\"pointgoal\" | \"areagoal\"")?;
                Some(GoalTask::from_name(text.trim()).ok_or_else(|| {
                    err(
                        "vmsr.task",
                        "\"pointgoal\" | \"areagoal\"".into(),
                        format!("\"{text}\""),
                    )
                })?)
            }
            _ => None,
        };
        let count = |key: &'static str| -> Result<Option<u64>, NetError> {
            get(key)
                .map(|text| {
                    text.trim().parse::<u64>().map_err(|_| {
                        err(key, "a non-negative integer".into(), format!("\"{text}\""))
                    })
                })
                .transpose()
        };
        Ok(Contract {
            role: expected,
            input,
            num_subroutines,
            hidden_size,
            subroutine_length,
            task,
            producer: get("vmsr.producer").map(str::to_string),
            samples: TrainingSamples {
                interaction: count("vmsr.interaction_samples")?,
                video_frames: count("vmsr.video_frames")?,
            },
        })
    }

    /// The input tensors this contract requires, in order.
    pub fn inputs(&self) -> Vec<TensorSpec> {
        let image = vec![
            Dim::Batch,
            Dim::Fixed(3),
            Dim::Fixed(self.input.height),
            Dim::Fixed(self.input.width),
        ];
        let k = self.num_subroutines.unwrap_or(0);
        let hd = self.hidden_size.unwrap_or(0);
        let spec = |name, shape| TensorSpec { name, shape };
        match self.role {
            Role::Inverse => vec![spec("obs_t", image.clone()), spec("obs_next", image)],
            Role::Affordance => vec![spec("obs", image)],
            Role::Meta => vec![
                spec("obs", image),
                spec("goal", vec![Dim::Batch, Dim::Fixed(2)]),
            ],
            Role::Subroutine => vec![
                spec("obs", image),
                spec("z", vec![Dim::Batch, Dim::Fixed(k)]),
                spec("prev_action", vec![Dim::Batch, Dim::Fixed(Action::COUNT)]),
                spec("h", vec![Dim::Batch, Dim::Fixed(hd)]),
            ],
        }
    }

    /// The output tensors this contract requires, in order.
    pub fn outputs(&self) -> Vec<TensorSpec> {
        let spec = |name, shape| TensorSpec { name, shape };
        let actions = vec![Dim::Batch, Dim::Fixed(Action::COUNT)];
        match self.role {
            Role::Inverse => vec![spec("action_logits", actions)],
            Role::Affordance | Role::Meta => vec![spec(
                "subroutine_logits",
                vec![Dim::Batch, Dim::Fixed(self.num_subroutines.unwrap_or(0))],
            )],
            Role::Subroutine => vec![
                spec("action_logits", actions),
                spec(
                    "h_next",
                    vec![Dim::Batch, Dim::Fixed(self.hidden_size.unwrap_or(0))],
                ),
            ],
        }
    }
}

impl std::fmt::Display for Contract {
    /// One line per field, as `vmsr check-models` prints it.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let i = &self.input;
        writeln!(f, "role: {} (contract {CONTRACT_VERSION})", self.role)?;
        writeln!(f, "image: {}x{} (w x h)", i.width, i.height)?;
        writeln!(f, "pixel mean {:?} std {:?}", i.mean, i.std)?;
        if let Some(k) = self.num_subroutines {
            writeln!(f, "subroutines K: {k}")?;
        }
        match (self.role, self.subroutine_length) {
            (Role::Meta, Some(l)) => writeln!(f, "steps per chosen subroutine L: {l}")?,
            (_, Some(t)) => writeln!(f, "subroutine length T: {t}")?,
            _ => {}
        }
        if let Some(task) = self.task {
            writeln!(f, "task: {task}")?;
        }
        if let Some(h) = self.hidden_size {
            writeln!(f, "hidden size: {h}")?;
        }
        for s in self.inputs() {
            writeln!(f, "input  {} {}", s.name, shape_text(&s.shape))?;
        }
        for s in self.outputs() {
            writeln!(f, "output {} {}", s.name, shape_text(&s.shape))?;
        }
        write!(
            f,
            "producer: {}",
            self.producer.as_deref().unwrap_or("(not given)")
        )
    }
}
