//! The exploration protocol of Table 1: `starts` start locations drawn without replacement
//! from the free cells where the robot fits, `rollouts` rollouts from each with a random
//! heading, `steps` steps, for every method; then the metrics of every rollout.
//!
//! Work is cut into units of [`STARTS_PER_UNIT`] starts (all methods, all their rollouts), run
//! on `jobs` threads, each with its own nets loaded at batch `STARTS_PER_UNIT x rollouts`, so
//! the subroutine rollouts of a unit step through α and π together. A unit's results depend only
//! on its seeds and its batch composition, never on the thread that ran it, so the same seed
//! gives the same numbers whatever `jobs` is. Every draw has its own ChaCha stream: the start
//! cells, each (start, rollout) heading, and each (method, start, rollout) policy.

use super::baselines::{BaselineKind, BaselinePolicy};
use super::metrics::{ExplorationMetrics, GeodesicSolver};
use crate::render::{RenderError, Renderer};
use crate::{Building, SimRobot};
use image::RgbImage;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use vmsr_runtime::action::Action;
use vmsr_runtime::config::{ActionMode, Config, PrevAction};
use vmsr_runtime::control::preprocess::{PreprocessError, Preprocessor};
use vmsr_runtime::control::EpisodeReport;
use vmsr_runtime::executor::{AgentError, Decision, Executor, ExploreChooser, ZRule, MAX_HIDDEN};
use vmsr_runtime::hal::{Base, Outcome};
use vmsr_runtime::nets::{self, Affordance, NetError, Subroutine, TrainingSamples};
use vmsr_runtime::pose::Pose;

/// Starts per work unit (fixed, so results do not depend on the thread count).
pub const STARTS_PER_UNIT: usize = 5;

/// The methods of Table 1, in the table's order: three hand-made baselines, two learned
/// from interaction alone (run only where their models are given), and the subroutines.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Method {
    Random,
    ForwardBias,
    AlwaysForward,
    /// Always-forward as the paper's code ran it: the rollouts of a start as one batch, each
    /// first turned its own way, rotating only when all of them are blocked at once
    /// ([`super::baselines`]). Not one of the three baselines ours is judged against.
    AlwaysForwardPaperCode,
    /// A flat policy trained on curiosity (Pathak et al. 2017): `curiosity/subroutine.onnx`.
    Curiosity,
    /// Skills trained on diversity (DIAYN, Eysenbach et al. 2018), z uniform every T steps:
    /// `diayn/subroutine.onnx`.
    Diayn,
    SubroutinesUniform,
    SubroutinesOurs,
}

impl Method {
    pub const ALL: [Method; 8] = [
        Method::Random,
        Method::ForwardBias,
        Method::AlwaysForward,
        Method::AlwaysForwardPaperCode,
        Method::Curiosity,
        Method::Diayn,
        Method::SubroutinesUniform,
        Method::SubroutinesOurs,
    ];

    /// The methods that need no learned baseline's model.
    pub const CORE: [Method; 5] = [
        Method::Random,
        Method::ForwardBias,
        Method::AlwaysForward,
        Method::SubroutinesUniform,
        Method::SubroutinesOurs,
    ];

