//! One file per subcommand: argument struct and `run`.

pub(crate) mod backend;
pub mod bench_create2;
pub mod bench_env;
pub mod bench_sim;
pub mod bench_tick;
pub mod check_models;
pub mod create2_emulate;
pub mod create2_probe;
pub mod dataset;
pub mod eval;
pub mod eval_goto;
pub mod explore;
pub mod goto;
pub mod label;
pub mod run;
pub mod sim;
