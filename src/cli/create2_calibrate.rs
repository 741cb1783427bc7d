//! `vmsr create2 calibrate --config FILE --measure step|turn`: measures how far this robot
//! really goes, on this floor, for what its encoders count, and writes the correction into
//! the config.
//!
//! It drives `--count` forward steps of `[robot] step_m` (or left turns of `turn_deg`) through
//! the driver, as the run loop would, prints what odometry measured, parks the robot (wheels
//! 0/0, Passive) and asks for what the operator measured against a tape mark: metres
//! travelled, or degrees turned. A robot that really goes `r` times what its odometry says
//! has `[create2] distance_scale` (or `turn_scale`) multiplied by `r`; odometry then counts
//! true metres and degrees, so every step is the trained 0.40 m and 30 degrees, the logged
//! poses are right, and so are `vmsr goto`'s distances. Calibrating again keeps a right value.
//! Only that value changes in the file (found by `toml_edit`'s parser and spliced in, every
//! other byte kept; the key added to `[create2]` where it was left out), through a temporary
//! file and a rename. A
//! measurement that is not a number, zero, negative, or off by more than a factor 2 from what
//! odometry measured is refused, and the file left as it was.

use super::create2_drive::{connect, ended_by, sensor_line, signalled};
use super::exit;
use anyhow::{bail, Context};
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;
use vmsr_runtime::action::Action;
use vmsr_runtime::config::{Config, SCALE_RANGE};
use vmsr_runtime::hal::{Base, Outcome};

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Measure {
    /// Forward steps; the operator measures metres travelled (`[create2] distance_scale`).
    Step,
    /// Turns to the left; the operator measures degrees turned (`[create2] turn_scale`).
    Turn,
}

impl Measure {
    /// The config key corrected, in `[create2]`.
    pub fn key(self) -> &'static str {
        match self {
            Measure::Step => "distance_scale",
            Measure::Turn => "turn_scale",
        }
    }
}

#[derive(clap::Args)]
#[command(after_help = exit::after_help())]
pub struct Args {
    /// The robot's config (as for `vmsr create2 drive`); its `[create2] distance_scale` or
    /// `turn_scale` is written.
    #[arg(long)]
    pub config: PathBuf,
    /// What to measure: `step` (forward steps, metres) or `turn` (left turns, degrees).
    #[arg(long, value_enum)]
    pub measure: Measure,
    /// Moves to make, 1 to 50 (default: 5 steps, or the turns that make a full circle).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=50))]
    pub count: Option<u32>,
    /// Print the corrected value but leave the config as it is.
    #[arg(long)]
    pub dry_run: bool,
}

/// Largest factor between what odometry measured and what the tape measured that is believed.
pub const MAX_FACTOR: f64 = 2.0;

/// The scale that makes odometry right, the scale being `old` and odometry having measured
/// `odometry` where the operator measured `measured` (metres or degrees): the robot goes
/// `measured / odometry` times what odometry says. An error says why the measurement is
/// refused.
pub fn corrected(old: f64, odometry: f64, measured: f64, unit: &str) -> anyhow::Result<f64> {
    if !measured.is_finite() || measured <= 0.0 {
        bail!("the measured value must be a positive number of {unit}, not {measured}");
    }
    anyhow::ensure!(
        odometry.is_finite() && odometry > 0.0,
        "odometry measured {odometry} {unit}: the robot did not move"
    );
    let ratio = measured / odometry;
    if !(1.0 / MAX_FACTOR..=MAX_FACTOR).contains(&ratio) {
        bail!(
            "measured {measured} {unit} where odometry measured {odometry:.4} {unit}: off by a \
             factor {:.2}, more than {MAX_FACTOR}; check the count, the unit ({unit}) and the \
             tape, and measure again",
            if ratio > 1.0 { ratio } else { 1.0 / ratio }
        );
    }
    let new = old * ratio;
    anyhow::ensure!(
        SCALE_RANGE.contains(&new),
        "the scale would be {new:.4} ({old} x {ratio:.4}), outside {}..={}: measure again, or \
         reset it to 1 in the config and start over",
        SCALE_RANGE.start(),
        SCALE_RANGE.end()
    );
    Ok(new)
}