    /// The name in the table and the JSON.
    pub fn name(self) -> &'static str {
        match self {
            Method::Random => "random",
            Method::ForwardBias => "forward-bias",
            Method::AlwaysForward => "always-forward",
            Method::AlwaysForwardPaperCode => "always-forward (paper code)",
            Method::Curiosity => "curiosity",
            Method::Diayn => "skills (DIAYN)",
            Method::SubroutinesUniform => "subroutines (uniform z)",
            Method::SubroutinesOurs => "subroutines (ours)",
        }
    }

    /// The short name `--methods` takes.
    pub fn flag(self) -> &'static str {
        match self {
            Method::Random => "random",
            Method::ForwardBias => "forward-bias",
            Method::AlwaysForward => "always-forward",
            Method::AlwaysForwardPaperCode => "always-forward-paper-code",
            Method::Curiosity => "curiosity",
            Method::Diayn => "diayn",
            Method::SubroutinesUniform => "uniform",
            Method::SubroutinesOurs => "ours",
        }
    }

    /// Parses a `--methods` name.
    pub fn parse(name: &str) -> Option<Method> {
        Method::ALL.into_iter().find(|m| m.flag() == name)
    }

    /// A file-name form of the name (`subroutines-ours`).
    pub fn slug(self) -> String {
        self.name().replace(['(', ')'], "").replace(' ', "-")
    }

    /// The model a learned baseline runs, under the baselines folder (`curiosity/` or
    /// `diayn/`); none for the other methods.
    pub fn baseline_model(self, baselines: &Path) -> Option<PathBuf> {
        let folder = match self {
            Method::Curiosity => "curiosity",
            Method::Diayn => "diayn",
            _ => return None,
        };
        let [_, _, sub] = nets::model_paths(&baselines.join(folder));
        Some(sub)
    }

    /// The key of the method's policy draws: fixed per method (not its place in a run's
    /// list), so adding a method changes no other method's numbers.
    fn stream_key(self) -> u64 {
        match self {
            Method::Random => 0,
            Method::ForwardBias => 1,
            Method::AlwaysForward => 2,
            Method::SubroutinesUniform => 3,
            Method::SubroutinesOurs => 4,
            Method::Curiosity => 5,
            Method::Diayn => 6,
            Method::AlwaysForwardPaperCode => 7,
        }
    }

    /// The hand-made policy that runs one rollout at a time; none for the others
    /// (always-forward (paper code) runs a start's rollouts together).
    fn baseline(self) -> Option<BaselineKind> {
        match self {
            Method::Random => Some(BaselineKind::Random),
            Method::ForwardBias => Some(BaselineKind::ForwardBias),
            Method::AlwaysForward => Some(BaselineKind::AlwaysForward),
            _ => None,
        }
    }
}

/// Why the protocol could not run.
#[derive(Debug, thiserror::Error)]
pub enum ExploreError {
    #[error("{field} must be at least 1, found 0")]
    Zero { field: &'static str },
    #[error(
        "building `{building}` has {found} {pool} where a robot of radius {radius_m} m fits, \
         fewer than the {requested} distinct start locations requested"
    )]
    TooFewStarts {
        building: String,
        pool: &'static str,
        requested: usize,
        found: usize,
        radius_m: f32,
    },
    #[error("model folder {0} does not exist")]
    NoModels(PathBuf),
    #[error("{method} needs its model {path}, which does not exist (pass --baselines FOLDER, holding curiosity/ and diayn/)")]
    NoBaseline { method: &'static str, path: PathBuf },
    #[error("no method to run")]
    NoMethods,
    #[error(transparent)]
    Net(#[from] NetError),
    #[error(transparent)]
    Agent(#[from] AgentError),
    #[error("renderer: {0}")]
    Render(#[from] RenderError),
    #[error("preprocess: {0}")]
    Preprocess(#[from] PreprocessError),
    #[error("worker thread panicked")]
    Worker,
}

/// How Table 1 is run and scored.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Protocol {
    /// As the paper's published numbers were made by its code: starts in rooms, one heading
    /// per start shared by its rollouts, the horizon `floor(sqrt(traversable cells))`, ADT
    /// over the union of a start's rollouts, the max distance over them, collisions pooled.
    PaperCode,
    /// As the paper's text describes it: starts anywhere free, a heading per rollout, 408
    /// steps, every figure the mean over a start's rollouts.
    PaperText,
}

impl Protocol {
    pub fn name(self) -> &'static str {
        match self {
            Protocol::PaperCode => "paper-code",
            Protocol::PaperText => "paper-text",
        }
    }
}

/// Steps of a rollout in the paper's text (its code's horizon for its own test floor).
pub const PAPER_TEXT_STEPS: u32 = 408;

/// Side of the cells the horizon counts, metres: the paper's 5 cm, whatever the map file's.
pub const HORIZON_CELL_M: f32 = 0.05;

/// The paper code's horizon for `building`: `floor(sqrt(n))`, `n` the 5 cm cells of the
/// largest connected free space where a robot of `radius_m` fits (the free space eroded by
/// the radius), so the horizon follows the floor, not the file's resolution.
pub fn paper_horizon(building: &Building, radius_m: f32) -> Horizon {
    let g = &building.grid;
    // The free space eroded by the radius, then its largest component.
    let mut eroded = g.clone();
    for j in 0..g.height() {
        for i in 0..g.width() {
            let (x, y) = g.centre_of(i as i64, j as i64);
            if !building.disc_is_free(x, y, radius_m) {
                eroded.set_free(i, j, false);
            }
        }
    }
    let largest = eroded.keep_largest_component();
    let scale = f64::from(g.cell_m() / HORIZON_CELL_M).powi(2);
    let cells = (largest as f64 * scale).round() as u64;
    Horizon {
        traversable_cells: cells,
        steps: (cells as f64).sqrt().floor() as u32,
    }
}

/// The horizon and what it was computed from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Horizon {
    /// 5 cm cells of the eroded largest free component.
    pub traversable_cells: u64,
    /// `floor(sqrt(traversable_cells))`.
    pub steps: u32,
}

/// Where the starts were drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum StartPool {
    /// Free cells of rooms (the paper's code).
    Rooms,
    /// Any free cell (the paper's text).
    AnyFree,
    /// Any free cell, because the building has no room cell a robot fits in.
    AnyFreeNoRooms,
}

