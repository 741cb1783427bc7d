//! `vmsr record interact --config FILE --steps N --out DIR`: random interaction on the
//! configured base (a Create 2, the real driver on the emulator, or the simulator), written in
//! the format `vmsr dataset interact` writes, so that ψ learns from the robot's own moves and
//! camera. In the robot build.
//!
//! Each step draws a move uniformly (left, right, forward; a turn after a bump, unless
//! `--uniform-after-bump`), executes it under the driver's
//! safety rules, and takes the next frame only after the move has ended (the control loop's
//! rule: a frame captured before that is skipped and waited past), so the pair (o_t, o_t+1)
//! shows the whole move. Odometry gives the poses.
//!
//! Episodes of `--episode-steps` moves, one shard each, written whole: the arrays under
//! temporary names, synced and renamed, then `manifest.json` rewritten to list the shard. A
//! recording cut short (Ctrl-C, SIGTERM, the stop button, a low battery, a power loss) keeps
//! every finished episode and loses the one under way; the same command goes on where it
//! stopped, until `--steps` moves are recorded (rounded up to whole episodes). Sessions are
//! also how a recording covers a floor: a random walk from one place sees a few rooms, so
//! raise `--steps` and run again from another room (a resumed session on the emulator or in
//! the simulator starts at a new free pose).
//!
//! Bumps: where the simulator's robot stays put, a Create 2 that bumps stops and backs off
//! about 5 cm, so the pair shows a short move backwards under a "forward" label. Such a step
//! is `collided = 1` like any collision, and the manifest's `drop_collided: true` tells
//! training to leave those pairs out (`tools/vmsr_train/train_inverse.py`); simulated
//! datasets keep theirs.

use super::backend::{self, Job};
use super::exit::{self, Ended};
use super::progress::Printer;
use anyhow::{bail, Context};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};
use std::time::Instant;
use vmsr_runtime::config::Config;
use vmsr_runtime::control::{Acted, ControlLoop, LoopError, NOMINAL_TICK_S};
use vmsr_runtime::hal::{Base, Camera, ErrorType};
use vmsr_runtime::shards::{
    self, shard_name, DatasetKind, FormatError, ImageSize, Manifest, NpyOut, ShardEntry, MANIFEST,
};
use vmsr_runtime::Action;

