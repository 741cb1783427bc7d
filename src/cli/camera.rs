//! `vmsr camera snap --config FILE [--out DIR]`: what the models would see from the configured
//! camera, beside what they saw in training, so a deployer can check the mounting (height,
//! pitch, field of view: deploy/BRINGUP.md, steps 2 and 3) before the robot drives.
//!
//! The camera is opened as `vmsr run` opens it (`backend::robot_camera`, or the simulator's
//! renderer at the run's start pose), and the frame goes through the models' own
//! [`Preprocessor`] at the size their contract declares; `snap.png` is that input turned back
//! into pixels, so it shows resizing exactly as the models get it. No Create 2 is needed.
//!
//! The reference is the trained camera's view of a corridor in the simulator's `test`
//! building, built into the binary (the robot build has no renderer). It was made, and
//! `tests/camera_snap.rs` re-makes it byte for byte, with
//!
//! ```sh
//! vmsr sim view --building test --x 9.625 --y 30.125 --heading 0 --out runs/reference-view
//! cp runs/reference-view/first-person-model-size.png models/reference-view.png
//! ```

use super::backend;
use super::output;
use anyhow::{bail, Context};
use image::{Rgb, RgbImage};
use std::path::{Path, PathBuf};
use vmsr_runtime::camera::CameraSource;
use vmsr_runtime::config::{Backend, Config};
use vmsr_runtime::control::{Preprocessor, CAPTURE_RETRIES};
use vmsr_runtime::hal::{self, Camera, ErrorKind};
use vmsr_runtime::nets::InputSpec;

/// The trained camera's view (see the module doc for the command that made it).
const REFERENCE_PNG: &[u8] = include_bytes!("../../models/reference-view.png");

/// The camera the shipped models were trained with (`[camera]` of firmware_config/sim.toml):
/// the lines drawn on both pictures are where this camera puts the horizon and the centre.
const TRAINED_HEIGHT_M: f64 = 1.2;
const TRAINED_PITCH_DEG: f64 = -15.0;
pub(crate) const TRAINED_HFOV_DEG: f64 = 60.0;

/// Enlargement of the pictures in compare.png and snap-x4.png (nearest neighbour).
const SCALE: u32 = 4;

/// Most frames one snap takes: a minute of a 30 fps camera is more than any auto-exposure needs.
const MAX_FRAMES: u64 = 1800;

/// What a snap writes into its folder.
const OUTPUTS: &[&str] = &["snap.png", "snap-x4.png", "compare.png"];

/// The exit statuses, as `--help` shows them (the numbers are `super::exit`'s).
const EXIT_STATUS: &str = "\
Exit status:
  0    the pictures written
  1    an error: a bad config or model, no camera configured, the camera failed or timed out, \
an output refused (nothing is written then)
  2    bad command-line usage
  130  stopped by SIGINT (Ctrl-C); 143: by SIGTERM (nothing is written)
";

#[derive(clap::Subcommand)]
pub enum Command {
    /// Take a frame from the config's camera as the models see it, beside the trained view.
    Snap(SnapArgs),
}

#[derive(clap::Args)]
#[command(after_help = EXIT_STATUS)]
pub struct SnapArgs {
    /// Config file whose camera is opened, as `vmsr run` opens it (its relative paths are
    /// read from its own folder).
    #[arg(long, default_value = "firmware_config/create2.toml")]
    pub config: PathBuf,
    /// Output folder (made if missing): snap.png, snap-x4.png, compare.png.
    #[arg(long, default_value = "runs/camera-snap")]
    pub out: PathBuf,
    /// Frames to take, keeping the last: a webcam's first frames are often dark or blurred
    /// while its exposure settles.
    #[arg(long, default_value_t = 1, value_parser = super::arg::count::<u32>(MAX_FRAMES))]
    pub frames: u32,
    /// Model folder whose input size and normalisation are used; default: the config's
    /// `[agent] models`.
    #[arg(long)]
    pub models: Option<PathBuf>,
}