/// What to run.
#[derive(Clone, Debug)]
pub struct ProtocolSettings {
    pub protocol: Protocol,
    pub starts: usize,
    pub rollouts: usize,
    pub steps: u32,
    pub seed: u64,
    /// Threads (at least 1).
    pub jobs: usize,
    pub models: PathBuf,
    /// The methods to run, in table order.
    pub methods: Vec<Method>,
    /// Where the learned baselines' models are (`curiosity/`, `diayn/`), if any runs.
    pub baselines: Option<PathBuf>,
    /// What π (and a learned baseline's policy) is shown as its previous action after a
    /// collision.
    pub prev_action: PrevAction,
}

impl ProtocolSettings {
    /// The model file a learned baseline runs.
    pub fn baseline_model(&self, method: Method) -> Option<PathBuf> {
        method.baseline_model(self.baselines.as_deref().unwrap_or(Path::new("")))
    }
}

/// One rollout's outcome.
#[derive(Clone, Debug)]
pub struct RolloutResult {
    pub metrics: ExplorationMetrics,
    /// Start pose, then the pose after every step.
    pub poses: Vec<Pose>,
}

/// Every rollout of every method: `results[method][start][rollout]`, methods as in
/// `methods`.
#[derive(Clone, Debug)]
pub struct ProtocolResults {
    pub protocol: Protocol,
    /// The methods that ran, in table order.
    pub methods: Vec<Method>,
    /// What each method's models were trained on (none for the hand-made baselines).
    pub samples: Vec<TrainingSamples>,
    pub start_pool: StartPool,
    pub starts: Vec<Pose>,
    pub results: Vec<Vec<Vec<RolloutResult>>>,
    /// Paper code: `union_adt_m[method][start]`, the ADT of the union of a start's rollouts
    /// (empty for the paper text).
    pub union_adt_m: Vec<Vec<f32>>,
    /// K and T of the models that ran.
    pub num_subroutines: usize,
    pub subroutine_length: usize,
    pub producer: Option<String>,
}

/// A unit's rollouts `[method][start][rollout]` and union ADTs `[method][start]`.
type UnitOut = (Vec<Vec<Vec<RolloutResult>>>, Vec<Vec<f32>>);

/// ChaCha streams, one per kind of draw.
const STREAM_STARTS: u64 = 11;
const STREAM_HEADING: u64 = 12;
const STREAM_POLICY: u64 = 13;
const STREAM_ROBOT: u64 = 14;

/// A generator for one draw of kind `stream`, keyed by `key` (start, rollout, method, ...).
pub fn keyed_rng(seed: u64, stream: u64, key: &[u64]) -> ChaCha8Rng {
    // FNV-1a over the key, so different keys give unrelated seeds.
    let mixed = key
        .iter()
        .flat_map(|k| k.to_le_bytes())
        .fold(0xcbf2_9ce4_8422_2325u64 ^ seed, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
        });
    let mut rng = ChaCha8Rng::seed_from_u64(mixed ^ seed.rotate_left(17));
    rng.set_stream(stream);
    rng
}