/// The seed of a simulated robot's start pose (simulator, emulator) for a session that finds
/// `done` episodes recorded: a resumed recording starts at a new free pose, as a person
/// carries a real robot to another room between sessions, so that a recording made in several
/// sessions sees more of the floor than one random walk does. A first session starts where
/// it always did.
fn session_seed(seed: u64, done: usize) -> u64 {
    seed.wrapping_add((done as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

/// `--draw-moves`: an episode's step (m) and turn (degrees) are drawn from these.
const STEPS_M: [f32; 4] = [0.2, 0.4, 0.6, 0.8];
const TURNS_DEG: [f32; 4] = [18.0, 24.0, 30.0, 36.0];

/// How big a recording's moves are.
#[derive(Clone, Copy)]
enum MoveSizes {
    /// The config's [step m, turn °], every episode.
    Config([f32; 2]),
    /// Drawn per episode from [`STEPS_M`] and [`TURNS_DEG`].
    Drawn,
}

/// What the move after a bump is drawn from (unless `--uniform-after-bump`).
const TURNS: [Action; 2] = [Action::Left, Action::Right];
/// The manifest's `split` of a recorded dataset.
const SPLIT: &str = "recorded";
/// Keeps a second recorder out of a folder one is writing (holds its process id).
const LOCK: &str = ".record.lock";

#[derive(clap::Subcommand)]
pub enum Command {
    /// Random interaction on the configured base, as an interaction dataset for ψ.
    Interact(InteractArgs),
}

#[derive(clap::Args)]
#[command(after_help = exit::after_help())]
pub struct InteractArgs {
    /// Config file: backend, robot, camera source, [create2] port.
    #[arg(long, default_value = "firmware_config/create2.toml")]
    pub config: PathBuf,
    /// Moves to record in all (a resumed recording counts what it has).
    #[arg(long, value_parser = super::arg::count::<usize>(shards::MAX_EPISODES as u64))]
    pub steps: usize,
    /// The dataset folder (made if missing; a recording there is resumed).
    #[arg(long)]
    pub out: PathBuf,
    /// Moves per episode (one shard each: what a stop can lose).
    #[arg(long, default_value_t = 30, value_parser = super::arg::count::<usize>(1000))]
    pub episode_steps: usize,
    /// Seed of the random moves (episode e draws from stream e).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Draw every move uniformly, a bump or not. By default the move after a bump is a turn
    /// (left or right, uniformly): a robot that backs off 5 cm still faces what it hit, and
    /// driving at it again teaches ψ nothing (uniform moves bumped on 2 of 3 forward moves).
    #[arg(long)]
    pub uniform_after_bump: bool,
    /// Each episode moves by a step and a turn of its own (drawn from its stream: a step of
    /// 0.2, 0.4, 0.6 or 0.8 m, a turn of 18, 24, 30 or 36°) instead of the config's: the videos
    /// ψ labels are walked by people with other strides and turns than the robot's. Each
    /// shard's `moves` array holds the episode's [step m, turn °].
    #[arg(long)]
    pub draw_moves: bool,
    /// Frame size kept, pixels (the models' input: 80x60); camera frames are resized to it.
    #[arg(long, default_value_t = 80, value_parser = super::arg::count::<u32>(shards::MAX_IMAGE_SIDE as u64))]
    pub width: u32,
    /// Frame height kept, pixels.
    #[arg(long, default_value_t = 60, value_parser = super::arg::count::<u32>(shards::MAX_IMAGE_SIDE as u64))]
    pub height: u32,
    /// Stop, cleanly, before a move that would start this many minutes after the first.
    #[arg(long, value_name = "MIN", value_parser = super::arg::minutes, allow_negative_numbers = true)]
    pub max_minutes: Option<f64>,
    /// No progress line on standard error.
    #[arg(long, short)]
    pub quiet: bool,
}

pub fn run(cmd: Command) -> anyhow::Result<()> {
    match cmd {
        Command::Interact(args) => interact(args),
    }
}

fn interact(args: InteractArgs) -> anyhow::Result<()> {
    let config = Config::load(&args.config)?;
    let label = backend::label(&config);
    let settings = serde_json::json!({
        "source": "recorded on the robot by `vmsr record interact`",
        "backend": label,
        "robot": {
            "step_m": config.robot.step_m,
            "turn_deg": config.robot.turn_deg,
            "camera_height_m": config.camera.height_m,
            "camera_pitch_deg": config.camera.pitch_deg,
            "hfov_deg": config.camera.hfov_deg,
        },
        "seed": args.seed,
        "actions": if args.uniform_after_bump {
            "uniform over left, right, forward; episode e draws from ChaCha8 stream e"
        } else {
            "uniform over left, right, forward, but uniform over left, right after a bump; \
             episode e draws from ChaCha8 stream e"
        },
        "turn_after_bump": !args.uniform_after_bump,
        "moves": if args.draw_moves {
            serde_json::json!({"step_m_choices": STEPS_M, "turn_deg_choices": TURNS_DEG})
        } else {
            serde_json::json!("the config's step and turn")
        },
        "frames": "each captured after the move before it ended; resized to the image size",
        "poses": "the driver's odometry, from the session's start pose (the origin on a \
                  robot, the simulated start in the simulator and the emulator)",
        "camera": "the config's camera height and pitch",
        "drop_collided": true,
        "collided": "a bump, cliff or wheel drop; a Create 2 backs off about 5 cm after a bump, \
                     so training drops these pairs",
    });
    let image = ImageSize {
        height: args.height,
        width: args.width,
    };
    let inputs = super::output::Inputs::new().config(&args.config, &config);
    let mut outputs = super::output::Outputs::new(inputs);
    outputs.file("--out", &args.out.join(MANIFEST))?;
    let _made = MadeFolder::create(&args.out)?;
    let _lock = Lock::take(&args.out)?;
    shards::remove_stale_partials(&args.out)?;
    let done = match shards::read_manifest(&args.out) {
        Ok(m) => resumable(&m, &args, &image, &settings)?,
        Err(_) if !args.out.join(MANIFEST).exists() => 0,
        Err(e) => return Err(e).context("the recording to resume"),
    };
    let target = args.steps.div_ceil(args.episode_steps);
    if done >= target {
        outln!(
            "{}: already holds {done} episodes of {} moves ({} moves, --steps {})",
            args.out.display(),
            args.episode_steps,
            done * args.episode_steps,
            args.steps
        )?;
        return Ok(());
    }
    if done > 0 {
        eprintln!(
            "resuming: {done} of {target} episodes are in {}",
            args.out.display()
        );
    }
    let mut recorder = Recorder {
        out: &args.out,
        episode_steps: args.episode_steps,
        image,
        camera: [config.camera.height_m, config.camera.pitch_deg],
        frame: (config.camera.width, config.camera.height),
        seed: args.seed,
        turn_after_bump: !args.uniform_after_bump,
        moves: if args.draw_moves {
            MoveSizes::Drawn
        } else {
            MoveSizes::Config([config.robot.step_m, config.robot.turn_deg])
        },
        done,
        target,
        settings,
        min_battery_percent: super::run::min_battery_percent(&config),
        max_minutes: args.max_minutes,
        quiet: args.quiet,
    };
    let started = Instant::now();
    let (recorded, _) = backend::run_on(
        &config,
        &args.config,
        args.seed,
        backend::random_start(&config, session_seed(args.seed, done)),
        vmsr_runtime::Pose::default(),
        &mut recorder,
    )?;
    let Recorded {
        episodes,
        collided,
        end,
    } = recorded;
    outln!(
        "{label}: recorded {} episodes ({} moves, {collided} collided) in {:.1} s; {} holds {} \
         of {target} episodes{}",
        episodes - done,
        (episodes - done) * args.episode_steps,
        started.elapsed().as_secs_f64(),
        args.out.display(),
        episodes,
        if episodes < target {
            "; the same command goes on where this stopped"
        } else {
            ""
        }
    )?;
    match end {
        None => Ok(()),
        Some(end) => Err(end.into()),
    }
}

/// The number of episodes an earlier recording in the folder holds, if it is one this command
/// may go on with: the same kind, image size, episode length, robot, camera and seed.
fn resumable(
    m: &Manifest,
    args: &InteractArgs,
    image: &ImageSize,
    settings: &serde_json::Value,
) -> anyhow::Result<usize> {
    let differs = |what: &str, found: String, wanted: String| {
        anyhow::anyhow!(
            "{}: a recording with {what} {found}, and this one wants {wanted}; choose another \
             --out (or the same settings to go on with it)",
            args.out.display()
        )
    };
    if m.kind != DatasetKind::Interact || m.split != SPLIT {
        bail!(
            "{}: holds a {} dataset of split `{}`, not a recording of interaction",
            args.out.display(),
            m.kind.name(),
            m.split
        );
    }
    if m.image != *image {
        return Err(differs(
            "frames of",
            format!("{}x{}", m.image.width, m.image.height),
            format!("{}x{}", image.width, image.height),
        ));
    }
    if m.steps != args.episode_steps {
        return Err(differs(
            "--episode-steps",
            m.steps.to_string(),
            args.episode_steps.to_string(),
        ));
    }
    for key in ["robot", "seed", "turn_after_bump", "moves"] {
        if m.settings.get(key) != settings.get(key) {
            let text = |v: Option<&serde_json::Value>| v.map_or("none".into(), |v| v.to_string());
            return Err(differs(
                key,
                text(m.settings.get(key)),
                text(settings.get(key)),
            ));
        }
    }
    let expected: Vec<String> = (0..m.shards.len()).map(shard_name).collect();
    let names: Vec<&str> = m.shards.iter().map(|s| s.name.as_str()).collect();
    if names != expected || m.shards.iter().any(|s| s.episodes != 1) {
        bail!(
            "{}: its shards are not one episode each, in order: not written by `vmsr record \
             interact`",
            args.out.display()
        );
    }
    Ok(m.shards.len())
}

/// The output folder, made if missing; one this run made is removed again on drop if nothing
/// was recorded into it (a config refused, a robot that did not answer), so a failed start
/// leaves nothing behind. Declared before the lock, so dropped after it.
struct MadeFolder(Option<PathBuf>);

impl MadeFolder {
    fn create(dir: &Path) -> anyhow::Result<MadeFolder> {
        let made = std::fs::symlink_metadata(dir).is_err();
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        Ok(MadeFolder(made.then(|| dir.to_owned())))
    }
}

impl Drop for MadeFolder {
    fn drop(&mut self) {
        if let Some(dir) = &self.0 {
            // Only an empty folder goes (remove_dir refuses any other).
            let _ = std::fs::remove_dir(dir);
        }
    }
}

/// `.record.lock` in the folder, made with `O_EXCL` and holding this process's id; one left
/// by a process that is gone is taken over. Removed on drop.
struct Lock(PathBuf);

impl Lock {
    fn take(dir: &Path) -> anyhow::Result<Lock> {
        use std::io::Write;
        let path = dir.join(LOCK);
        for _ in 0..2 {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut f) => {
                    f.write_all(std::process::id().to_string().as_bytes())
                        .with_context(|| format!("cannot write {}", path.display()))?;
                    return Ok(Lock(path));
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let holder = std::fs::read_to_string(&path)
                        .ok()
                        .and_then(|t| t.trim().parse::<u32>().ok());
                    match holder {
                        Some(pid) if shards::process_running(pid) => bail!(
                            "{}: another recorder (process {pid}) is writing this folder",
                            dir.display()
                        ),
                        _ => {
                            let _ = std::fs::remove_file(&path);
                        }
                    }
                }
                Err(e) => {
                    return Err(e).with_context(|| format!("cannot create {}", path.display()))
                }
            }
        }
        bail!("{}: cannot take {LOCK}", dir.display())
    }
}

impl Drop for Lock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// The recording job: episodes `done..target` on whatever camera and base the config names.
struct Recorder<'a> {
    out: &'a Path,
    episode_steps: usize,
    image: ImageSize,
    camera: [f32; 2],
    /// The camera's frame size.
    frame: (u32, u32),
    seed: u64,
    /// After a bump, draw a turn.
    turn_after_bump: bool,
    moves: MoveSizes,
    done: usize,
    target: usize,
    settings: serde_json::Value,
    min_battery_percent: f64,
    max_minutes: Option<f64>,
    quiet: bool,
}

