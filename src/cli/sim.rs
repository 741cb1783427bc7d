//! `vmsr sim view` (what the robot sees, and the floor plan, as PNGs, in a named building or a
//! ROS map), `vmsr sim list`, `vmsr sim export-map` and `vmsr sim video` (an expert walk filmed
//! as a video file, with its true moves).

use anyhow::{bail, Context};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;
use std::sync::Arc;
use vmsr_runtime::config::Config;
use vmsr_runtime::pose::Pose;
use vmsr_runtime::Action;
use vmsr_sim::dataset::ROBOT_RADIUS_M;
use vmsr_sim::expert::{ExpertPlanner, ExpertSettings, ExpertStep};
use vmsr_sim::render::{CameraModel, Renderer};
use vmsr_sim::robot::random_free_pose;
use vmsr_sim::{splits, topdown, RegionKind};

#[derive(clap::Subcommand)]
pub enum Command {
    /// Write a first-person frame and the top-down map of a building as PNGs.
    View(ViewArgs),
    /// List the splits and their buildings.
    List,
    /// Write a named building as a ROS map_server map (YAML + PGM), for `--map`, nav2 or Stage.
    ExportMap(ExportArgs),
    /// Film an expert walk as a video file (continuous motion between its moves), with its
    /// true moves beside it: a stand-in for a person's phone video, to check `vmsr label`.
    Video(VideoArgs),
}

#[derive(clap::Args)]
pub struct VideoArgs {
    /// A named building (see `vmsr sim list`).
    #[arg(long, default_value = "val")]
    pub building: String,
    /// Seed of the walk (start, goals, the walker's step and turn).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Moves the walker makes.
    #[arg(long, default_value_t = 60, value_parser = super::arg::count::<usize>(100_000))]
    pub moves: usize,
    /// The video file (mp4, mov, mkv: H.264; webm: VP9).
    #[arg(long)]
    pub out: PathBuf,
    /// Where the walker's true moves go: u8 [moves] .npy of action indices as in the nets'
    /// logits (left 1, right 2, forward 3); default: --out's name with `-moves.npy`.
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// Frames a second.
    #[arg(long, default_value_t = 30, value_parser = super::arg::count::<u32>(240))]
    pub fps: u32,
    /// Frames each move takes: a person covers a 0.3-0.9 m step or a 20-40° turn in about a
    /// third of a second, 10 frames at 30 fps (`vmsr label --every 10` then picks one frame
    /// per move).
    #[arg(long, default_value_t = 10, value_parser = super::arg::count::<u32>(1000))]
    pub frames_per_move: u32,
    /// Frame width and height, pixels (even).
    #[arg(long, default_value_t = 640, value_parser = super::arg::count::<u32>(super::arg::MAX_SIDE))]
    pub width: u32,
    #[arg(long, default_value_t = 360, value_parser = super::arg::count::<u32>(super::arg::MAX_SIDE))]
    pub height: u32,
    /// Horizontal field of view, degrees (a phone's main camera filming 16:9: about 70).
    #[arg(long, default_value_t = 70.0, value_parser = super::arg::hfov)]
    pub hfov: f32,
    /// Camera height above the floor, metres (a phone held at chest height).
    #[arg(long, default_value_t = 1.5, value_parser = super::arg::positive_metres)]
    pub camera_height: f32,
    /// Camera pitch, degrees (negative looks down).
    #[arg(long, default_value_t = -15.0, allow_hyphen_values = true, value_parser = super::arg::degrees)]
    pub pitch: f32,
}

#[derive(clap::Args)]
pub struct ExportArgs {
    /// A named building (see `vmsr sim list`).
    #[arg(long)]
    pub building: String,
    /// Output folder (created if missing): NAME.yaml and NAME.pgm.
    #[arg(long)]
    pub out: PathBuf,
}

/// What `sim view` writes into its folder.
const PICTURES: &[&str] = &[
    "first-person.png",
    "first-person-model-size.png",
    "first-person-quarter-turns.png",
    "topdown.png",
];