/// `count` distinct start positions (cell centres where the robot's disc fits), heading 0:
/// in rooms for the paper code ([`Building::room_regions`]; any free cell where there is no
/// room cell at all), anywhere free for the paper text.
pub fn choose_starts(
    building: &Building,
    radius_m: f32,
    count: usize,
    seed: u64,
    protocol: Protocol,
) -> Result<(Vec<Pose>, StartPool), ExploreError> {
    let g = &building.grid;
    let fits: Vec<(i64, i64)> = building
        .free_cells()
        .into_iter()
        .filter(|&(i, j)| {
            let (x, y) = g.centre_of(i, j);
            building.disc_is_free(x, y, radius_m)
        })
        .collect();
    let (cells, pool) = match protocol {
        Protocol::PaperText => (fits, StartPool::AnyFree),
        Protocol::PaperCode => {
            let rooms = building.room_regions();
            let in_rooms: Vec<(i64, i64)> = fits
                .iter()
                .copied()
                .filter(|&(i, j)| rooms.contains(&g.region_at(i, j)))
                .collect();
            if in_rooms.is_empty() {
                (fits, StartPool::AnyFreeNoRooms)
            } else {
                (in_rooms, StartPool::Rooms)
            }
        }
    };
    if cells.len() < count {
        return Err(ExploreError::TooFewStarts {
            building: building.name.clone(),
            pool: pool.describe(),
            requested: count,
            found: cells.len(),
            radius_m,
        });
    }
    let mut rng = keyed_rng(seed, STREAM_STARTS, &[]);
    let picked = rand::seq::index::sample(&mut rng, cells.len(), count);
    let starts = picked
        .into_iter()
        .map(|k| {
            let (x, y) = g.centre_of(cells[k].0, cells[k].1);
            Pose::new(x, y, 0.0)
        })
        .collect();
    Ok((starts, pool))
}

impl StartPool {
    fn describe(self) -> &'static str {
        match self {
            StartPool::Rooms => "room cells",
            StartPool::AnyFree | StartPool::AnyFreeNoRooms => "free cells",
        }
    }
}

/// The pose rollout `rollout` from start `start` begins at: the start with a uniform heading,
/// the same for every method; one per rollout (paper text) or one per start (paper code).
pub fn rollout_start(
    seed: u64,
    starts: &[Pose],
    start: usize,
    rollout: usize,
    protocol: Protocol,
) -> Pose {
    let p = starts[start];
    let mut rng = match protocol {
        Protocol::PaperText => keyed_rng(seed, STREAM_HEADING, &[start as u64, rollout as u64]),
        Protocol::PaperCode => keyed_rng(seed, STREAM_HEADING, &[start as u64]),
    };
    Pose::new(
        p.x,
        p.y,
        rng.random_range(-std::f32::consts::PI..std::f32::consts::PI),
    )
}

fn robot_seed(seed: u64, start: usize, rollout: usize) -> u64 {
    keyed_rng(seed, STREAM_ROBOT, &[start as u64, rollout as u64]).random()
}

fn policy_rng(seed: u64, method: Method, start: usize, rollout: usize) -> ChaCha8Rng {
    keyed_rng(
        seed,
        STREAM_POLICY,
        &[method.stream_key(), start as u64, rollout as u64],
    )
}

/// Runs a baseline for `steps` steps on `robot`.
pub fn run_baseline(
    kind: BaselineKind,
    robot: &mut SimRobot,
    turn_rad: f32,
    steps: u32,
    rng: &mut ChaCha8Rng,
) -> EpisodeReport {
    let mut policy = BaselinePolicy::new(kind, turn_rad);
    let mut track = EpisodeReport::starting_at(Some(robot.current_pose()), steps);
    let mut last = None;
    for _ in 0..steps {
        let action = policy.act(last, rng);
        last = Some(step(robot, action, &mut track));
    }
    track
}

/// One move of `robot`, recorded in `track`.
fn step(robot: &mut SimRobot, action: Action, track: &mut EpisodeReport) -> Outcome {
    let outcome = match robot.execute(action) {
        Ok(o) => o,
        Err(never) => match never {},
    };
    track.record(action, outcome, Some(robot.current_pose()));
    outcome
}