/// What a recording session did, whatever ended it.
struct Recorded {
    /// Episodes in the folder now.
    episodes: usize,
    /// Collided steps this session.
    collided: usize,
    end: Option<Ended>,
}

/// One episode in memory until it is written.
struct Episode {
    /// The episode's [step m, turn °].
    moves: [f32; 2],
    frames: Vec<u8>,
    poses: Vec<f32>,
    actions: Vec<u8>,
    collided: Vec<u8>,
}

impl Episode {
    fn push_frame(
        &mut self,
        frame: &image::RgbImage,
        size: &ImageSize,
        pose: Option<vmsr_runtime::Pose>,
    ) {
        if frame.dimensions() == (size.width, size.height) {
            self.frames.extend_from_slice(frame.as_raw());
        } else {
            let resized = image::imageops::resize(
                frame,
                size.width,
                size.height,
                image::imageops::FilterType::Triangle,
            );
            self.frames.extend_from_slice(resized.as_raw());
        }
        let p = pose.map_or([f32::NAN; 3], |p| [p.x, p.y, p.heading]);
        self.poses.extend_from_slice(&p);
    }
}

impl Recorder<'_> {
    /// Writes episode `k` as shard `k` (arrays renamed into place), then the manifest that
    /// lists shards `0..=k`.
    fn write(&self, k: usize, e: &Episode) -> Result<(), FormatError> {
        let name = shard_name(k);
        let (l, h, w) = (
            self.episode_steps as u64,
            u64::from(self.image.height),
            u64::from(self.image.width),
        );
        let file = |suffix: &str| format!("{name}-{suffix}.npy");
        let mut frames = NpyOut::create_bytes(self.out, file("frames"), vec![1, l + 1, h, w, 3])?;
        let mut poses = NpyOut::<f32>::create(self.out, file("poses"), vec![1, l + 1, 3])?;
        let mut camera = NpyOut::<f32>::create(self.out, file("camera"), vec![1, 2])?;
        let mut moves = NpyOut::<f32>::create(self.out, file("moves"), vec![1, 2])?;
        let mut actions = NpyOut::<u8>::create(self.out, file("actions"), vec![1, l])?;
        let mut collided = NpyOut::<u8>::create(self.out, file("collided"), vec![1, l])?;
        frames.extend_bytes(&e.frames)?;
        poses.extend(e.poses.iter().copied())?;
        camera.extend(self.camera)?;
        moves.extend(e.moves)?;
        actions.extend(e.actions.iter().copied())?;
        collided.extend(e.collided.iter().copied())?;
        frames.finish()?;
        poses.finish()?;
        camera.finish()?;
        moves.finish()?;
        actions.finish()?;
        collided.finish()?;
        poses.commit(self.out)?;
        camera.commit(self.out)?;
        moves.commit(self.out)?;
        actions.commit(self.out)?;
        collided.commit(self.out)?;
        frames.commit(self.out)?;
        let manifest = Manifest {
            format: "vmsr-dataset".into(),
            version: 1,
            kind: DatasetKind::Interact,
            split: SPLIT.into(),
            buildings: vec![self.settings["backend"].as_str().unwrap_or("robot").into()],
            seed: self.seed,
            image: self.image.clone(),
            steps: self.episode_steps,
            episodes: k + 1,
            shards: (0..=k)
                .map(|j| ShardEntry {
                    name: shard_name(j),
                    episodes: 1,
                    seed: self.seed,
                })
                .collect(),
            settings: self.settings.clone(),
            software: format!("vmsr {}", env!("CARGO_PKG_VERSION")),
        };
        shards::write_json_atomically(&self.out.join(MANIFEST), &manifest)
    }
}