pub fn run(cmd: Command) -> anyhow::Result<()> {
    match cmd {
        Command::Snap(args) => snap(args),
    }
}

fn snap(args: SnapArgs) -> anyhow::Result<()> {
    let config = Config::load(&args.config)?;
    let models = args.models.clone().unwrap_or(config.agent.models.clone());
    // The models `vmsr run` would load, for the input their contract declares.
    let spec = backend::load_agent(&models, &config, config.agent.seed)?.input_spec();
    // Every output is checked before the camera starts; nothing is written unless it worked.
    let inputs = output::Inputs::new()
        .config(&args.config, &config)
        .folder(&models);
    let planned = output::Outputs::new(inputs).folder("--out", &args.out, OUTPUTS)?;

    let (frame, camera) = take(&config, &args.config, args.frames)?;
    let seen = as_the_models_see(&spec, &frame)?;
    let reference = image::load_from_memory_with_format(REFERENCE_PNG, image::ImageFormat::Png)
        .context("the built-in reference picture cannot be decoded")?
        .to_rgb8();
    let pictures = [
        ("snap.png", seen.clone()),
        ("snap-x4.png", enlarged(&seen)),
        ("compare.png", compare(&seen, &reference)),
    ];
    let encoded = pictures
        .iter()
        .map(|(name, picture)| Ok((*name, png(picture).with_context(|| name.to_string())?)))
        .collect::<anyhow::Result<Vec<_>>>()?;

    let _folder = planned.create()?;
    for (name, bytes) in &encoded {
        output::write_whole(&args.out.join(name), bytes)?;
    }
    let (cw, ch) = frame.dimensions();
    let (mw, mh) = seen.dimensions();
    let frames = match args.frames {
        1 => "1 frame".to_string(),
        n => format!("{n} frames, the last kept"),
    };
    outln!("camera: {camera}: {frames}, {cw}x{ch}, the models' input {mw}x{mh}")?;
    let out = &args.out;
    outln!(
        "wrote {} (what the models see)",
        out.join("snap.png").display()
    )?;
    outln!("wrote {} (x{SCALE})", out.join("snap-x4.png").display())?;
    outln!(
        "wrote {} (left this camera, right the trained camera's view, x{SCALE})",
        out.join("compare.png").display()
    )?;
    outln!("{}", hint(mw, mh))
}

/// Where the trained camera puts things in a `w` x `h` picture: the horizon's row, and the
/// floor distances at the centre row and the bottom edge (a pinhole: a real lens's geometry).
struct Geometry {
    horizon_row: f64,
    centre_floor_m: f64,
    bottom_floor_m: f64,
}

fn geometry(w: u32, h: u32) -> Geometry {
    let focal = f64::from(w) / 2.0 / (TRAINED_HFOV_DEG.to_radians() / 2.0).tan();
    let pitch = TRAINED_PITCH_DEG.to_radians();
    let below = |rows: f64| (rows / focal).atan() - pitch;
    Geometry {
        horizon_row: f64::from(h) / 2.0 + focal * pitch.tan(),
        centre_floor_m: TRAINED_HEIGHT_M / below(0.0).tan(),
        bottom_floor_m: TRAINED_HEIGHT_M / below(f64::from(h) / 2.0).tan(),
    }
}

/// The one line that says what to look at in compare.png.
fn hint(w: u32, h: u32) -> String {
    let g = geometry(w, h);
    format!(
        "compare: the red line is the trained horizon, row {:.1} of {h} (a mark at the lens's \
         height, {TRAINED_HEIGHT_M} m, belongs on it; above it in the snap: pitched down too \
         far); the yellow cross is the floor {:.1} m ahead; the bottom edge should show the \
         floor from {:.1} m ahead (nearer: mounted too low or too wide a view)",
        g.horizon_row, g.centre_floor_m, g.bottom_floor_m
    )
}

