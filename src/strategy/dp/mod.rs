//! Dynamic programming over SOC: the global optimum of the discretised
//! problem, the benchmark the other strategies are judged against.
//!
//! The problem is the one-state problem of the stage table ([`DpInput`]):
//! per step k and control u a fuel rate and a battery terminal power (NaN
//! where infeasible); the battery moves the SOC x by the zero-RC model at x —
//! the component's step ([`ZeroRcStep`](crate::components::battery::ZeroRcStep)):
//! V = V_oc(x), R = R_dis(x) or R_chg(x), I = (V − √(V² − 4RP))/(2R) (2.37),
//! infeasible if the discriminant is negative, the current exceeds its
//! limits or the terminal voltage V − R·I leaves its window,
//! x_{k+1} = x − η·I·Δt_k/(3600·Q), η = η_c when charging, else 1/η_d (2.33) —
//! and must stay in \[SOC_min, SOC_max\] at every step and end in the final
//! window \[x_f,min, x_f,max\].
//!
//! **Backward recursion** on a uniform SOC grid, J_k(x) = min_u ṁ_f(k,u)·Δt_k +
//! J_{k+1}(x_{k+1}(x, u)), with J_{k+1} interpolated linearly.
//!
//! **Exact at the constraints: the boundary-line method** (Sundström,
//! Ambühl, Guzzella 2010). The SOCs from which the final window can be
//! reached are taken as an interval \[l_k, h_k\] per step (a grid point inside
//! it that is infeasible stays ∞: conservative, never optimistic); its ends
//! are found by bisection outward from the outermost feasible grid points,
//! with the cost of their own optimal moves, J_k(l_k) and J_k(h_k). The node
//! just outside each end carries the virtual value that puts (l_k, J_k(l_k))
//! or (h_k, J_k(h_k)) on its cell's line (`stage::Stage`), so interpolation over
//! the interval uses the boundary's exact cost, never a big-M penalty, and a
//! query outside the interval is infeasible. Step N−1 needs no interpolation:
//! x_N is checked against the final window itself, so a window narrower than
//! a grid cell works.
//!
//! **Forward pass**: from the initial SOC, each step re-minimises
//! ṁ_f·Δt + J_{k+1}(x_{k+1}) at the actual, off-grid SOC.
//!
//! **Parallel and deterministic**: each stage is computed over the grid in
//! chunks by a [`Crew`](crate::threads::Crew) of the caller's rayon pool, every grid point
//! independently; results do not depend on the thread count. The stage
//! kernel (`stage_kernel`) is hand-written AVX-512 where the CPU has it.
//! Memory: the cost-to-go of every step, N·M f64 per engine state
//! (1800 × 1001 × 8 B = 14 MiB for WLTC at 1001 points; 28 MiB with the
//! engine state), kept in [`DpSolution`] for export; [`memory_estimate_bytes`]
//! sizes it before a solve allocates it.
//!
//! **Refined stage grids, priced final SOC, engine state**: see
//! `StageGrid`, [`TerminalSetting`] and [`DpInput::engine_start_g`];
//! docs/dp.md explains them, docs/benchmarks.md gives their measurements.
//!
//! **On the plant**: [`Dp`] replays its plan; when the plant (RC branches)
//! misses the target window it re-solves with the final window shifted by the
//! measured plant − embedded offset.
//!
//! **Files**, in the order of a solve: `input.rs` (the problem and its
//! checks), `strategy.rs` (DP as a strategy: parameters, final-SOC price,
//! plant correction), `solve.rs` (the backward recursion and the forward
//! pass), `grid.rs` (the stage grids), `moves.rs` (one SOC's moves: battery
//! current, next SOC, best move, the interval's ends), `kernel.rs` (the stage
//! kernel, portable and AVX2/AVX-512), `stage.rs` (J_k and its
//! interpolation), `solution.rs` (what a solve returns), `tests.rs`.

mod grid;
mod input;
mod kernel;
mod moves;
mod solution;
mod solve;
mod stage;
mod strategy;
#[cfg(test)]
mod tests;

pub use input::{DpInput, TerminalCost};
pub use solution::{CostToGo, DpError, DpSolution};
pub use solve::{MAX_SOC_POINTS, describe_solve, memory_estimate_bytes, solve, solve_within};
pub use strategy::{Dp, DpParams, TerminalSetting, marginal_soc_value};