impl Job for Recorder<'_> {
    type Output = Recorded;

    fn run<C: Camera, B: Base>(
        &mut self,
        camera: C,
        base: B,
        robot: bool,
    ) -> anyhow::Result<Recorded> {
        let mut control = ControlLoop::without_nets(camera, base, self.frame, NOMINAL_TICK_S)
            .with_low_battery_stop(self.min_battery_percent);
        if let Some(minutes) = self.max_minutes {
            control = control.with_time_cap(super::arg::cap(minutes));
        }
        let mut tally = Tally {
            episodes: self.done,
            collided: 0,
        };
        let ran = self.record(&mut control, &mut tally);
        let _ = control.stop();
        let end = ran?.err().map(|e| {
            let left = format!(
                "{}; the {} finished episodes are kept in {} (the same command goes on)",
                backend::how_left(robot),
                tally.episodes,
                self.out.display()
            );
            super::run::ended(&e, &left)
        });
        Ok(Recorded {
            episodes: tally.episodes,
            collided: tally.collided,
            end,
        })
    }
}

/// Why the control loop ended a recording (a stop, the battery, a device).
type Stop<C, B> = LoopError<<C as ErrorType>::Error, <B as ErrorType>::Error>;

/// What a session has done so far.
struct Tally {
    /// Episodes in the folder.
    episodes: usize,
    /// Collided moves this session.
    collided: usize,
}