/// Opens the config's camera as `vmsr run` does and takes `frames` frames, keeping the last;
/// also says which camera it was.
fn take(config: &Config, config_path: &Path, frames: u32) -> anyhow::Result<(RgbImage, String)> {
    let source = &config.camera.source;
    let emulated = config.create2.as_ref().is_some_and(|k| k.is_emulator());
    let real_robot = config.backend == Backend::Create2 && !emulated;
    if matches!(source, CameraSource::Sim {}) && real_robot {
        let port = config.create2.as_ref().map_or("", |k| k.port.as_str());
        bail!(
            "{}: no camera configured: [camera.source] is \"sim\" (also what a missing one \
             means), and [create2] port = \"{port}\" is a real robot; name the robot's camera \
             (kind = \"command\", \"stdin\", \"folder\" or \"v4l2\"; deploy/camera/*.toml are \
             examples)",
            config_path.display()
        );
    }
    let mut frame = RgbImage::new(config.camera.width, config.camera.height);
    if config.backend == Backend::Sim || matches!(source, CameraSource::Sim {}) {
        let camera = simulated(config, config_path, frames, &mut frame)?;
        return Ok((frame, camera));
    }
    let camera = describe(source);
    let mut robot_camera =
        backend::robot_camera(config).with_context(|| format!("camera {camera}"))?;
    capture(&mut robot_camera, frames, &mut frame).with_context(|| format!("camera {camera}"))?;
    Ok((frame, camera))
}

/// The simulator's camera at the pose `vmsr run` starts from (the emulator's too).
#[cfg(feature = "lab")]
fn simulated(
    config: &Config,
    _config_path: &Path,
    frames: u32,
    frame: &mut RgbImage,
) -> anyhow::Result<String> {
    use std::sync::Arc;
    let building = Arc::new(backend::load_world(config)?);
    let seed = config.agent.seed;
    let start = vmsr_sim::eval::start_pose(&building, config.robot.radius_m, seed)?;
    let robot = vmsr_sim::SimRobot::new(Arc::clone(&building), &config.robot, start, seed);
    let mut camera = backend::sim_camera(&building, config, robot.pose_handle())?;
    capture(&mut camera, frames, frame)?;
    Ok(format!(
        "the simulator's, in `{}` at x {:.2} m, y {:.2} m, heading {:.0}° (the start of seed {seed})",
        building.name,
        start.x,
        start.y,
        start.heading.to_degrees()
    ))
}

/// The robot build has no renderer.
#[cfg(not(feature = "lab"))]
fn simulated(
    _config: &Config,
    config_path: &Path,
    _frames: u32,
    _frame: &mut RgbImage,
) -> anyhow::Result<String> {
    bail!(
        "{}: the camera is the simulator's (backend = \"sim\" or camera.source kind = \"sim\"), \
         which the robot build leaves out; use the full build (`cargo build --release`, default \
         features), or name the robot's camera in [camera.source]",
        config_path.display()
    )
}

/// Takes `frames` frames into `frame`, each asked for again after a timeout as often as the
/// control loop asks ([`CAPTURE_RETRIES`]); any other camera error ends the snap.
fn capture<C: Camera>(camera: &mut C, frames: u32, frame: &mut RgbImage) -> anyhow::Result<()> {
    for n in 1..=frames {
        let mut retries = 0;
        loop {
            match camera.capture(frame) {
                Ok(()) => break,
                Err(e)
                    if hal::Error::kind(&e) == ErrorKind::Timeout && retries < CAPTURE_RETRIES =>
                {
                    retries += 1
                }
                Err(e) => {
                    let mut why = e.to_string();
                    if hal::Error::kind(&e) == ErrorKind::Timeout {
                        why.push_str(&format!(
                            " (asked {} times, as `vmsr run` asks)",
                            retries + 1
                        ));
                    }
                    if frames > 1 {
                        bail!("frame {n} of {frames}: {why}");
                    }
                    bail!("{why}");
                }
            }
        }
    }
    Ok(())
}