#[derive(clap::Args)]
pub struct ViewArgs {
    /// A named building (see `vmsr sim list`).
    #[arg(long, default_value = "test", conflicts_with = "map")]
    pub building: String,
    /// A ROS map_server YAML to view instead of a named building.
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Config whose camera (height, pitch, field of view) is used.
    #[arg(long, default_value = "firmware_config/sim.toml")]
    pub config: PathBuf,
    /// Seed of the random free pose (when --x/--y are not given).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Camera position, metres (with --y); default: a random free pose.
    #[arg(long, requires = "y", allow_hyphen_values = true, value_parser = super::arg::metres)]
    pub x: Option<f32>,
    #[arg(long, requires = "x", allow_hyphen_values = true, value_parser = super::arg::metres)]
    pub y: Option<f32>,
    /// Heading, degrees counter-clockwise from east.
    #[arg(long, allow_hyphen_values = true, value_parser = super::arg::degrees)]
    pub heading: Option<f32>,
    /// Width of the large first-person picture (the model-size frame is also written).
    #[arg(long, default_value_t = 320, value_parser = super::arg::count::<u32>(super::arg::MAX_SIDE))]
    pub width: u32,
    /// Height of the large first-person picture.
    #[arg(long, default_value_t = 240, value_parser = super::arg::count::<u32>(super::arg::MAX_SIDE))]
    pub height: u32,
    /// The look: `plain`, `heldout` (the domain-randomisation test look) or `sample:N` (a
    /// training look drawn from seed N).
    #[arg(long, default_value = "plain", value_parser = super::arg::style)]
    pub style: vmsr_sim::style::Style,
}

pub fn run(cmd: Command) -> anyhow::Result<()> {
    match cmd {
        Command::View(args) => view(args),
        Command::List => list(),
        Command::ExportMap(args) => export_map(args),
        Command::Video(args) => video(args),
    }
}

fn view(args: ViewArgs) -> anyhow::Result<()> {
    let config = Config::load(&args.config)?;
    let building = Arc::new(match &args.map {
        Some(map) => vmsr_runtime::map::rosmap::load(map)
            .with_context(|| format!("cannot load map {}", map.display()))?,
        None => splits::building(&args.building)
            .with_context(|| format!("cannot make building `{}`", args.building))?,
    });
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    let heading = |random: f32| args.heading.map_or(random, f32::to_radians);
    let pose = match (args.x, args.y) {
        (Some(x), Some(y)) => {
            if !building.disc_is_free(x, y, 0.0) {
                bail!(
                    "--x {x} --y {y}: not a free place in building `{}` (its floor spans {:?} m)",
                    building.name,
                    building.size_m()
                );
            }
            let random: f32 = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
            Pose::new(x, y, heading(random))
        }
        _ => {
            let random = random_free_pose(&building, config.robot.radius_m, &mut rng)?;
            Pose::new(random.x, random.y, heading(random.heading))
        }
    };
    // The pictures are checked against every input before the folder is made.
    let mut inputs = super::output::Inputs::new().config(&args.config, &config);
    if let Some(map) = &args.map {
        inputs = inputs.map(map);
    }
    let _folder = super::output::Outputs::new(inputs)
        .folder("--out", &args.out, PICTURES)?
        .create()?;
    let model_camera = CameraModel::from(&config.camera);
    let large_camera = CameraModel {
        width: args.width,
        height: args.height,
        ..model_camera
    };
    let renderer = Renderer::new(Arc::clone(&building), large_camera)?.with_style(args.style);
    let mut frame = image::RgbImage::new(1, 1);
    let save = |name: &str, img: &image::RgbImage| -> anyhow::Result<PathBuf> {
        let path = args.out.join(name);
        super::output::save_png(&path, img)?;
        Ok(path)
    };
    renderer.render(&pose, &mut frame);
    let first = save("first-person.png", &frame)?;
    renderer
        .with_camera(model_camera)?
        .render(&pose, &mut frame);
    let small = save("first-person-model-size.png", &frame)?;
    // Four quarter turns from the same place, side by side.
    let quarter = renderer.with_camera(model_camera)?;
    let (w, h) = (model_camera.width, model_camera.height);
    let mut strip = image::RgbImage::from_pixel(4 * w + 6, h, image::Rgb([255, 255, 255]));
    for k in 0..4 {
        let turned = Pose::new(
            pose.x,
            pose.y,
            pose.heading + k as f32 * std::f32::consts::FRAC_PI_2,
        );
        quarter.render(&turned, &mut frame);
        image::imageops::replace(&mut strip, &frame, (k * (w + 2)) as i64, 0);
    }
    let around = save("first-person-quarter-turns.png", &strip)?;
    // The pose on the map: a dot at the camera, a short line along the view.
    let ray = [pose, pose.moved_to(pose.ahead(1.0))];
    let map = save("topdown.png", &topdown::draw(&building, &[&ray]))?;
    outln!(
        "building `{}`, camera at x {:.2} m, y {:.2} m, heading {:.0}°, height {} m, pitch {}°",
        building.name,
        pose.x,
        pose.y,
        pose.heading.to_degrees(),
        model_camera.height_m,
        model_camera.pitch_deg
    )?;
    for p in [first, small, around, map] {
        outln!("wrote {}", p.display())?;
    }
    Ok(())
}