/// `text` (a config) with `[create2] KEY = value`: the value replaced where the key is
/// written, else a line `KEY = value` added after the table's last line; every other byte
/// kept (comments, layout, line endings: the parser says where things are, the text is
/// spliced). An error if the file has no `[create2]` table or the key is not a number.
pub fn set_create2_key(text: &str, key: &str, value: f64) -> anyhow::Result<String> {
    let doc = toml_edit::ImDocument::parse(text).context("the config is not TOML")?;
    let table = doc
        .as_table()
        .get("create2")
        .and_then(toml_edit::Item::as_table_like)
        .context("the config has no [create2] table")?;
    let repr = toml_edit::Value::from(value).to_string();
    let repr = repr.trim();
    let splice = |at: std::ops::Range<usize>, with: &str| {
        format!("{}{with}{}", &text[..at.start], &text[at.end..])
    };
    if let Some(item) = table.get(key) {
        let old = item
            .as_value()
            .with_context(|| format!("[create2] {key} is not a plain value"))?;
        anyhow::ensure!(
            old.as_float().is_some() || old.as_integer().is_some(),
            "[create2] {key} is written as `{}`, not a number",
            old.to_string().trim()
        );
        let span = old.span().context("the parser lost the value's place")?;
        return Ok(splice(span, repr));
    }
    // After the line where the table's last value (or its header) ends.
    let end = table
        .iter()
        .filter_map(|(_, item)| item.span())
        .chain(doc.as_table().get("create2").and_then(|t| t.span()))
        .map(|span| span.end)
        .max()
        .context("the parser lost the [create2] table's place")?;
    // The new line ends as the line before it does.
    Ok(match text[end..].find('\n').map(|n| end + n + 1) {
        Some(at) => {
            let eol = if text[..at].ends_with("\r\n") {
                "\r\n"
            } else {
                "\n"
            };
            splice(at..at, &format!("{key} = {repr}{eol}"))
        }
        None => format!("{text}\n{key} = {repr}\n"),
    })
}

/// Writes `text` over `path` through a temporary beside it and a rename, keeping the
/// file's permissions.
fn rewrite(path: &Path, text: &str) -> anyhow::Result<()> {
    let permissions = std::fs::metadata(path)
        .with_context(|| format!("cannot read {}", path.display()))?
        .permissions();
    let temp = super::output::temp_beside(path)?;
    let written = super::output::create_fresh(&temp)
        .and_then(|mut f| {
            f.write_all(text.as_bytes())?;
            f.sync_all()
        })
        .and_then(|()| std::fs::set_permissions(&temp, permissions))
        .with_context(|| format!("cannot write {}", temp.display()))
        .and_then(|()| super::output::commit(&temp, path));
    if written.is_err() {
        let _ = std::fs::remove_file(&temp);
    }
    written
}

