//! `vmsr create2 calibrate --config FILE --measure step|turn`: measures what one forward step
//! or one turn really is on this robot and floor, and corrects the config.
//!
//! It drives `--count` forward steps of `[robot] step_m` (or turns left of `turn_deg`) through
//! the driver, as the run loop would, prints what odometry measured, parks the robot (wheels
//! 0/0, Passive) and asks for what the operator measured against a tape mark: metres
//! travelled, or degrees turned. The driver ends each move when odometry says it is done, so a
//! robot that goes `r` times the commanded distance needs `target / r` commanded to go
//! `target` (`--target`; default 0.40 m or 30 degrees, the moves the shipped models were
//! trained on): that value is written to the config, in place of the old one only (the rest
//! of the file kept byte for byte, comments included), through a temporary file and a rename.
//! A measurement that is not a number, zero, negative or off by more than a factor 2 from
//! what was commanded is refused, and the file left as it was.

use super::create2_drive::{connect, ended_by, sensor_line, signalled};
use super::exit;
use anyhow::{bail, Context};
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;
use vmsr_runtime::action::Action;
use vmsr_runtime::config::Config;
use vmsr_runtime::hal::{Base, Outcome};

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Measure {
    /// Forward steps; the operator measures metres travelled (`[robot] step_m`).
    Step,
    /// Turns to the left; the operator measures degrees turned (`[robot] turn_deg`).
    Turn,
}

impl Measure {
    /// The config key corrected.
    pub fn key(self) -> &'static str {
        match self {
            Measure::Step => "step_m",
            Measure::Turn => "turn_deg",
        }
    }
}

#[derive(clap::Args)]
#[command(after_help = exit::after_help())]
pub struct Args {
    /// The robot's config (as for `vmsr create2 drive`); its `[robot] step_m` or `turn_deg` is
    /// rewritten.
    #[arg(long)]
    pub config: PathBuf,
    /// What to measure: `step` (forward steps, metres) or `turn` (left turns, degrees).
    #[arg(long, value_enum)]
    pub measure: Measure,
    /// Moves to make, 1 to 50 (default: 5 steps, or the turns that make a full circle).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=50))]
    pub count: Option<u32>,
    /// The real move wanted, in metres (step) or degrees (turn); default: 0.40 m or 30
    /// degrees, the moves the shipped models were trained on. It is what a move should really
    /// be, not what is commanded, so calibrating again after a correction keeps the value.
    #[arg(long)]
    pub target: Option<f64>,
    /// Print the corrected value but leave the config as it is.
    #[arg(long)]
    pub dry_run: bool,
}

/// Largest factor between what was commanded and what was measured that is believed.
pub const MAX_FACTOR: f64 = 2.0;

/// The real moves the shipped models were trained on: 0.40 m forward, 30 degrees a turn.
pub const TRAINED_STEP_M: f64 = 0.40;
pub const TRAINED_TURN_DEG: f64 = 30.0;

/// The value to command for a real move of `target`, the key being now at `old` and `count`
/// moves of it measured as `measured` in all (metres or degrees): the robot goes `measured /
/// (old x count)` times what it is told, so it is told `target` divided by that. An error
/// says why the measurement is refused.
pub fn corrected(
    old: f64,
    count: u32,
    measured: f64,
    target: f64,
    unit: &str,
) -> anyhow::Result<f64> {
    let commanded = old * f64::from(count);
    if !measured.is_finite() || measured <= 0.0 {
        bail!("the measured value must be a positive number of {unit}, not {measured}");
    }
    let ratio = measured / commanded;
    if !(1.0 / MAX_FACTOR..=MAX_FACTOR).contains(&ratio) {
        bail!(
            "measured {measured} {unit} for {commanded:.4} {unit} commanded: off by a factor \
             {:.2}, more than {MAX_FACTOR}; check the count, the unit ({unit}) and the tape, \
             and measure again",
            if ratio > 1.0 { ratio } else { 1.0 / ratio }
        );
    }
    Ok(target / ratio)
}