/// The camera a source names, as a deployer would recognise it: the command line, the folder,
/// the device.
fn describe(source: &CameraSource) -> String {
    match source {
        CameraSource::Sim {} => "the simulator's".into(),
        CameraSource::Stdin { .. } => "on standard input".into(),
        CameraSource::Command { program, args, .. } => {
            let words: Vec<String> = std::iter::once(program)
                .chain(args)
                .map(|w| shell_word(w))
                .collect();
            format!("command `{}`", words.join(" "))
        }
        CameraSource::Folder { path, .. } => format!("folder {}", path.display()),
        CameraSource::V4l2 { device, .. } => format!("video device {}", device.display()),
    }
}

/// `w` as a shell would need it: quoted where it is empty or holds anything but plain
/// characters.
fn shell_word(w: &str) -> String {
    let plain = |c: char| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c);
    if !w.is_empty() && w.chars().all(plain) {
        w.to_string()
    } else {
        format!("'{}'", w.replace('\'', "'\\''"))
    }
}

/// The models' input for `frame`, made by their own preprocessing, back in pixels: the
/// normalisation undone, the resizing (if the camera's size is not the models') kept.
fn as_the_models_see(spec: &InputSpec, frame: &RgbImage) -> anyhow::Result<RgbImage> {
    let (w, h) = (spec.width, spec.height);
    let plane = w * h;
    let mut input = vec![0f32; 3 * plane];
    Preprocessor::new(*spec)
        .write(frame, &mut input)
        .context("cannot preprocess the camera's frame")?;
    let mut out = RgbImage::new(w as u32, h as u32);
    for (i, px) in out.pixels_mut().enumerate() {
        for c in 0..3 {
            let v = f64::from(input[c * plane + i]);
            let p = (v * f64::from(spec.std[c]) + f64::from(spec.mean[c])) * 255.0;
            px.0[c] = p.round().clamp(0.0, 255.0) as u8;
        }
    }
    Ok(out)
}

/// `picture` enlarged [`SCALE`] times, nearest neighbour (every model pixel a visible block).
fn enlarged(picture: &RgbImage) -> RgbImage {
    let (w, h) = picture.dimensions();
    image::imageops::resize(
        picture,
        w * SCALE,
        h * SCALE,
        image::imageops::FilterType::Nearest,
    )
}

/// The snap and the reference side by side, enlarged, each with the trained camera's lines.
fn compare(seen: &RgbImage, reference: &RgbImage) -> RgbImage {
    const GAP: u32 = 8;
    let (left, right) = (marked(seen), marked(reference));
    let width = left.width() + GAP + right.width();
    let height = left.height().max(right.height());
    let mut canvas = RgbImage::from_pixel(width, height, Rgb([255, 255, 255]));
    image::imageops::replace(&mut canvas, &left, 0, 0);
    image::imageops::replace(&mut canvas, &right, i64::from(left.width() + GAP), 0);
    canvas
}

/// `picture` enlarged, with a faint grid every 10 model pixels, the trained camera's horizon
/// (red) and the centre (yellow), dashed so the picture shows between the dashes.
fn marked(picture: &RgbImage) -> RgbImage {
    const GRID_EVERY: u32 = 10;
    let (w, h) = picture.dimensions();
    let mut big = enlarged(picture);
    let (bw, bh) = big.dimensions();
    let faint = |p: &mut Rgb<u8>| {
        for c in &mut p.0 {
            *c = ((u16::from(*c) + 255) / 2) as u8;
        }
    };
    for k in (GRID_EVERY..w).step_by(GRID_EVERY as usize) {
        for y in (0..bh).filter(|y| y % 4 < 2) {
            faint(big.get_pixel_mut(k * SCALE, y));
        }
    }
    for k in (GRID_EVERY..h).step_by(GRID_EVERY as usize) {
        for x in (0..bw).filter(|x| x % 4 < 2) {
            faint(big.get_pixel_mut(x, k * SCALE));
        }
    }
    let dashed = |p: u32| p % 10 < 6;
    let red = Rgb([255, 0, 0]);
    let yellow = Rgb([255, 220, 0]);
    let row = |r: f64| (r * f64::from(SCALE)).floor().clamp(0.0, f64::from(bh - 1)) as u32;
    let horizon = row(geometry(w, h).horizon_row);
    // Both at least 1: an enlarged picture is at least SCALE pixels each way.
    let (cx, cy) = (bw / 2, bh / 2);
    for x in (0..bw).filter(|&x| dashed(x)) {
        for y in [horizon, horizon.saturating_sub(1)] {
            big.put_pixel(x, y, red);
        }
    }
    // A cross at the centre, its arms a quarter of the picture's height, two pixels wide.
    let arm = bh / 8;
    for d in (0..=arm).filter(|&d| dashed(d)) {
        for t in [0, 1] {
            let ends = [
                (cx + d, cy - t),
                (cx.wrapping_sub(d), cy - t),
                (cx - t, cy + d),
                (cx - t, cy.wrapping_sub(d)),
            ];
            for (x, y) in ends {
                if x < bw && y < bh {
                    big.put_pixel(x, y, yellow);
                }
            }
        }
    }
    big
}

