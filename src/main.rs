//! `vmsr`: thin command-line front end over the runtime and the laboratory. Each subcommand
//! lives in `cli/`. Built with `--no-default-features` it is the robot binary: run, goto,
//! check-models, bench tick and create2 probe, over `vmsr-runtime` alone.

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
    /// Drive to a point (x ahead, y left of the start) with a PointGoal meta-controller.
    Goto(cli::goto::Args),
    #[cfg(feature = "lab")]
    /// Pseudo-label a video or a walks dataset with the inverse model.
    Label(cli::label::Args),
    /// Load each model, check its contract, print it and its single-thread latency.
    CheckModels(cli::check_models::Args),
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
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let done = |r: anyhow::Result<()>| r.map(|()| ExitCode::SUCCESS);
    let result = match cli.command {
        #[cfg(feature = "lab")]
        Command::Explore(args) => done(cli::explore::run(args)),
        Command::Run(args) => done(cli::run::run(args)),
        Command::Goto(args) => cli::goto::run(args),
        #[cfg(feature = "lab")]
        Command::Label(args) => done(cli::label::run(args)),
        Command::CheckModels(args) => done(cli::check_models::run(args)),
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
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            // Not eprintln!: a closed standard error must not turn a refusal into a panic.
            let _ = writeln!(std::io::stderr(), "error: {}", message(&e));
            ExitCode::FAILURE
        }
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