/// `text` (a config) with `[robot] KEY`'s value replaced by `value`, every other byte kept;
/// an error if the key is not written exactly once as `KEY = NUMBER` in the `[robot]` table
/// (or as `robot.KEY` before any table).
pub fn replace_robot_key(text: &str, key: &str, value: &str) -> anyhow::Result<String> {
    let mut table = String::new();
    let mut found = Vec::new();
    let mut at = 0;
    for line in text.split_inclusive('\n') {
        let start = at;
        at += line.len();
        let body = line.trim_start_matches('\u{feff}');
        let lead = line.len() - body.trim_start().len();
        let trimmed = body.trim();
        if trimmed.starts_with('[') {
            let header = trimmed.split('#').next().unwrap_or("").trim();
            table = header
                .trim_start_matches('[')
                .trim_end_matches(']')
                .trim()
                .to_string();
            continue;
        }
        let rest = &line[lead..];
        let name = if table == "robot" {
            key.to_string()
        } else if table.is_empty() {
            format!("robot.{key}")
        } else {
            continue;
        };
        let Some(after) = rest.strip_prefix(name.as_str()) else {
            continue;
        };
        let after_ws = after.trim_start_matches([' ', '\t']);
        let Some(value_part) = after_ws.strip_prefix('=') else {
            continue;
        };
        let value_ws = value_part.trim_start_matches([' ', '\t']);
        let value_start = start + lead + name.len() + (after.len() - value_ws.len());
        let len = value_ws
            .find(|c: char| c.is_whitespace() || c == '#')
            .unwrap_or(value_ws.len());
        found.push(value_start..value_start + len);
    }
    match found.as_slice() {
        [range] => {
            let old = &text[range.clone()];
            anyhow::ensure!(
                old.parse::<f64>().is_ok(),
                "[robot] {key} is written as `{old}`, not a plain number"
            );
            Ok(format!(
                "{}{value}{}",
                &text[..range.start],
                &text[range.end..]
            ))
        }
        [] => bail!("no `{key} = ...` line in the config's [robot] table"),
        _ => bail!("`{key}` is written more than once in the config's [robot] table"),
    }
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
    // As written (0.4, not 0.4000000059604645).
    let shortest = |v: f32| v.to_string().parse::<f64>().unwrap_or(f64::from(v));
    let (old, unit, action, done) = match args.measure {
        Measure::Step => (
            shortest(config.robot.step_m),
            "m",
            Action::Forward,
            Outcome::Moved,
        ),
        Measure::Turn => (
            shortest(config.robot.turn_deg),
            "degrees",
            Action::Left,
            Outcome::Turned,
        ),
    };
    let target = args.target.unwrap_or(match args.measure {
        Measure::Step => TRAINED_STEP_M,
        Measure::Turn => TRAINED_TURN_DEG,
    });
    anyhow::ensure!(
        target.is_finite() && target > 0.0,
        "--target {target}: a move must be a positive number of {unit}"
    );
    let count = args.count.unwrap_or(match args.measure {
        Measure::Step => 5,
        Measure::Turn => (360.0 / target).round().clamp(1.0, 50.0) as u32,
    });
    let _ = writeln!(
        std::io::stderr(),
        "driving {count} {} of {key} = {old} {unit}",
        if action == Action::Forward {
            "forward steps"
        } else {
            "left turns"
        }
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
    let commanded = old * f64::from(count);
    outln!(
        "commanded {commanded:.4} {unit}, odometry measured {odometry:.4} {unit} \
         (the robot is stopped and in Passive)"
    )?;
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
    let new = corrected(old, count, measured, target, unit)
        .map_err(|e| e.context("the config is unchanged"))?;
    let written = match args.measure {
        Measure::Step => format!("{new:.4}"),
        Measure::Turn => format!("{new:.2}"),
    };
    let path = &args.config;
    let text = vmsr_runtime::input::read_text(path, vmsr_runtime::input::TEXT_LIMIT, "a config")
        .with_context(|| format!("cannot read {}", path.display()))?;
    let new_text = replace_robot_key(&text, key, &written)
        .with_context(|| format!("{}: set [robot] {key} = {written} by hand", path.display()))?;
    let check = Config::parse(&new_text, path).with_context(|| {
        format!(
            "{}: {key} = {written} would make the config invalid; it is unchanged",
            path.display()
        )
    })?;
    let back = match args.measure {
        Measure::Step => f64::from(check.robot.step_m),
        Measure::Turn => f64::from(check.robot.turn_deg),
    };
    anyhow::ensure!(
        (back - written.parse::<f64>().unwrap_or(f64::NAN)).abs() < 1e-3,
        "{}: rewriting [robot] {key} did not take; set it to {written} by hand",
        path.display()
    );
    if args.dry_run {
        return outln!(
            "measured {measured} {unit}: [robot] {key} would be {written} (was {old}); \
             --dry-run: {} unchanged",
            path.display()
        );
    }
    rewrite(path, &new_text)?;
    outln!(
        "measured {measured} {unit}: [robot] {key} = {written} (was {old}) written to {}",
        path.display()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_value_changes() {
        let text = "# robot\nbackend = \"create2\"\n[robot]\nradius_m = 0.17 # r\n\
                    step_m   =  0.40   # one step\nturn_deg=30\n[create2]\nstep_m = 9\n";
        let out = replace_robot_key(text, "step_m", "0.3812").unwrap();
        assert_eq!(out, text.replace("0.40   #", "0.3812   #"));
        let out = replace_robot_key(text, "turn_deg", "31.50").unwrap();
        assert_eq!(out, text.replace("turn_deg=30", "turn_deg=31.50"));
        assert!(replace_robot_key("[robot]\nradius_m = 1\n", "step_m", "1").is_err());
        let twice = "[robot]\nstep_m = 1\n[robot]\nstep_m = 2\n";
        assert!(replace_robot_key(twice, "step_m", "1").is_err());
        let dotted = "robot.step_m = 0.4\r\n[camera]\n";
        assert_eq!(
            replace_robot_key(dotted, "step_m", "0.5").unwrap(),
            "robot.step_m = 0.5\r\n[camera]\n"
        );
    }

    #[test]
    fn wild_measurements_are_refused() {
        let new = corrected(0.4, 5, 2.2, 0.4, "m").unwrap();
        assert!((new - 0.4 * 2.0 / 2.2).abs() < 1e-12);
        // Calibrating again with the corrected value, which now goes 0.40 m, keeps it.
        let again = corrected(new, 5, 2.0, 0.4, "m").unwrap();
        assert!((again - new).abs() < 1e-12);
        for bad in [f64::NAN, f64::INFINITY, 0.0, -2.0, 0.9, 4.5] {
            assert!(corrected(0.4, 5, bad, 0.4, "m").is_err(), "{bad}");
        }
        assert!((corrected(30.0, 12, 360.0, 30.0, "degrees").unwrap() - 30.0).abs() < 1e-12);
    }
}