/// The pose `f` (0..1) of the way through an expert move: along the step, or round the turn.
fn part_way(step: &ExpertStep, f: f32) -> Pose {
    let (a, b) = (step.pose_before, step.pose_after);
    Pose::new(
        a.x + (b.x - a.x) * f,
        a.y + (b.y - a.y) * f,
        a.heading + step.turn_rad * f,
    )
}

fn video(args: VideoArgs) -> anyhow::Result<()> {
    let truth = args.truth.clone().unwrap_or_else(|| {
        let stem = args
            .out
            .file_stem()
            .map_or_else(|| "video".into(), |s| s.to_string_lossy().into_owned());
        args.out.with_file_name(format!("{stem}-moves.npy"))
    });
    let mut outputs = super::output::Outputs::new(super::output::Inputs::new());
    outputs.file("--out", &args.out)?;
    outputs.file("--truth", &truth)?;
    if truth.extension().is_none_or(|e| e != "npy") {
        bail!("--truth {}: expected a .npy file name", truth.display());
    }
    let building = Arc::new(
        splits::building(&args.building)
            .with_context(|| format!("cannot make building `{}`", args.building))?,
    );
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    let settings = ExpertSettings::sample_video(ROBOT_RADIUS_M, &mut rng);
    let walk = ExpertPlanner::new(&building, &settings)?.walk(args.moves, &mut rng)?;
    let camera = CameraModel {
        height_m: args.camera_height,
        pitch_deg: args.pitch,
        hfov_deg: args.hfov,
        width: args.width,
        height: args.height,
    };
    let renderer = Renderer::new(Arc::clone(&building), camera)?;
    let mut encoder = super::video::Encoder::create(&args.out, args.width, args.height, args.fps)?;
    let mut frame = image::RgbImage::new(args.width, args.height);
    let per = args.frames_per_move;
    for step in &walk.steps {
        for j in 0..per {
            renderer.render(&part_way(step, j as f32 / per as f32), &mut frame);
            encoder.push(frame.as_raw())?;
        }
    }
    if let Some(last) = walk.steps.last() {
        renderer.render(&last.pose_after, &mut frame);
        encoder.push(frame.as_raw())?;
    }
    let moves: Vec<u8> = walk
        .steps
        .iter()
        .map(|s| s.robot_action().index() as u8)
        .collect();
    let frames = encoder.finish()?;
    let mut npy = Vec::new();
    {
        use npyz::WriterBuilder;
        let mut w = npyz::WriteOptions::<u8>::new()
            .default_dtype()
            .shape(&[moves.len() as u64])
            .writer(&mut npy)
            .begin_nd()?;
        w.extend(moves.iter().copied())?;
        w.finish()?;
    }
    super::output::write_whole(&truth, &npy)?;
    let count = |a: Action| moves.iter().filter(|&&m| m == a.index() as u8).count();
    outln!(
        "building `{}`: {} moves (step {} m, turn {}°; left {}, right {}, forward {}), {frames} \
         frames of {}x{} at {} fps, {per} a move, camera {} m high, pitch {}°, {}° across",
        building.name,
        moves.len(),
        settings.step_m,
        settings.turn_deg,
        count(Action::Left),
        count(Action::Right),
        count(Action::Forward),
        args.width,
        args.height,
        args.fps,
        args.camera_height,
        args.pitch,
        args.hfov
    )?;
    outln!("wrote {} and {}", args.out.display(), truth.display())
}

