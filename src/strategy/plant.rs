//! Plans made on the embedded model, measured on the plant: the plant (RC
//! branches, its own losses) ends a little off the embedded final SOC, so a
//! planner that aims at a final SOC (DP, the convex program) is corrected by
//! the plant's miss.

use super::{Problem, StrategyError};
use crate::sim;

/// Extra plans allowed to bring the plant's final SOC into the target window.
pub const PLANT_CORRECTIONS: usize = 3;

/// The final SOC of the plant replay of a plan.
pub fn plant_soc_final(problem: &Problem, controls: &[usize]) -> Result<f64, StrategyError> {
    Ok(sim::replay(
        &problem.vehicle,
        problem.powertrain.as_ref(),
        &problem.demands,
        controls,
        problem.soc_initial,
    )?
    .soc_final)
}

/// A plan corrected on the plant, with what the planner returned for it and
/// the number of plans made.
pub(crate) struct Corrected<T> {
    pub controls: Vec<usize>,
    pub extra: T,
    pub solves: usize,
}

/// Plans with `plan(shift)`, which aims the embedded final SOC at target +
/// shift and returns the controls, the embedded final SOC and anything else;
/// while the plant's final SOC misses the target window (at most
/// [`PLANT_CORRECTIONS`] times), plans again with the shift by which the
/// plant fell off the embedded model (plant ≈ embedded + offset: aim at
/// target − offset).
pub(crate) fn plan_on_plant<T>(
    problem: &Problem,
    mut plan: impl FnMut(f64) -> Result<(Vec<usize>, f64, T), StrategyError>,
) -> Result<Corrected<T>, StrategyError> {
    let (target, tol) = (problem.soc_target, problem.soc_tolerance);
    let mut shift = 0.0;
    let mut solves = 0;
    loop {
        let (controls, embedded_final, extra) = plan(shift)?;
        solves += 1;
        let plant_final = plant_soc_final(problem, &controls)?;
        if (plant_final - target).abs() <= tol || solves > PLANT_CORRECTIONS {
            return Ok(Corrected {
                controls,
                extra,
                solves,
            });
        }
        shift = embedded_final - plant_final;
    }
}