/// Reads one line of standard input (on its own thread, so that a stop signal is seen while
/// waiting); None at the end of input.
fn read_line() -> anyhow::Result<Option<String>> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut line = String::new();
        let got = std::io::stdin().lock().read_line(&mut line);
        let _ = tx.send(got.map(|n| (n > 0).then_some(line)));
    });
    loop {
        if let Some(signal) = exit::stop_signal() {
            let left = "the robot already left in Passive, the config unchanged";
            return Err(exit::Ended::with(exit::Cut::Signal(signal), &"", left).into());
        }
        match rx.recv_timeout(Duration::from_millis(50)) {
            Ok(got) => return got.context("cannot read standard input"),
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => return Ok(None),
        }
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let (config, mut robot) = connect(&args.config)?;
    let key = args.measure.key();
    let k = config.create2.clone().unwrap_or_default();
    let (old, unit, action, done) = match args.measure {
        Measure::Step => (k.distance_scale, "m", Action::Forward, Outcome::Moved),
        Measure::Turn => (k.turn_scale, "degrees", Action::Left, Outcome::Turned),
    };
    let count = args.count.unwrap_or(match args.measure {
        Measure::Step => 5,
        Measure::Turn => (360.0 / f64::from(config.robot.turn_deg))
            .round()
            .clamp(1.0, 50.0) as u32,
    });
    let (moves, size) = match args.measure {
        Measure::Step => (
            "forward steps",
            format!("step_m = {} m", config.robot.step_m),
        ),
        Measure::Turn => (
            "left turns",
            format!("turn_deg = {}", config.robot.turn_deg),
        ),
    };
    let _ = writeln!(
        std::io::stderr(),
        "driving {count} {moves} of {size}, {key} = {old}"
    );
    let start = robot.pose().unwrap_or_default();
    let mut heading = start.heading;
    let mut turned = 0f64;
    let mut path = 0f64;
    let mut last = start;
    for k in 1..=count {
        if let Some(signal) = exit::stop_signal() {
            return Err(signalled(robot, signal));
        }
        let outcome = match robot.execute(action) {
            Ok(o) => o,
            Err(e) => return Err(ended_by(robot, e)),
        };
        let pose = robot.pose().unwrap_or_default();
        let step = f64::from((pose.x - last.x).hypot(pose.y - last.y));
        path += step;
        let mut delta = f64::from(pose.heading - heading);
        delta =
            (delta + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        turned += delta.to_degrees();
        heading = pose.heading;
        last = pose;
        outln!("{k}/{count}: {outcome:?}  {}", sensor_line(&robot))?;
        if outcome != done {
            let _ = robot.close();
            bail!(
                "move {k} of {count} ended {outcome:?}, not {done:?}: calibrate on a clear, flat \
                 floor (the robot was stopped and left in Passive; the config is unchanged)"
            );
        }
    }
    robot
        .close()
        .context("stopping the robot and leaving it in Passive")?;
    let odometry = match args.measure {
        Measure::Step => path,
        Measure::Turn => turned,
    };
    outln!("odometry measured {odometry:.4} {unit} (the robot is stopped and in Passive)")?;
    let question = match args.measure {
        Measure::Step => "metres travelled, measured against the tape mark",
        Measure::Turn => "degrees turned, measured against the tape mark",
    };
    let _ = write!(std::io::stderr(), "{question}: ");
    let _ = std::io::stderr().flush();
    let line =
        read_line()?.context("no measurement given (end of input); the config is unchanged")?;
    let measured: f64 = line.trim().parse().map_err(|_| {
        anyhow::anyhow!(
            "`{}` is not a number of {unit}; the config is unchanged",
            line.trim()
        )
    })?;
    let new = corrected(old, odometry, measured, unit)
        .map_err(|e| e.context("the config is unchanged"))?;
    // Four decimals: a tape measures to a millimetre in metres.
    let new = (new * 1e4).round() / 1e4;
    let path = &args.config;
    let text = vmsr_runtime::input::read_text(path, vmsr_runtime::input::TEXT_LIMIT, "a config")
        .with_context(|| format!("cannot read {}", path.display()))?;
    let new_text = set_create2_key(&text, key, new)
        .with_context(|| format!("{}: set [create2] {key} = {new} by hand", path.display()))?;
    let check = Config::parse(&new_text, path).with_context(|| {
        format!(
            "{}: {key} = {new} would make the config invalid; it is unchanged",
            path.display()
        )
    })?;
    let k = check.create2.unwrap_or_default();
    let back = match args.measure {
        Measure::Step => k.distance_scale,
        Measure::Turn => k.turn_scale,
    };
    anyhow::ensure!(
        back == new,
        "{}: writing [create2] {key} did not take; set it to {new} by hand",
        path.display()
    );
    if args.dry_run {
        return outln!(
            "measured {measured} {unit}: [create2] {key} would be {new} (was {old}); \
             --dry-run: {} unchanged",
            path.display()
        );
    }
    rewrite(path, &new_text)?;
    outln!(
        "measured {measured} {unit}: [create2] {key} = {new} (was {old}) written to {}",
        path.display()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_value_changes_or_the_key_is_added() {
        let text = "# robot\r\nbackend = \"create2\"\n[robot]\nstep_m = 0.40 # one step\n\
                    [create2]\nport = \"/dev/create2\"\ndistance_scale   =  1.0   # tape\n\
                    [agent]\nsteps = 4\n";
        let out = set_create2_key(text, "distance_scale", 1.0312).unwrap();
        assert_eq!(out, text.replace("=  1.0   #", "=  1.0312   #"));
        // Left out: added to [create2], nothing else moved.
        let out = set_create2_key(text, "turn_scale", 0.97).unwrap();
        assert_eq!(out, text.replace("# tape\n", "# tape\nturn_scale = 0.97\n"));
        let int = "[create2]\nport = \"p\"\nturn_scale = 1\n";
        assert_eq!(
            set_create2_key(int, "turn_scale", 1.05).unwrap(),
            "[create2]\nport = \"p\"\nturn_scale = 1.05\n"
        );
        let dotted = "create2.port = \"p\"\ncreate2.turn_scale = 1.0\n";
        assert_eq!(
            set_create2_key(dotted, "turn_scale", 1.1).unwrap(),
            "create2.port = \"p\"\ncreate2.turn_scale = 1.1\n"
        );
        for (bad, says) in [
            ("[robot]\nstep_m = 1\n", "no [create2]"),
            ("[create2]\nturn_scale = \"x\"\n", "not a number"),
            ("[create2\n", "not TOML"),
        ] {
            let e = set_create2_key(bad, "turn_scale", 1.0).unwrap_err();
            assert!(format!("{e:#}").contains(says), "{bad}: {e:#}");
        }
    }

    #[test]
    fn the_scale_follows_the_tape_and_wild_measurements_are_refused() {
        // Odometry said 2.0 m, the tape 2.2 m: the wheels go 1.1 times what they count.
        let new = corrected(1.0, 2.0, 2.2, "m").unwrap();
        assert!((new - 1.1).abs() < 1e-12);
        // Calibrating again, odometry now right, keeps it.
        assert!((corrected(new, 2.2, 2.2, "m").unwrap() - new).abs() < 1e-12);
        for bad in [f64::NAN, f64::INFINITY, 0.0, -2.0, 0.9, 4.5] {
            assert!(corrected(1.0, 2.0, bad, "m").is_err(), "{bad}");
        }
        assert!(corrected(1.0, 0.0, 1.0, "m").is_err());
        // Each factor believable, the product outside 0.5..=2.
        let e = corrected(1.9, 360.0, 396.0, "degrees").unwrap_err();
        assert!(e.to_string().contains("outside"), "{e}");
    }
}
