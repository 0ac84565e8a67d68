//! Shared by the integration tests.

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
/// follow US06: README "cannot follow"), with its problem.
#[allow(dead_code)] // not every test file uses it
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
