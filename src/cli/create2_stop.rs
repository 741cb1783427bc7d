//! `vmsr create2 stop --port PORT`: stops the wheels and leaves the robot in Passive, for a
//! service manager to run after `vmsr run` ended in any way (`ExecStopPost=` in systemd). A
//! process killed by SIGKILL or the OOM killer cannot park the robot itself, and the Open
//! Interface has no watchdog: the wheels turn on at the last command until told otherwise.
//!
//! A serial line only says that bytes were written, so after the commands the robot is asked
//! for its mode and requested wheel speeds, and the output says which of three things
//! happened (see [`EXIT_STATUS`]).

use anyhow::Context;
use vmsr_runtime::create2::driver::{StopOutcome, STOP_CONFIRM_TIMEOUT};
use vmsr_runtime::create2::{stop_robot, SerialConnector};

/// The exit status, as `--help` shows it.
pub const EXIT_STATUS: &str = "\
Sends Drive Direct 0/0, Pause Stream and Start (to Passive), then asks the robot for its mode \
and requested wheel speeds (Query List 35, 41, 42), waiting up to 300 ms for the answer.

Output and exit status:
  0  `stop confirmed`: the robot answered Passive with both wheels at 0.
  0  `stop sent (...), not confirmed (no reply from the robot ...)`: the commands were written but the \
robot did not answer (off, asleep, unplugged). This is not a failure, so a service's \
ExecStopPost= does not fail because the robot is switched off; read the line to know.
  1  the port could not be opened or written, or the robot answered but is not in Passive \
with its wheels at 0.
";

#[derive(clap::Args)]
#[command(after_help = EXIT_STATUS)]
pub struct Args {
    /// Serial port of the robot (or the emulator's pty / link).
    #[arg(long)]
    pub port: String,
    /// The Create 2's baud rate: 115200 (its default) or 19200.
    #[arg(long, default_value_t = 115_200, value_parser = super::create2_probe::baud,
          allow_negative_numbers = true)]
    pub baud: u32,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let outcome = stop_robot(&mut SerialConnector::new(&args.port, args.baud))
        .with_context(|| format!("cannot stop the robot on {}", args.port))?;
    match outcome {
        o if o.confirmed() => outln!(
            "{}: stop confirmed: the robot answered Passive, wheels 0/0",
            args.port
        ),
        StopOutcome::NoReply { .. } => outln!(
            "{}: stop sent (Drive Direct 0/0, Start), not confirmed ({outcome}; waited {} ms)",
            args.port,
            STOP_CONFIRM_TIMEOUT.as_millis()
        ),
        StopOutcome::Answered { .. } => anyhow::bail!(
            "{}: stop sent, but the robot is not stopped: {outcome}",
            args.port
        ),
    }
}
