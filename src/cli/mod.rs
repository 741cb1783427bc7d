//! One file per subcommand: argument struct and `run`. The robot's commands are always built;
//! the laboratory's only with the `lab` feature (the default).

pub mod arg;
pub(crate) mod backend;
pub mod bench_tick;
pub mod check_models;
pub mod create2_probe;
pub mod create2_stop;
pub mod goto;
pub mod output;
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
