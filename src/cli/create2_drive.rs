//! `vmsr create2 drive --config FILE`: drives the Create 2 from the keyboard, one discrete
//! action a key, through the same driver [`Base`] the run loop uses, so with the same safety
//! rules (a bump or cliff backs off, a cliff on three actions in a row or a wheel drop is a
//! safety stop, the robot kept in Safe mode). After each key it prints what the robot's
//! sensors say: bumps, cliffs, wheel drops, battery, mode and the odometry pose.
//!
//! Keys: `w` or Up forward one step, `a` or Left turn left, `d` or Right turn right, `s` or
//! Down stay, space stop the wheels, `q` (or Esc, Ctrl-D) quit. On a terminal the keys are
//! read one by one without Enter (`stty -icanon -echo`, restored on the way out); from a pipe
//! or a file every byte is a key (newlines ignored), so a session can be scripted. The wheels
//! are stopped and the robot left in Passive on quit, at the end of input, on SIGINT or
//! SIGTERM (exit 130 / 143), and on any error; a safety stop exits 4.

use super::exit::{self, Cut, Ended};
use anyhow::Context;
use std::io::{IsTerminal, Read};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;
use vmsr_runtime::action::Action;
use vmsr_runtime::config::Config;
use vmsr_runtime::create2::{Create2, DriverError, SerialConnector};
use vmsr_runtime::hal::{self, Base};
use vmsr_runtime::pose::Pose;

/// The keys, as `--help` shows them.
pub const KEYS: &str = "\
Keys (one discrete action each, as the run loop executes them):
  w, Up     forward one step ([robot] step_m)
  a, Left   turn left ([robot] turn_deg)
  d, Right  turn right
  s, Down   stay (wheels 0/0, the cliff rule still counts)
  space     stop the wheels
  q, Esc    quit (also Ctrl-D, or the end of piped input)
On a terminal the keys act without Enter; from a pipe every byte is a key (newlines ignored).
The wheels are stopped and the robot left in Passive however the command ends.
";

#[derive(clap::Args)]
#[command(after_help = format!("{KEYS}\n{}", exit::after_help()))]
pub struct Args {
    /// The robot's config: `backend = "create2"`, `[create2] port` (a serial port, or the link
    /// of `vmsr create2 emulate --link`), `[robot] step_m` and `turn_deg`.
    #[arg(long)]
    pub config: PathBuf,
}

/// What a key asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Key {
    Act(Action),
    Stop,
    Quit,
}

/// Turns the bytes of standard input into keys, escape sequences (arrows) included.
#[derive(Default)]
pub struct KeyDecoder {
    escape: Vec<u8>,
}

impl KeyDecoder {
    /// The key `byte` completes, if any (an Esc waits for the next byte or [`Self::flush`]).
    pub fn feed(&mut self, byte: u8) -> Option<Key> {
        if !self.escape.is_empty() {
            self.escape.push(byte);
            return match self.escape.as_slice() {
                [0x1b, b'['] | [0x1b, b'O'] => None,
                [0x1b, _, b'A'] => self.done(Some(Key::Act(Action::Forward))),
                [0x1b, _, b'B'] => self.done(Some(Key::Act(Action::Stay))),
                [0x1b, _, b'C'] => self.done(Some(Key::Act(Action::Right))),
                [0x1b, _, b'D'] => self.done(Some(Key::Act(Action::Left))),
                // Esc followed by something else: quit (Esc alone), the rest dropped.
                [0x1b, x] if *x != b'[' && *x != b'O' => self.done(Some(Key::Quit)),
                _ => self.done(None),
            };
        }
        match byte {
            b'w' | b'W' => Some(Key::Act(Action::Forward)),
            b'a' | b'A' => Some(Key::Act(Action::Left)),
            b'd' | b'D' => Some(Key::Act(Action::Right)),
            b's' | b'S' => Some(Key::Act(Action::Stay)),
            b' ' => Some(Key::Stop),
            b'q' | b'Q' | 0x03 | 0x04 => Some(Key::Quit),
            0x1b => {
                self.escape.push(byte);
                None
            }
            _ => None,
        }
    }

    /// A pause after a lone Esc: it was the Esc key.
    pub fn flush(&mut self) -> Option<Key> {
        if self.escape == [0x1b] {
            return self.done(Some(Key::Quit));
        }
        None
    }

    fn done(&mut self, key: Option<Key>) -> Option<Key> {
        self.escape.clear();
        key
    }
}

/// The terminal of standard input in key-at-a-time mode while alive (`stty -icanon -echo`:
/// Ctrl-C still sends SIGINT), its previous settings restored on drop.
pub struct KeyMode {
    saved: Option<String>,
}

