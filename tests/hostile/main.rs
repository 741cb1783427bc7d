//! Hostile input, run as a user would run it: every case starts the `vmsr` binary as a child
//! under a 4 GB address-space limit (a robot computer's size) and a time limit, and checks that
//! it refused cleanly: exit status 1 (2 for a usage error), an `error:` line naming what was
//! wrong, no panic, no abort, no hang, and no file destroyed or left half-written. One module per
//! area; the rules are in the README, "Hostile input".

mod cli;
mod data;
mod files;
mod harness;
#[path = "../support/hil.rs"]
mod hil;
mod outputs;
mod robot;