/// Pixel values map_server reads back as they were: occupied 0, free 254 (`negate: 0`,
/// `occupied_thresh: 0.65`, `free_thresh: 0.196`, trinary).
const PGM_OCCUPIED: u8 = 0;
const PGM_FREE: u8 = 254;

/// The floor as a ROS map: one pixel per 5 cm cell, row 0 at the top (the grid's highest y),
/// furniture as occupied, the origin at the grid's lower-left corner.
fn export_map(args: ExportArgs) -> anyhow::Result<()> {
    let building = splits::building(&args.building)
        .with_context(|| format!("cannot make building `{}`", args.building))?;
    let name = &building.name;
    let (yaml_name, pgm_name) = (format!("{name}.yaml"), format!("{name}.pgm"));
    let _folder = super::output::Outputs::new(super::output::Inputs::new())
        .folder("--out", &args.out, &[yaml_name.as_str(), pgm_name.as_str()])?
        .create()?;
    let g = &building.grid;
    let (w, h) = (g.width(), g.height());
    let mut pgm =
        format!("P5\n# vmsr sim export-map --building {name}\n{w} {h}\n255\n").into_bytes();
    for row in 0..h {
        let j = (h - 1 - row) as i64;
        pgm.extend((0..w as i64).map(|i| {
            if g.is_free(i, j) {
                PGM_FREE
            } else {
                PGM_OCCUPIED
            }
        }));
    }
    let (ox, oy) = g.origin();
    let yaml = format!(
        "# vmsr sim export-map --building {name}: {w} x {h} cells of {cell} m\n\
         image: {pgm_name}\nresolution: {cell}\norigin: [{ox}, {oy}, 0.0]\nnegate: 0\n\
         occupied_thresh: 0.65\nfree_thresh: 0.196\nmode: trinary\n",
        cell = g.cell_m(),
    );
    super::output::write_whole(&args.out.join(&pgm_name), &pgm)?;
    super::output::write_whole(&args.out.join(&yaml_name), yaml.as_bytes())?;
    outln!(
        "wrote {} ({w} x {h} cells, {} free)",
        args.out.join(&yaml_name).display(),
        g.free_count()
    )
}

fn list() -> anyhow::Result<()> {
    outln!(
        "{:<16} {:<14} {:>12} {:>10} {:>6} {:>6}",
        "building",
        "split",
        "size m",
        "free m²",
        "rooms",
        "regions"
    )?;
    for split in splits::SPLITS {
        for name in splits::buildings_in(split)? {
            let b = splits::building(&name)?;
            let (w, h) = b.size_m();
            let cell = b.grid.cell_m();
            let free = b.grid.free_count() as f32 * cell * cell;
            let count = |kind| b.regions_of_kind(kind).len();
            outln!(
                "{:<16} {:<14} {:>12} {:>10.0} {:>6} {:>6}",
                name,
                split,
                format!("{w:.0} x {h:.0}"),
                free,
                count(RegionKind::Room),
                b.grid.regions().len()
            )?;
        }
    }
    Ok(())
}
