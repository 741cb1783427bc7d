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
use crate::action::Action;
use crate::agent::{sample, softmax};
use crate::config::Config;
use crate::control::preprocess::{PreprocessError, Preprocessor};
use crate::hal::{Base, Outcome};
use crate::nets::{self, Affordance, NetError, Subroutine};
use crate::pose::Pose;
use crate::sim::render::{CameraModel, RenderError, Renderer};
use crate::sim::{Building, SimRobot};
use image::RgbImage;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, PoisonError};

/// Starts per work unit (fixed, so results do not depend on the thread count).
pub const STARTS_PER_UNIT: usize = 5;

/// The five methods of Table 1, in the table's order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Method {
    Random,
    ForwardBias,
    AlwaysForward,
    SubroutinesUniform,
    SubroutinesOurs,
}

impl Method {
    pub const ALL: [Method; 5] = [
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
            Method::SubroutinesUniform => "subroutines (uniform z)",
            Method::SubroutinesOurs => "subroutines (ours)",
        }
    }

    /// A file-name form of the name (`subroutines-ours`).
    pub fn slug(self) -> String {
        self.name().replace(['(', ')'], "").replace(' ', "-")
    }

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
        "building `{building}` has {found} free cells where a robot of radius {radius_m} m fits, \
         fewer than the {requested} distinct start locations requested"
    )]
    TooFewStarts {
        building: String,
        requested: usize,
        found: usize,
        radius_m: f32,
    },
    #[error("model folder {0} does not exist")]
    NoModels(PathBuf),
    #[error(transparent)]
    Net(#[from] NetError),
    #[error("renderer: {0}")]
    Render(#[from] RenderError),
    #[error("preprocess: {0}")]
    Preprocess(#[from] PreprocessError),
    #[error("worker thread panicked")]
    Worker,
}

/// What to run.
#[derive(Clone, Debug)]
pub struct ProtocolSettings {
    pub starts: usize,
    pub rollouts: usize,
    pub steps: u32,
    pub seed: u64,
    /// Threads (at least 1).
    pub jobs: usize,
    pub models: PathBuf,
}

/// One rollout's outcome.
#[derive(Clone, Debug)]
pub struct RolloutResult {
    pub metrics: ExplorationMetrics,
    /// Start pose, then the pose after every step.
    pub poses: Vec<Pose>,
}

/// Every rollout of every method: `results[method][start][rollout]`, methods as in
/// [`Method::ALL`].
#[derive(Clone, Debug)]
pub struct ProtocolResults {
    pub starts: Vec<Pose>,
    pub results: Vec<Vec<Vec<RolloutResult>>>,
    /// K and T of the models that ran.
    pub num_subroutines: usize,
    pub subroutine_length: usize,
    pub producer: Option<String>,
}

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

/// `count` distinct start positions (cell centres where the robot's disc fits), heading 0.
pub fn choose_starts(
    building: &Building,
    radius_m: f32,
    count: usize,
    seed: u64,
) -> Result<Vec<Pose>, ExploreError> {
    let g = &building.grid;
    let fits: Vec<(f32, f32)> = building
        .free_cells()
        .into_iter()
        .map(|(i, j)| g.centre_of(i, j))
        .filter(|&(x, y)| building.disc_is_free(x, y, radius_m))
        .collect();
    if fits.len() < count {
        return Err(ExploreError::TooFewStarts {
            building: building.name.clone(),
            requested: count,
            found: fits.len(),
            radius_m,
        });
    }
    let mut rng = keyed_rng(seed, STREAM_STARTS, &[]);
    let picked = rand::seq::index::sample(&mut rng, fits.len(), count);
    Ok(picked
        .into_iter()
        .map(|k| Pose::new(fits[k].0, fits[k].1, 0.0))
        .collect())
}

/// The pose rollout `rollout` from start `start` begins at: the start with its own uniform
/// heading, the same for every method.
pub fn rollout_start(seed: u64, starts: &[Pose], start: usize, rollout: usize) -> Pose {
    let p = starts[start];
    let mut rng = keyed_rng(seed, STREAM_HEADING, &[start as u64, rollout as u64]);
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
    let m = Method::ALL.iter().position(|&x| x == method).unwrap_or(0) as u64;
    keyed_rng(seed, STREAM_POLICY, &[m, start as u64, rollout as u64])
}

/// Counts and track of one episode.
#[derive(Clone, Debug, Default)]
pub struct Track {
    pub forwards: u32,
    pub collisions: u32,
    pub poses: Vec<Pose>,
}

impl Track {
    fn record(&mut self, action: Action, outcome: Outcome, pose: Pose) {
        if action == Action::Forward {
            self.forwards += 1;
            if outcome.is_collision() {
                self.collisions += 1;
            }
        }
        self.poses.push(pose);
    }
}

/// Runs a baseline for `steps` steps on `robot`.
pub fn run_baseline(
    kind: BaselineKind,
    robot: &mut SimRobot,
    turn_rad: f32,
    steps: u32,
    rng: &mut ChaCha8Rng,
) -> Track {
    let mut policy = BaselinePolicy::new(kind, turn_rad);
    let mut track = Track {
        poses: vec![robot.current_pose()],
        ..Track::default()
    };
    let mut last = None;
    for _ in 0..steps {
        let action = policy.act(last, rng);
        let outcome = match robot.execute(action) {
            Ok(o) => o,
            Err(never) => match never {},
        };
        track.record(action, outcome, robot.current_pose());
        last = Some(outcome);
    }
    track
}

/// How each batch row picks z at a subroutine start.
#[derive(Clone, Copy, Debug)]
pub enum ZRule<'a> {
    /// Sample from α's softmax (ours).
    Affordance,
    /// Uniform over K (ablation).
    Uniform,
    /// Row `b` always runs `z[b]` (consistency study).
    Fixed(&'a [usize]),
}

/// α and π at one batch size, with the frame machinery to feed them.
pub struct BatchedAgent {
    affordance: Affordance,
    subroutine: Subroutine,
    preprocessor: Preprocessor,
    renderer: Renderer,
    frame: RgbImage,
    batch: usize,
    k: usize,
    t: usize,
    h: Vec<f32>,
    probs: Vec<f32>,
}

impl BatchedAgent {
    /// Loads α and π from `models` at batch `batch`, and a renderer of `building` through the
    /// config's camera.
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
        let subroutine = Subroutine::load(&sub, batch, crate::agent::MAX_HIDDEN)?;
        nets::check_agree(affordance.model(), subroutine.model())?;
        let renderer = Renderer::new(Arc::clone(building), CameraModel::from(&config.camera))?;
        let k = subroutine.num_subroutines().max(1);
        let hidden = subroutine.hidden_size();
        Ok(BatchedAgent {
            preprocessor: Preprocessor::new(subroutine.model().contract().input),
            t: subroutine.subroutine_length().max(1),
            affordance,
            subroutine,
            renderer,
            frame: RgbImage::new(config.camera.width, config.camera.height),
            batch,
            k,
            h: vec![0.0; batch * hidden],
            probs: vec![0.0; batch * k.max(Action::COUNT)],
        })
    }

    pub fn batch(&self) -> usize {
        self.batch
    }
    pub fn num_subroutines(&self) -> usize {
        self.k
    }
    pub fn subroutine_length(&self) -> usize {
        self.t
    }
    pub fn producer(&self) -> Option<String> {
        self.subroutine.model().contract().producer.clone()
    }

    /// Renders each pose and writes it into row `b` of α's input; returns α's softmax [N,K].
    /// Rows past `poses.len()` keep whatever they held.
    pub fn affordance_probs(&mut self, poses: &[Pose]) -> Result<Vec<f32>, ExploreError> {
        let plane = 3 * self.preprocessor.spec().width * self.preprocessor.spec().height;
        for (b, pose) in poses.iter().enumerate().take(self.batch) {
            self.renderer.render(pose, &mut self.frame);
            let dst = &mut self.affordance.obs_mut()?[b * plane..(b + 1) * plane];
            self.preprocessor.write(&self.frame, dst)?;
        }
        let logits = self.affordance.run()?;
        let mut probs = vec![0.0; logits.len()];
        for (l, p) in logits.chunks(self.k).zip(probs.chunks_mut(self.k)) {
            softmax(l, p);
        }
        Ok(probs)
    }

    /// Runs `robots.len()` (≤ batch) episodes of `steps` steps together, row `b` drawing from
    /// `rngs[b]`: z every T steps by `rule` (h reset to zeros), actions sampled from π.
    pub fn run(
        &mut self,
        robots: &mut [SimRobot],
        rngs: &mut [ChaCha8Rng],
        rule: ZRule<'_>,
        steps: u32,
    ) -> Result<Vec<Track>, ExploreError> {
        let rows = robots.len().min(self.batch).min(rngs.len());
        let spec = *self.preprocessor.spec();
        let plane = 3 * spec.width * spec.height;
        let k = self.k;
        let mut tracks: Vec<Track> = robots[..rows]
            .iter()
            .map(|r| Track {
                poses: {
                    let mut v = Vec::with_capacity(steps as usize + 1);
                    v.push(r.current_pose());
                    v
                },
                ..Track::default()
            })
            .collect();
        let mut z = vec![0usize; rows];
        let mut prev = vec![Action::Stay; rows];
        for step in 0..steps as usize {
            {
                let obs = self.subroutine.obs_mut()?;
                for (b, robot) in robots[..rows].iter().enumerate() {
                    self.renderer.render(&robot.current_pose(), &mut self.frame);
                    self.preprocessor
                        .write(&self.frame, &mut obs[b * plane..(b + 1) * plane])?;
                }
            }
            if step % self.t == 0 {
                self.h.fill(0.0);
                match rule {
                    ZRule::Affordance => {
                        let obs = self.subroutine.obs_mut()?.to_vec();
                        self.affordance.obs_mut()?.copy_from_slice(&obs);
                        let logits = self.affordance.run()?;
                        for b in 0..rows {
                            let p = &mut self.probs[..k];
                            softmax(&logits[b * k..(b + 1) * k], p);
                            z[b] = sample(p, rngs[b].random::<f32>());
                        }
                    }
                    ZRule::Uniform => {
                        for b in 0..rows {
                            z[b] = rngs[b].random_range(0..k);
                        }
                    }
                    ZRule::Fixed(fixed) => {
                        for (b, zb) in z.iter_mut().enumerate() {
                            *zb = fixed.get(b).copied().unwrap_or(0).min(k - 1);
                        }
                    }
                }
            }
            {
                let zs = self.subroutine.z_mut()?;
                zs.fill(0.0);
                for b in 0..rows {
                    zs[b * k + z[b]] = 1.0;
                }
            }
            {
                let pa = self.subroutine.prev_action_mut()?;
                pa.fill(0.0);
                for b in 0..rows {
                    pa[b * Action::COUNT + prev[b].index()] = 1.0;
                }
            }
            self.subroutine.h_mut()?.copy_from_slice(&self.h);
            let (logits, h_next) = self.subroutine.run()?;
            self.h.copy_from_slice(h_next);
            for b in 0..rows {
                let mut p = [0f32; Action::COUNT];
                softmax(&logits[b * Action::COUNT..(b + 1) * Action::COUNT], &mut p);
                let action =
                    Action::from_index(sample(&p, rngs[b].random::<f32>())).unwrap_or(Action::Stay);
                let outcome = match robots[b].execute(action) {
                    Ok(o) => o,
                    Err(never) => match never {},
                };
                tracks[b].record(action, outcome, robots[b].current_pose());
                prev[b] = action;
            }
        }
        Ok(tracks)
    }
}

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
    if !settings.models.is_dir() {
        return Err(ExploreError::NoModels(settings.models.clone()));
    }
    let starts = choose_starts(
        building,
        config.robot.radius_m,
        settings.starts,
        settings.seed,
    )?;
    let units = settings.starts.div_ceil(STARTS_PER_UNIT);
    let batch = STARTS_PER_UNIT.min(settings.starts) * settings.rollouts;
    let next = AtomicUsize::new(0);
    type UnitOut = Vec<Vec<Vec<RolloutResult>>>;
    let slots: Mutex<Vec<Option<UnitOut>>> = Mutex::new(vec![None; units]);
    let model_info: Mutex<Option<(usize, usize, Option<String>)>> = Mutex::new(None);
    let jobs = settings.jobs.clamp(1, units.max(1));
    let worker = || -> Result<(), ExploreError> {
        let mut agent = BatchedAgent::load(&settings.models, batch, building, config)?;
        *model_info.lock().unwrap_or_else(PoisonError::into_inner) = Some((
            agent.num_subroutines(),
            agent.subroutine_length(),
            agent.producer(),
        ));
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
                &mut agent,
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
    let mut results: Vec<Vec<Vec<RolloutResult>>> = vec![Vec::new(); Method::ALL.len()];
    for unit in slots.into_inner().unwrap_or_else(PoisonError::into_inner) {
        let unit = unit.ok_or(ExploreError::Worker)?;
        for (m, per_start) in unit.into_iter().enumerate() {
            results[m].extend(per_start);
        }
    }
    let (k, t, producer) = model_info
        .into_inner()
        .unwrap_or_else(PoisonError::into_inner)
        .unwrap_or((0, 0, None));
    Ok(ProtocolResults {
        starts,
        results,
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
    agent: &mut BatchedAgent,
    solver: &mut GeodesicSolver,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Vec<Vec<Vec<RolloutResult>>>, ExploreError> {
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
                    rollout_start(seed, starts, s, r),
                    robot_seed(seed, s, r),
                )
            })
            .collect()
    };
    let turn_rad = config.robot.turn_deg.to_radians();
    let mut tracks_per_method: Vec<Vec<Track>> = Vec::with_capacity(Method::ALL.len());
    for method in Method::ALL {
        let mut robots = make_robots();
        let mut rngs: Vec<ChaCha8Rng> = keys
            .iter()
            .map(|&(s, r)| policy_rng(seed, method, s, r))
            .collect();
        let tracks = match method.baseline() {
            Some(kind) => robots
                .iter_mut()
                .zip(rngs.iter_mut())
                .map(|(robot, rng)| run_baseline(kind, robot, turn_rad, settings.steps, rng))
                .collect(),
            None => {
                let rule = if method == Method::SubroutinesOurs {
                    ZRule::Affordance
                } else {
                    ZRule::Uniform
                };
                agent.run(&mut robots, &mut rngs, rule, settings.steps)?
            }
        };
        progress(keys.len() as u64);
        tracks_per_method.push(tracks);
    }
    let mut out: Vec<Vec<Vec<RolloutResult>>> = vec![Vec::new(); Method::ALL.len()];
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
                        t.collisions,
                    ),
                    poses: t.poses.clone(),
                })
                .collect();
            out[m].push(per_rollout);
        }
    }
    Ok(out)
}