/// Runs always-forward on the rollouts of one start together, as the paper's code did: each
/// rollout first makes its opening turns ([`BaselinePolicy::paper_code`]), and a bump counts
/// for all of them, and only when every rollout's last move was blocked.
pub fn run_paper_code_always_forward(
    robots: &mut [SimRobot],
    rngs: &mut [ChaCha8Rng],
    turn_rad: f32,
    steps: u32,
) -> Vec<EpisodeReport> {
    let n = robots.len();
    let mut policies: Vec<BaselinePolicy> = (0..n)
        .map(|i| BaselinePolicy::paper_code(turn_rad, i, n))
        .collect();
    let mut tracks: Vec<EpisodeReport> = robots
        .iter()
        .map(|r| EpisodeReport::starting_at(Some(r.current_pose()), steps))
        .collect();
    let mut all_blocked = false;
    for _ in 0..steps {
        let mut blocked = true;
        for (((robot, policy), rng), track) in robots
            .iter_mut()
            .zip(&mut policies)
            .zip(rngs.iter_mut())
            .zip(&mut tracks)
        {
            let action = policy.act_after(all_blocked, rng);
            blocked &= step(robot, action, track).is_collision();
        }
        all_blocked = blocked;
    }
    tracks
}

/// α and π at one batch size (the runtime's executor), with the frame machinery to feed them.
pub struct BatchedAgent {
    executor: Executor<ExploreChooser>,
    preprocessor: Preprocessor,
    renderer: Renderer,
    frame: RgbImage,
}

impl BatchedAgent {
    /// Loads α and π from `models` at batch `batch`, and a renderer of `building` through the
    /// config's camera. Actions are sampled from π, as the paper's protocol does.
    pub fn load(
        models: &Path,
        batch: usize,
        building: &Arc<Building>,
        config: &Config,
    ) -> Result<BatchedAgent, ExploreError> {
        if !models.is_dir() {
            return Err(ExploreError::NoModels(models.to_owned()));
        }
        let [_, aff, sub] = nets::model_paths(models);
        let affordance = Affordance::load(&aff, batch)?;
        let subroutine = Subroutine::load(&sub, batch, MAX_HIDDEN)?;
        let chooser = ExploreChooser::new(affordance, ZRule::Affordance)?;
        Self::with_chooser(subroutine, chooser, building, config)
    }

    /// A learned baseline: π alone from `subroutine` at batch `batch`, z uniform every T
    /// steps (a policy with K = 1 and T beyond the horizon never resets its state).
    pub fn load_policy(
        subroutine: &Path,
        batch: usize,
        building: &Arc<Building>,
        config: &Config,
    ) -> Result<BatchedAgent, ExploreError> {
        let subroutine = Subroutine::load(subroutine, batch, MAX_HIDDEN)?;
        let chooser = ExploreChooser::uniform(subroutine.num_subroutines());
        Self::with_chooser(subroutine, chooser, building, config)
    }

    fn with_chooser(
        subroutine: Subroutine,
        chooser: ExploreChooser,
        building: &Arc<Building>,
        config: &Config,
    ) -> Result<BatchedAgent, ExploreError> {
        let renderer = Renderer::for_config(Arc::clone(building), config)?;
        let preprocessor = Preprocessor::new(subroutine.model().contract().input);
        Ok(BatchedAgent {
            executor: Executor::new(subroutine, chooser, ActionMode::Sample)?,
            preprocessor,
            renderer,
            frame: RgbImage::new(config.camera.width, config.camera.height),
        })
    }

    /// What the subroutine net was trained on (its metadata).
    pub fn samples(&self) -> TrainingSamples {
        self.executor.subroutine().model().contract().samples
    }

    /// What the subroutine method was trained on: π's counts, or α's where π has none.
    fn subroutine_samples(&self) -> TrainingSamples {
        let own = self.samples();
        let alpha = self
            .executor
            .chooser()
            .affordance()
            .map(|a| a.net().model().contract().samples)
            .unwrap_or_default();
        TrainingSamples {
            interaction: own.interaction.or(alpha.interaction),
            video_frames: own.video_frames.or(alpha.video_frames),
        }
    }

    pub fn batch(&self) -> usize {
        self.executor.batch()
    }
    pub fn num_subroutines(&self) -> usize {
        self.executor.num_subroutines()
    }
    pub fn subroutine_length(&self) -> usize {
        self.executor.period()
    }
    pub fn producer(&self) -> Option<String> {
        self.executor
            .subroutine()
            .model()
            .contract()
            .producer
            .clone()
    }

