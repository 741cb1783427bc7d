//! `vmsr`: thin command-line front end over the runtime and the laboratory. Each subcommand
//! lives in `cli/`. Built with `--no-default-features` it is the robot binary: run, goto,
//! report, check-models, camera snap, bench tick and create2 probe, over `vmsr-runtime` alone.

use clap::{Parser, Subcommand};
use std::io::Write;
use std::process::ExitCode;

mod cli;

#[derive(Parser)]
#[command(
    name = "vmsr",
    version,
    about = "Visuomotor subroutines on a small robot: runtime, simulator, tools"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    #[cfg(feature = "lab")]
    /// Explore a building with the shipped subroutines (the main job).
    Explore(cli::explore::Args),
    /// Run the control loop on the config's backend: a Create 2, the emulator, the simulator.
    Run(cli::run::Args),
    /// Drive to a point (x ahead, y left of the start) or into an area with a goal policy.
    Goto(cli::goto::Args),
    /// Draw a run folder's picture (track, subroutines, affordances, battery) from its log.
    Report(cli::report::Args),
    /// Feed a run's recorded frames through other models: where their decisions differ.
    Replay(cli::replay::Args),
    /// Record random interaction on the configured base, as a dataset for the inverse model.
    #[command(subcommand)]
    Record(cli::record::Command),
    #[cfg(feature = "lab")]
    /// Pseudo-label a video or a walks dataset with the inverse model.
    Label(cli::label::Args),
    /// Load each model, check its contract, print it and its single-thread latency.
    CheckModels(cli::check_models::Args),
    /// Look at the configured camera as the models would (for mounting it).
    #[command(subcommand)]
    Camera(cli::camera::Command),
    #[cfg(feature = "lab")]
    /// Make datasets for the training tools.
    #[command(subcommand)]
    Dataset(cli::dataset::Command),
    #[cfg(feature = "lab")]
    /// Evaluations (the paper's Table 1; goal-task success rates).
    #[command(subcommand)]
    Eval(cli::eval::Command),
    #[cfg(feature = "lab")]
    /// Look at the simulator.
    #[command(subcommand)]
    Sim(cli::sim::Command),
    /// Benchmarks.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// The iRobot Create 2 over its serial Open Interface.
    #[command(subcommand)]
    Create2(Create2Command),
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Per-tick latency of preprocess + affordance + subroutine step, one thread.
    Tick(cli::bench_tick::Args),
    #[cfg(feature = "lab")]
    /// Renderer throughput, one thread.
    Sim(cli::bench_sim::Args),
    #[cfg(feature = "lab")]
    /// Create 2 stream parser throughput; `--soak-s` audits every frame against the emulator.
    Create2(cli::bench_create2::Args),
    #[cfg(feature = "lab")]
    /// Goal-task environment steps per second (PointGoal / AreaGoal), one thread.
    Env(cli::bench_env::Args),
}

#[derive(Subcommand)]
enum Create2Command {
    #[cfg(feature = "lab")]
    /// Emulate a Create 2 on a pseudo-terminal (prints its path; runs until Ctrl-C or SIGTERM).
    Emulate(Box<cli::create2_emulate::Args>),
    /// Print what a Create 2 reports (mode, battery, bumpers, cliffs, encoders) as JSON lines.
    Probe(cli::create2_probe::Args),
    /// Stop the wheels and leave the robot in Passive (run it after any exit of `vmsr run`).
    Stop(cli::create2_stop::Args),
    /// Drive the robot from the keyboard, one discrete action a key, sensors shown after each.
    Drive(cli::create2_drive::Args),
    /// Measure the real step or turn against a tape mark and correct step_m / turn_deg.
    Calibrate(cli::create2_calibrate::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let done = |r: anyhow::Result<()>| r.map(|()| ExitCode::from(cli::exit::SUCCESS));
    let result = catch_stop_signals(&cli.command).and_then(|()| match cli.command {
        #[cfg(feature = "lab")]
        Command::Explore(args) => done(cli::explore::run(args)),
        Command::Run(args) => done(cli::run::run(args)),
        Command::Goto(args) => cli::goto::run(args),
        Command::Report(args) => done(cli::report::run(args)),
        Command::Replay(args) => done(cli::replay::run(args)),
        Command::Record(cmd) => done(cli::record::run(cmd)),
        #[cfg(feature = "lab")]
        Command::Label(args) => done(cli::label::run(args)),
        Command::CheckModels(args) => done(cli::check_models::run(args)),
        Command::Camera(cmd) => done(cli::camera::run(cmd)),
        #[cfg(feature = "lab")]
        Command::Dataset(cmd) => done(cli::dataset::run(cmd)),
        #[cfg(feature = "lab")]
        Command::Eval(cmd) => done(cli::eval::run(cmd)),
        #[cfg(feature = "lab")]
        Command::Sim(cmd) => done(cli::sim::run(cmd)),
        Command::Bench(BenchCommand::Tick(args)) => done(cli::bench_tick::run(args)),
        #[cfg(feature = "lab")]
        Command::Bench(BenchCommand::Sim(args)) => done(cli::bench_sim::run(args)),
        #[cfg(feature = "lab")]
        Command::Bench(BenchCommand::Create2(args)) => done(cli::bench_create2::run(args)),
        #[cfg(feature = "lab")]
        Command::Bench(BenchCommand::Env(args)) => done(cli::bench_env::run(args)),
        #[cfg(feature = "lab")]
        Command::Create2(Create2Command::Emulate(args)) => done(cli::create2_emulate::run(*args)),
        Command::Create2(Create2Command::Probe(args)) => done(cli::create2_probe::run(args)),
        Command::Create2(Create2Command::Stop(args)) => done(cli::create2_stop::run(args)),
        Command::Create2(Create2Command::Drive(args)) => done(cli::create2_drive::run(args)),
        Command::Create2(Create2Command::Calibrate(args)) => {
            done(cli::create2_calibrate::run(args))
        }
    });
    match result {
        Ok(code) => code,
        Err(e) => {
            // A stop signal, the robot's stop button or a low battery is a requested, safe
            // stop, not an error (a safety stop is one: someone must look at the robot).
            let stopped = cli::exit::ended(&e).is_some_and(|end| {
                matches!(
                    end.cut,
                    cli::exit::Cut::Signal(_) | cli::exit::Cut::LowBattery | cli::exit::Cut::Button
                )
            });
            let prefix = if stopped { "" } else { "error: " };
            // Not eprintln!: a closed standard error must not turn a refusal into a panic.
            let _ = writeln!(std::io::stderr(), "{prefix}{}", message(&e));
            ExitCode::from(cli::exit::status_of(&e))
        }
    }
}

/// The commands that run until they are done or told to stop catch SIGINT and SIGTERM, so
/// that they stop the wheels, leave the robot in Passive and exit 130 or 143 (the emulator:
/// 0); the others keep the default, which ends the process at once.
fn catch_stop_signals(command: &Command) -> anyhow::Result<()> {
    match command {
        Command::Run(_)
        | Command::Goto(_)
        | Command::Record(_)
        | Command::Create2(
            Create2Command::Probe(_) | Create2Command::Drive(_) | Create2Command::Calibrate(_),
        ) => cli::exit::catch_stop_signals(),
        #[cfg(feature = "lab")]
        Command::Create2(Create2Command::Emulate(_)) => cli::exit::catch_stop_signals(),
        _ => Ok(()),
    }
}

/// An error and its causes, each said once: a cause whose text is already in the message (a
/// library error that prints its own source) is not repeated.
fn message(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.contains(text.as_str()) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}