impl KeyMode {
    /// Key-at-a-time on a terminal; nothing for a pipe or a file.
    pub fn enter() -> KeyMode {
        if !std::io::stdin().is_terminal() {
            return KeyMode { saved: None };
        }
        let saved = stty(&["-g"]).filter(|s| !s.is_empty());
        if saved.is_some() && stty(&["-icanon", "-echo", "min", "1", "time", "0"]).is_none() {
            return KeyMode { saved: None };
        }
        KeyMode { saved }
    }
}

impl Drop for KeyMode {
    fn drop(&mut self) {
        if let Some(saved) = self.saved.take() {
            let _ = stty(&[&saved]);
        }
    }
}

/// Runs `stty ARGS` on standard input's terminal; its output, or None if it failed.
fn stty(args: &[&str]) -> Option<String> {
    let out = std::process::Command::new("stty")
        .args(args)
        .stdin(std::process::Stdio::inherit())
        .stderr(std::process::Stdio::null())
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// Standard input's bytes, read on their own thread (a blocking read cannot be woken by a
/// signal), as keys; the channel closes at the end of input.
pub fn spawn_key_reader() -> mpsc::Receiver<Key> {
    let (tx, rx) = mpsc::channel();
    let terminal = std::io::stdin().is_terminal();
    std::thread::spawn(move || {
        let mut decoder = KeyDecoder::default();
        let mut stdin = std::io::stdin().lock();
        let mut buf = [0u8; 64];
        loop {
            let n = match stdin.read(&mut buf) {
                Ok(0) | Err(_) => break,
                Ok(n) => n,
            };
            for &byte in &buf[..n] {
                if let Some(key) = decoder.feed(byte) {
                    if tx.send(key).is_err() {
                        return;
                    }
                }
            }
            // A terminal sends an arrow's bytes at once, so an Esc that ends a read is the
            // Esc key; a pipe may cut a sequence anywhere.
            if terminal {
                if let Some(key) = decoder.flush() {
                    let _ = tx.send(key);
                }
            }
        }
        if let Some(key) = decoder.flush() {
            let _ = tx.send(key);
        }
    });
    rx
}

/// The config a command that drives a Create 2 by hand needs, and its robot connected (Safe
/// mode, stream on, SIGINT / SIGTERM raising its interrupt flag; the caller catches them).
pub(crate) fn connect(config_path: &Path) -> anyhow::Result<(Config, Create2<SerialConnector>)> {
    let config = Config::load(config_path)?;
    let k = config.create2.as_ref().with_context(|| {
        format!(
            "{}: driving by hand needs backend = \"create2\" and a [create2] section",
            config_path.display()
        )
    })?;
    anyhow::ensure!(
        matches!(config.backend, vmsr_runtime::config::Backend::Create2),
        "{}: driving by hand needs backend = \"create2\"",
        config_path.display()
    );
    anyhow::ensure!(
        !k.is_emulator(),
        "{}: [create2] port = \"emulator\" is not supported here; run `vmsr create2 emulate \
         --link PATH` and set port to that PATH",
        config_path.display()
    );
    let settings = k.driver_settings(&config.robot);
    let what = format!("connecting to the Create 2 on {}", k.port);
    let robot = Create2::connect(
        SerialConnector::new(&k.port, k.baud),
        settings,
        Pose::default(),
    )
    .map_err(
        |e| match Cut::classify(exit::stop_signal(), hal::Error::kind(&e)) {
            Cut::Error => anyhow::Error::new(e).context(what),
            cut => Ended::with(cut, &format!("{what}: {e}"), "the wheels never moved").into(),
        },
    )?;
    exit::raise_on_stop(robot.interrupt_flag())?;
    Ok((config, robot))
}

/// One line of what the robot reports: mode, bumps, cliffs, wheel drops, battery, pose.
pub(crate) fn sensor_line(robot: &Create2<SerialConnector>) -> String {
    let s = robot.sensors();
    let flag = |v: Option<bool>, name: &'static str| match v {
        Some(true) => name,
        Some(false) => "-",
        None => "?",
    };
    let cliffs = s.cliffs().map_or_else(
        || "?".to_string(),
        |c| {
            ["L", "FL", "FR", "R"]
                .iter()
                .zip(c)
                .filter(|(_, on)| *on)
                .map(|(n, _)| *n)
                .collect::<Vec<_>>()
                .join(",")
        },
    );
    let cliffs = if cliffs.is_empty() {
        "-".into()
    } else {
        cliffs
    };
    let battery = match robot.battery() {
        Some(b) => format!(
            "{}{}/{} mAh{}",
            b.percent.map_or(String::new(), |p| format!("{p:.0}% ")),
            b.charge_mah,
            b.capacity_mah,
            b.voltage_mv.map_or(String::new(), |v| format!(
                " {:.2} V",
                f64::from(v) / 1000.0
            ))
        ),
        None => "?".into(),
    };
    let pose = Base::pose(robot).unwrap_or_default();
    format!(
        "mode {}  bumps {}/{}  cliffs {cliffs}  wheel drops {}/{}  battery {battery}  \
         pose x={:.3} m y={:.3} m heading={:.1} deg",
        robot.mode().map_or("?".into(), |m| m.to_string()),
        flag(s.bump_left(), "L"),
        flag(s.bump_right(), "R"),
        flag(s.wheel_drop_left(), "L"),
        flag(s.wheel_drop_right(), "R"),
        pose.x,
        pose.y,
        pose.heading.to_degrees(),
    )
}