    /// Renders each pose into row `b` of the frames; rows past `poses.len()` keep whatever
    /// they held.
    fn render(&mut self, poses: impl Iterator<Item = Pose>) -> Result<(), ExploreError> {
        let spec = *self.preprocessor.spec();
        let plane = 3 * spec.width * spec.height;
        let frames = self.executor.frames_mut()?;
        for (b, pose) in poses.enumerate() {
            self.renderer.render(&pose, &mut self.frame);
            self.preprocessor
                .write(&self.frame, &mut frames[b * plane..(b + 1) * plane])?;
        }
        Ok(())
    }

    /// α's softmax [N,K] at each pose (at most the batch).
    pub fn affordance_probs(&mut self, poses: &[Pose]) -> Result<Vec<f32>, ExploreError> {
        let batch = self.batch();
        self.render(poses.iter().copied().take(batch))?;
        let (frames, chooser) = self.executor.frames_and_chooser()?;
        Ok(chooser.affordance_mut()?.softmax(frames)?.to_vec())
    }

    /// Runs `robots.len()` (≤ batch) episodes of `steps` steps together, row `b` drawing from
    /// `rngs[b]`: z every T steps by `rule` (h reset to zeros), actions sampled from π.
    pub fn run(
        &mut self,
        robots: &mut [SimRobot],
        rngs: &mut [ChaCha8Rng],
        rule: ZRule,
        steps: u32,
    ) -> Result<Vec<EpisodeReport>, ExploreError> {
        let rows = robots.len().min(self.batch()).min(rngs.len());
        let (robots, rngs) = (&mut robots[..rows], &mut rngs[..rows]);
        self.executor.chooser_mut().set_rule(rule)?;
        let mut tracks: Vec<EpisodeReport> = robots
            .iter()
            .map(|r| EpisodeReport::starting_at(Some(r.current_pose()), steps))
            .collect();
        let mut episodes = (0..rows)
            .map(|_| self.executor.new_episode())
            .collect::<Result<Vec<_>, _>>()?;
        let mut decisions = vec![Decision::NONE; rows];
        for _ in 0..steps {
            self.render(robots.iter().map(|r| r.current_pose()))?;
            self.executor.step(&mut episodes, rngs, &mut decisions)?;
            let rows = robots.iter_mut().zip(&mut tracks).zip(&decisions);
            for (((robot, track), d), episode) in rows.zip(episodes.iter_mut()) {
                let outcome = match robot.execute(d.action) {
                    Ok(o) => o,
                    Err(never) => match never {},
                };
                self.executor.observe(episode, outcome);
                track.record(d.action, outcome, Some(robot.current_pose()));
            }
        }
        Ok(tracks)
    }
}

/// The nets a worker runs: α + π for the subroutine methods, a policy per learned baseline.
struct Agents {
    subroutines: Option<BatchedAgent>,
    learned: Vec<(Method, BatchedAgent)>,
}

impl Agents {
    fn load(
        settings: &ProtocolSettings,
        batch: usize,
        building: &Arc<Building>,
        config: &Config,
    ) -> Result<Agents, ExploreError> {
        let wants = |m: Method| settings.methods.contains(&m);
        let subroutines = (wants(Method::SubroutinesOurs) || wants(Method::SubroutinesUniform))
            .then(|| BatchedAgent::load(&settings.models, batch, building, config))
            .transpose()?;
        let learned = settings
            .methods
            .iter()
            .filter_map(|&m| settings.baseline_model(m).map(|path| (m, path)))
            .map(|(m, path)| {
                Ok((
                    m,
                    BatchedAgent::load_policy(&path, batch, building, config)?,
                ))
            })
            .collect::<Result<Vec<_>, ExploreError>>()?;
        let mut agents = Agents {
            subroutines,
            learned,
        };
        for agent in agents
            .subroutines
            .iter_mut()
            .chain(agents.learned.iter_mut().map(|(_, a)| a))
        {
            agent.executor.set_prev_action(settings.prev_action);
        }
        Ok(agents)
    }

