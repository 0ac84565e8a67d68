//! What a solve returns: the plan, the cost-to-go of every step, the errors.

use super::input::DpInput;
use super::moves::{Next, best_move};
use super::stage::{Stage, lookup};
use crate::memory::MemoryError;
use crate::param::ParamError;
use serde::Serialize;

/// The solution of a DP run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DpSolution {
    /// One control per step (forward pass).
    pub controls: Vec<usize>,
    /// Fuel of the forward pass on the embedded model \[g\].
    pub fuel_g: f64,
    /// SOC after each step of the forward pass (embedded model).
    pub soc: Vec<f64>,
    /// J_0 at the initial SOC \[g\] (the optimum on the grid).
    pub cost_to_go_initial_g: f64,
    /// Grid points.
    pub soc_points: usize,
    /// State–control transitions evaluated.
    pub transitions: u64,
    /// Engine starts of the forward pass (from the initial engine state).
    pub engine_starts: usize,
    /// The cost-to-go of every step (for export and inspection).
    #[serde(skip)]
    pub cost_to_go: CostToGo,
}

impl DpSolution {
    /// ∂J₀/∂x at the initial SOC \[g per unit SOC\]: a central difference over
    /// two grid cells (one-sided at a window edge); `None` where J₀ is not
    /// finite on both sides.
    pub fn initial_gradient(&self, input: &DpInput) -> Option<f64> {
        let h = 2.0 * (input.soc_max - input.soc_min) / (self.soc_points - 1) as f64;
        let x0 = input.soc_initial;
        let (a, b) = ((x0 - h).max(input.soc_min), (x0 + h).min(input.soc_max));
        let gradient = (self.cost_to_go.at(0, b) - self.cost_to_go.at(0, a)) / (b - a);
        gradient.is_finite().then_some(gradient)
    }
}

/// J_k(x) of a solved DP: the grid, and per step the nodes and the feasible
/// interval of the boundary-line method.
#[derive(Debug, Clone, PartialEq)]
pub struct CostToGo {
    pub(super) stages: Vec<Stage>,
    /// With the engine state: J with the engine running (else empty).
    pub(super) stages_on: Vec<Stage>,
}

impl CostToGo {
    /// Steps N.
    pub fn n_steps(&self) -> usize {
        self.stages.len()
    }

    /// J_k(x) \[g\], the fuel from step k on at SOC x (∞ where the final
    /// window cannot be reached); with the engine state, the engine off.
    pub fn at(&self, k: usize, x: f64) -> f64 {
        lookup(&self.stages[k], x)
    }

    /// The DP has the engine state.
    pub fn has_engine_state(&self) -> bool {
        !self.stages_on.is_empty()
    }

    /// J_k(x) with the engine `running` before step k (the same as [`Self::at`]
    /// without the engine state).
    pub fn at_engine(&self, k: usize, x: f64, running: bool) -> f64 {
        match self.stages_on.get(k) {
            Some(stage) if running => lookup(stage, x),
            _ => lookup(&self.stages[k], x),
        }
    }

    /// The SOCs from which the final window can be reached at step k (empty
    /// when lo > hi).
    pub fn interval(&self, k: usize) -> (f64, f64) {
        (self.stages[k].lo, self.stages[k].hi)
    }

    /// The optimal control at step k from SOC x (the forward pass's
    /// minimisation against J_{k+1}), `None` where none reaches the final window.
    pub fn policy(&self, input: &DpInput, k: usize, x: f64) -> Option<usize> {
        self.policy_engine(input, k, x, false)
    }

    /// [`Self::policy`] with the engine `running` before step k.
    pub fn policy_engine(&self, input: &DpInput, k: usize, x: f64, running: bool) -> Option<usize> {
        let next = Next::at(&self.stages, &self.stages_on, k + 1, running);
        best_move(input, k, x, next).map(|m| m.1)
    }
}

/// A DP that cannot be solved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DpError {
    /// Bad input: the array or parameter and what was expected.
    #[error("DP input: {0}")]
    Input(#[from] ParamError),
    /// The cost-to-go would not fit the memory limit.
    #[error(transparent)]
    Memory(#[from] MemoryError),
    /// The final window cannot be reached from the initial SOC.
    #[error(
        "the final SOC window [{min:.4}, {max:.4}] cannot be reached from SOC {initial:.4}: from step {step} on only [{lo:.4}, {hi:.4}] can reach it"
    )]
    Unreachable {
        /// Initial SOC.
        initial: f64,
        /// Window.
        min: f64,
        /// Window.
        max: f64,
        /// First step whose feasible interval excludes the trajectory.
        step: usize,
        /// Its interval.
        lo: f64,
        /// Its interval.
        hi: f64,
    },
}
