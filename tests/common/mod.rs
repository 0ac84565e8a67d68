//! Shared by the integration tests (not every test file uses every item).
#![allow(dead_code)]

use std::ffi::OsStr;

use assert_cmd::Command;
use hevopt::cycle::DriveCycle;
use hevopt::strategy::{Problem, ProblemError, ProblemOptions};
use hevopt::vehicle::Vehicle;

/// The problem of a preset vehicle on a built-in cycle, default options.
pub fn problem(vehicle: &str, cycle: &str) -> Result<Problem, ProblemError> {
    Problem::new(
        Vehicle::preset(vehicle).unwrap(),
        DriveCycle::builtin(cycle).unwrap(),
        ProblemOptions::default(),
    )
}

/// Every hybrid preset × standard cycle it can follow (the prius cannot
/// follow US06: the benchmark's "cannot follow"), with its problem.
pub fn feasible_hybrid_problems() -> Vec<(&'static str, &'static str, Problem)> {
    let mut out = Vec::new();
    for vehicle in hevopt::vehicle::HYBRID_PRESETS {
        for cycle in hevopt::cycle::BUILTIN_NAMES {
            match problem(vehicle, cycle) {
                Ok(p) => out.push((vehicle, cycle, p)),
                Err(ProblemError::CannotFollow { .. }) if cycle == "us06" && vehicle == "prius" => {
                }
                Err(e) => panic!("{vehicle}/{cycle}: {e}"),
            }
        }
    }
    out
}

/// The `hevopt` binary of this build.
pub fn hevopt() -> Command {
    Command::cargo_bin("hevopt").unwrap()
}

/// Runs `hevopt` with `args`, requires success and parses stdout as JSON.
pub fn json_of<S: AsRef<OsStr>>(args: impl IntoIterator<Item = S>) -> serde_json::Value {
    let out = hevopt()
        .args(args)
        .assert()
        .success()
        .get_output()
        .stdout
        .clone();
    serde_json::from_slice(&out).unwrap()
}