    /// The agent that runs `method`, and the z rule it runs with.
    fn for_method(&mut self, method: Method) -> Option<(&mut BatchedAgent, ZRule)> {
        match method {
            Method::SubroutinesOurs => self.subroutines.as_mut().map(|a| (a, ZRule::Affordance)),
            Method::SubroutinesUniform => self.subroutines.as_mut().map(|a| (a, ZRule::Uniform)),
            _ => self
                .learned
                .iter_mut()
                .find(|(m, _)| *m == method)
                .map(|(_, a)| (a, ZRule::Uniform)),
        }
    }

    /// (K, T, producer) of the subroutine models, and each method's training samples.
    fn describe(&self, methods: &[Method]) -> ModelInfo {
        let (k, t, producer) = self.subroutines.as_ref().map_or((0, 0, None), |a| {
            (a.num_subroutines(), a.subroutine_length(), a.producer())
        });
        let samples = methods
            .iter()
            .map(|&m| match m {
                Method::SubroutinesOurs | Method::SubroutinesUniform => self
                    .subroutines
                    .as_ref()
                    .map(|a| a.subroutine_samples())
                    .unwrap_or_default(),
                _ => self
                    .learned
                    .iter()
                    .find(|(x, _)| *x == m)
                    .map(|(_, a)| a.samples())
                    .unwrap_or(TrainingSamples {
                        interaction: Some(0),
                        video_frames: Some(0),
                    }),
            })
            .collect();
        (k, t, producer, samples)
    }
}

type ModelInfo = (usize, usize, Option<String>, Vec<TrainingSamples>);

/// Runs the whole protocol. `progress` is called with the number of rollouts just finished.
pub fn run_protocol(
    building: &Arc<Building>,
    config: &Config,
    settings: &ProtocolSettings,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<ProtocolResults, ExploreError> {
    for (field, v) in [
        ("--starts", settings.starts),
        ("--rollouts", settings.rollouts),
        ("--steps", settings.steps as usize),
    ] {
        if v == 0 {
            return Err(ExploreError::Zero { field });
        }
    }
    if settings.methods.is_empty() {
        return Err(ExploreError::NoMethods);
    }
    if !settings.models.is_dir() {
        return Err(ExploreError::NoModels(settings.models.clone()));
    }
    for &m in &settings.methods {
        if let Some(path) = settings.baseline_model(m).filter(|p| !p.is_file()) {
            return Err(ExploreError::NoBaseline {
                method: m.name(),
                path,
            });
        }
    }
    let (starts, start_pool) = choose_starts(
        building,
        config.robot.radius_m,
        settings.starts,
        settings.seed,
        settings.protocol,
    )?;
    let units = settings.starts.div_ceil(STARTS_PER_UNIT);
    let batch = STARTS_PER_UNIT.min(settings.starts) * settings.rollouts;
    let next = AtomicUsize::new(0);
    let slots: Mutex<Vec<Option<UnitOut>>> = Mutex::new(vec![None; units]);
    let model_info: Mutex<Option<ModelInfo>> = Mutex::new(None);
    let jobs = settings.jobs.clamp(1, units.max(1));
    let worker = || -> Result<(), ExploreError> {
        let mut agents = Agents::load(settings, batch, building, config)?;
        *model_info.lock().unwrap_or_else(PoisonError::into_inner) =
            Some(agents.describe(&settings.methods));
        let mut solver = GeodesicSolver::new(&building.grid);
        loop {
            let u = next.fetch_add(1, Ordering::SeqCst);
            if u >= units {
                return Ok(());
            }
            let out = run_unit(
                u,
                &starts,
                building,
                config,
                settings,
                &mut agents,
                &mut solver,
                progress,
            )?;
            slots.lock().unwrap_or_else(PoisonError::into_inner)[u] = Some(out);
        }
    };
    let outcomes: Vec<Result<(), ExploreError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..jobs).map(|_| scope.spawn(worker)).collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or(Err(ExploreError::Worker)))
            .collect()
    });
    for o in outcomes {
        o?;
    }
    let n = settings.methods.len();
    let mut results: Vec<Vec<Vec<RolloutResult>>> = vec![Vec::new(); n];
    let mut union_adt_m: Vec<Vec<f32>> = vec![Vec::new(); n];
    for unit in slots.into_inner().unwrap_or_else(PoisonError::into_inner) {
        let (unit, unions) = unit.ok_or(ExploreError::Worker)?;
        for (m, per_start) in unit.into_iter().enumerate() {
            results[m].extend(per_start);
        }
        for (m, per_start) in unions.into_iter().enumerate() {
            union_adt_m[m].extend(per_start);
        }
    }
    let (k, t, producer, samples) = model_info
        .into_inner()
        .unwrap_or_else(PoisonError::into_inner)
        .unwrap_or((0, 0, None, vec![TrainingSamples::default(); n]));
    Ok(ProtocolResults {
        protocol: settings.protocol,
        methods: settings.methods.clone(),
        samples,
        start_pool,
        starts,
        results,
        union_adt_m,
        num_subroutines: k,
        subroutine_length: t,
        producer,
    })
}

