//! One file per subcommand: argument struct and `run`. The robot's commands are always built;
//! the laboratory's only with the `lab` feature (the default).

/// `println!` that returns an error instead of panicking when standard output is gone (a
/// closed pipe: `vmsr sim list | head -1`); used with `?`. Defined before the modules, so
/// every command's file sees it.
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::cli::stdout_line(format_args!($($arg)*))
    };
}

/// Writes one line to standard output; a failure (a closed pipe) is an error, not a panic.
pub(crate) fn stdout_line(args: std::fmt::Arguments) -> anyhow::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    out.write_fmt(args)
        .and_then(|()| out.write_all(b"\n"))
        .map_err(|e| anyhow::anyhow!("cannot write to standard output: {e}"))
}

pub mod arg;
pub(crate) mod backend;
pub mod bench_tick;
pub mod camera;
pub mod check_models;
pub mod create2_calibrate;
pub mod create2_drive;
pub mod create2_probe;
pub mod create2_stop;
pub mod exit;
pub mod goto;
pub mod output;
pub(crate) mod progress;
pub mod record;
pub mod replay;
pub mod report;
pub mod run;

#[cfg(feature = "lab")]
pub mod bench_create2;
#[cfg(feature = "lab")]
pub mod bench_env;
#[cfg(feature = "lab")]
pub mod bench_sim;
#[cfg(feature = "lab")]
pub mod create2_emulate;
#[cfg(feature = "lab")]
pub mod dataset;
#[cfg(feature = "lab")]
pub mod eval;
#[cfg(feature = "lab")]
pub mod eval_goto;
#[cfg(feature = "lab")]
pub mod explore;
#[cfg(feature = "lab")]
pub mod label;
#[cfg(feature = "lab")]
pub mod sim;
#[cfg(feature = "lab")]
pub mod video;