/// `picture` as PNG bytes.
fn png(picture: &RgbImage) -> anyhow::Result<Vec<u8>> {
    let mut bytes = Vec::new();
    picture
        .write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )
        .context("cannot encode the picture")?;
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_models_input_turns_back_into_the_same_pixels() {
        // The shipped models' normalisation, and an awkward one.
        let specs = [
            ([0.4158, 0.4454, 0.426], [0.1644, 0.1698, 0.1851]),
            ([0.0, 1.0, 0.5], [1.0, 0.01, 3.0]),
        ];
        for (mean, std) in specs {
            let spec = InputSpec {
                width: 16,
                height: 16,
                mean,
                std,
            };
            let frame = RgbImage::from_fn(16, 16, |x, y| {
                let v = (y * 16 + x) as u8;
                Rgb([v, 255 - v, v.wrapping_mul(7)])
            });
            assert_eq!(as_the_models_see(&spec, &frame).unwrap(), frame);
        }
    }

    #[test]
    fn the_trained_camera_puts_the_horizon_a_fifth_down() {
        let g = geometry(80, 60);
        assert!((g.horizon_row - 11.44).abs() < 0.01, "{}", g.horizon_row);
        assert!(
            (g.centre_floor_m - 4.48).abs() < 0.01,
            "{}",
            g.centre_floor_m
        );
        assert!(
            (g.bottom_floor_m - 1.52).abs() < 0.01,
            "{}",
            g.bottom_floor_m
        );
        assert!(hint(80, 60).contains("row 11.4 of 60"), "{}", hint(80, 60));
    }

    #[test]
    fn a_command_reads_as_its_shell_line() {
        let source = CameraSource::Command {
            program: "sh".into(),
            args: vec![
                "-c".into(),
                "cat a.y4m".into(),
                "it's".into(),
                String::new(),
            ],
            deadline_ms: 200,
            format: vmsr_runtime::camera::StreamFormat::Y4m,
        };
        assert_eq!(
            describe(&source),
            "command `sh -c 'cat a.y4m' 'it'\\''s' ''`"
        );
    }

    #[test]
    fn compare_holds_both_pictures_enlarged() {
        let snap = RgbImage::from_pixel(80, 60, Rgb([0, 0, 255]));
        let reference = RgbImage::from_pixel(80, 60, Rgb([0, 255, 0]));
        let c = compare(&snap, &reference);
        assert_eq!(c.dimensions(), (2 * 320 + 8, 240));
        assert_eq!(*c.get_pixel(2, 2), Rgb([0, 0, 255]));
        assert_eq!(*c.get_pixel(320 + 8 + 2, 2), Rgb([0, 255, 0]));
        // The horizon, row 11.44 of 60, is rows 44-45 of 240.
        assert_eq!(*c.get_pixel(0, 45), Rgb([255, 0, 0]));
        assert_eq!(*c.get_pixel(320 + 8, 44), Rgb([255, 0, 0]));
    }
}