/// One unit: every method's rollouts from starts `u * STARTS_PER_UNIT ..`, scored.
#[allow(clippy::too_many_arguments)]
fn run_unit(
    u: usize,
    starts: &[Pose],
    building: &Arc<Building>,
    config: &Config,
    settings: &ProtocolSettings,
    agents: &mut Agents,
    solver: &mut GeodesicSolver,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<UnitOut, ExploreError> {
    let seed = settings.seed;
    let first = u * STARTS_PER_UNIT;
    let last = (first + STARTS_PER_UNIT).min(starts.len());
    let keys: Vec<(usize, usize)> = (first..last)
        .flat_map(|s| (0..settings.rollouts).map(move |r| (s, r)))
        .collect();
    let make_robots = || -> Vec<SimRobot> {
        keys.iter()
            .map(|&(s, r)| {
                SimRobot::new(
                    Arc::clone(building),
                    &config.robot,
                    rollout_start(seed, starts, s, r, settings.protocol),
                    robot_seed(seed, s, r),
                )
            })
            .collect()
    };
    let turn_rad = config.robot.turn_deg.to_radians();
    let n = settings.methods.len();
    let mut tracks_per_method: Vec<Vec<EpisodeReport>> = Vec::with_capacity(n);
    for &method in &settings.methods {
        let mut robots = make_robots();
        let mut rngs: Vec<ChaCha8Rng> = keys
            .iter()
            .map(|&(s, r)| policy_rng(seed, method, s, r))
            .collect();
        let tracks = match method.baseline() {
            // A start's rollouts run together (`keys` holds them start by start).
            None if method == Method::AlwaysForwardPaperCode => robots
                .chunks_mut(settings.rollouts)
                .zip(rngs.chunks_mut(settings.rollouts))
                .flat_map(|(robots, rngs)| {
                    run_paper_code_always_forward(robots, rngs, turn_rad, settings.steps)
                })
                .collect(),
            Some(kind) => robots
                .iter_mut()
                .zip(rngs.iter_mut())
                .map(|(robot, rng)| run_baseline(kind, robot, turn_rad, settings.steps, rng))
                .collect(),
            None => {
                let (agent, rule) = agents.for_method(method).ok_or(ExploreError::NoMethods)?;
                agent.run(&mut robots, &mut rngs, rule, settings.steps)?
            }
        };
        progress(keys.len() as u64);
        tracks_per_method.push(tracks);
    }
    let mut out: Vec<Vec<Vec<RolloutResult>>> = vec![Vec::new(); n];
    let mut unions: Vec<Vec<f32>> = vec![Vec::new(); n];
    for (s, start) in starts.iter().enumerate().take(last).skip(first) {
        let field = solver.start_field(start);
        for (m, tracks) in tracks_per_method.iter().enumerate() {
            let per_rollout = keys
                .iter()
                .zip(tracks)
                .filter(|((ks, _), _)| *ks == s)
                .map(|(_, t)| RolloutResult {
                    metrics: solver.metrics(
                        &field,
                        &t.poses,
                        settings.steps,
                        t.forwards,
                        t.forward_collisions,
                        t.repeat_forward_collisions,
                    ),
                    poses: t.poses.clone(),
                })
                .collect::<Vec<RolloutResult>>();
            if settings.protocol == Protocol::PaperCode {
                // The union of the rollouts' visited cells: one track through all of them.
                let union: Vec<Pose> = per_rollout
                    .iter()
                    .flat_map(|r| r.poses.iter().copied())
                    .collect();
                unions[m].push(solver.average_distance_to_trajectory(&union));
            }
            out[m].push(per_rollout);
        }
    }
    Ok((out, unions))
}
