//! `vmsr create2 stop --port PORT`: stops the wheels and leaves the robot in Passive, for a
//! service manager to run after `vmsr run` ended in any way (`ExecStopPost=` in systemd). A
//! process killed by SIGKILL or the OOM killer cannot park the robot itself, and the Open
//! Interface has no watchdog: the wheels turn on at the last command until told otherwise.

use anyhow::Context;
use vmsr_runtime::create2::{stop_robot, SerialConnector};

#[derive(clap::Args)]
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
    stop_robot(&mut SerialConnector::new(&args.port, args.baud))
        .with_context(|| format!("cannot stop the robot on {}", args.port))?;
    println!("{}: wheels stopped, robot in Passive", args.port);
    Ok(())
}
