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

/// The last plan's embedded final SOC (what the planner aimed at) and the
/// plant's.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Miss {
    pub embedded_final: f64,
    pub plant_final: f64,
}

/// Plans with `plan(miss)` — `None` first, then the previous plan's
/// [`Miss`] — which returns the controls, its embedded final SOC and anything
/// else; plans again while the plant's final SOC misses the target window,
/// at most [`PLANT_CORRECTIONS`] times. A planner aims the embedded final SOC
/// at target − (plant − embedded): plant ≈ embedded + offset.
pub(crate) fn plan_on_plant<T>(
    problem: &Problem,
    mut plan: impl FnMut(Option<Miss>) -> Result<(Vec<usize>, f64, T), StrategyError>,
) -> Result<Corrected<T>, StrategyError> {
    let (target, tol) = (problem.soc_target, problem.soc_tolerance);
    let mut miss = None;
    let mut solves = 0;
    loop {
        let (controls, embedded_final, extra) = plan(miss)?;
        solves += 1;
        let plant_final = plant_soc_final(problem, &controls)?;
        if (plant_final - target).abs() <= tol || solves > PLANT_CORRECTIONS {
            return Ok(Corrected {
                controls,
                extra,
                solves,
            });
        }
        miss = Some(Miss {
            embedded_final,
            plant_final,
        });
    }
}