impl Recorder<'_> {
    /// Records episodes `done..target` into the folder, counting into `tally`: `Ok(Err(e))`
    /// where the loop ended the recording (a stop, the battery, a device), `Ok(Ok(()))` when
    /// done or the time cap was reached, `Err` where an episode could not be written.
    fn record<C: Camera, B: Base>(
        &self,
        control: &mut ControlLoop<C, B>,
        tally: &mut Tally,
    ) -> anyhow::Result<Result<(), Stop<C, B>>> {
        let mut printer = (!self.quiet).then(Printer::new);
        if let Err(e) = control.look() {
            return Ok(Err(e));
        }
        let started = Instant::now();
        let l = self.episode_steps;
        for k in self.done..self.target {
            let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
            rng.set_stream(k as u64);
            let moves = match self.moves {
                MoveSizes::Config(sizes) => sizes,
                MoveSizes::Drawn => {
                    let sizes = [
                        STEPS_M[rng.random_range(0..STEPS_M.len())],
                        TURNS_DEG[rng.random_range(0..TURNS_DEG.len())],
                    ];
                    if !control.base_mut().set_move_sizes(sizes[0], sizes[1]) {
                        bail!("--draw-moves: this base's moves are fixed (the config's step and turn)");
                    }
                    sizes
                }
            };
            let mut e = Episode {
                moves,
                frames: Vec::with_capacity(
                    (l + 1) * 3 * self.image.width as usize * self.image.height as usize,
                ),
                poses: Vec::with_capacity(3 * (l + 1)),
                actions: Vec::with_capacity(l),
                collided: Vec::with_capacity(l),
            };
            e.push_frame(control.frame(), &self.image, control.base().pose());
            let mut bumped = false;
            for t in 0..l {
                match control.may_step(started) {
                    // The time cap: a clean end; the episode under way is not kept.
                    Ok(false) => return Ok(Ok(())),
                    Ok(true) => {}
                    Err(e) => return Ok(Err(e)),
                }
                let choices: &[Action] = if bumped && self.turn_after_bump {
                    &TURNS
                } else {
                    &Action::MOVES
                };
                let action = choices[rng.random_range(0..choices.len())];
                let Acted { outcome, pose } = match control.act(action) {
                    Ok(acted) => acted,
                    Err(e) => return Ok(Err(e)),
                };
                bumped = outcome.is_collision();
                e.actions.push(action.index() as u8);
                e.collided.push(u8::from(bumped));
                tally.collided += usize::from(bumped);
                e.push_frame(control.frame(), &self.image, pose);
                if let Some(p) = printer.as_mut() {
                    let battery = control
                        .telemetry()
                        .and_then(|t| t.battery)
                        .and_then(|b| b.percent)
                        .map_or(String::new(), |p| format!(", battery {p:.0} %"));
                    p.show(&format!(
                        "recording: episode {}/{}, move {}/{l}: {action} -> {}{battery}, {} \
                         collided",
                        k + 1,
                        self.target,
                        t + 1,
                        super::progress::outcome_name(outcome),
                        tally.collided
                    ));
                }
            }
            self.write(k, &e).context("writing the recording")?;
            tally.episodes = k + 1;
        }
        Ok(Ok(()))
    }
}