/// Parks the robot (wheels 0/0, Passive) after `error`, and says how the command ended.
pub(crate) fn ended_by(robot: Create2<SerialConnector>, error: DriverError) -> anyhow::Error {
    let kind = hal::Error::kind(&error);
    let left = match robot.close() {
        Ok(()) => "wheels stopped, the robot left in Passive".to_string(),
        Err(e) => format!("parking the robot failed too: {e}; run `vmsr create2 stop`"),
    };
    Ended::of(kind, &error, &left).into()
}

/// Parks the robot after a stop signal.
pub(crate) fn signalled(robot: Create2<SerialConnector>, signal: i32) -> anyhow::Error {
    let left = match robot.close() {
        Ok(()) => "wheels stopped, the robot left in Passive".to_string(),
        Err(e) => format!("parking the robot failed: {e}; run `vmsr create2 stop`"),
    };
    Ended::with(Cut::Signal(signal), &"", &left).into()
}

fn action_name(action: Action) -> &'static str {
    match action {
        Action::Forward => "forward",
        Action::Left => "left",
        Action::Right => "right",
        Action::Stay => "stay",
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let (_config, mut robot) = connect(&args.config)?;
    let mode = KeyMode::enter();
    let keys = spawn_key_reader();
    // Not eprintln!: a closed standard error must not panic with the wheels under way.
    let keys_help: String = KEYS.lines().take(7).map(|l| format!("{l}\n")).collect();
    let _ = std::io::Write::write_all(&mut std::io::stderr(), keys_help.as_bytes());
    outln!("ready  {}", sensor_line(&robot))?;
    let end = loop {
        if let Some(signal) = exit::stop_signal() {
            drop(mode);
            return Err(signalled(robot, signal));
        }
        let key = match keys.recv_timeout(Duration::from_millis(50)) {
            Ok(key) => key,
            Err(mpsc::RecvTimeoutError::Timeout) => continue,
            Err(mpsc::RecvTimeoutError::Disconnected) => break "end of input",
        };
        let result = match key {
            Key::Quit => break "quit",
            Key::Stop => robot.stop().map(|()| "stop: wheels 0/0".to_string()),
            Key::Act(action) => robot
                .execute(action)
                .map(|o| format!("{}: {}", action_name(action), outcome_name(o))),
        };
        match result {
            Ok(what) => {
                if let Err(e) = outln!("{what}  {}", sensor_line(&robot)) {
                    drop(mode);
                    let _ = robot.close();
                    return Err(e);
                }
            }
            Err(e) => {
                drop(mode);
                return Err(ended_by(robot, e));
            }
        }
    };
    drop(mode);
    robot
        .close()
        .context("stopping the robot and leaving it in Passive")?;
    outln!("{end}: wheels stopped, the robot left in Passive")
}

fn outcome_name(outcome: hal::Outcome) -> &'static str {
    match outcome {
        hal::Outcome::Stayed => "stayed",
        hal::Outcome::Turned => "turned",
        hal::Outcome::Moved => "moved",
        hal::Outcome::Collided => "collided",
        hal::Outcome::Bumper => "bumper hit, backed off",
        hal::Outcome::Cliff => "cliff or wheel drop sensed, stopped and backed off",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn letters_arrows_and_esc_make_keys() {
        let mut d = KeyDecoder::default();
        let keys: Vec<Key> = b"w\nad s q\x1b[A\x1b[D\x1b[C\x1b[B"
            .iter()
            .filter_map(|&b| d.feed(b))
            .collect();
        use Action::*;
        assert_eq!(
            keys,
            [
                Key::Act(Forward),
                Key::Act(Left),
                Key::Act(Right),
                Key::Stop,
                Key::Act(Stay),
                Key::Stop,
                Key::Quit,
                Key::Act(Forward),
                Key::Act(Left),
                Key::Act(Right),
                Key::Act(Stay),
            ]
        );
        assert_eq!(d.feed(0x1b), None);
        assert_eq!(d.flush(), Some(Key::Quit));
        assert_eq!(d.flush(), None);
    }
}
