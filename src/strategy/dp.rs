//! Dynamic programming over SOC: the global optimum of the discretised
//! problem, the benchmark the other strategies are judged against.
//!
//! The problem is the one-state problem of the stage table ([`DpInput`]):
//! per step k and control u a fuel rate and a battery terminal power (NaN
//! where infeasible); the battery moves the SOC x by the zero-RC model at x —
//! V = V_oc(x), R = R_dis(x) or R_chg(x), I = (V − √(V² − 4RP))/(2R),
//! infeasible if the discriminant is negative or the current exceeds its
//! limits, x_{k+1} = x − η·I·Δt_k/(3600·Q), η = η_c when charging, else 1 —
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
//! or (h_k, J_k(h_k)) on its cell's line ([`Stage`]), so interpolation over
//! the interval uses the boundary's exact cost, never a big-M penalty, and a
//! query outside the interval is infeasible. Step N−1 needs no interpolation:
//! x_N is checked against the final window itself, so a window narrower than
//! a grid cell works.
//!
//! **Forward pass**: from the initial SOC, each step re-minimises
//! ṁ_f·Δt + J_{k+1}(x_{k+1}) at the actual, off-grid SOC.
//!
//! **Parallel and deterministic**: each stage is computed over the grid in
//! chunks by a [`Crew`] of the caller's rayon pool, every grid point
//! independently; results do not depend on the thread count. The stage
//! kernel (`stage_kernel`) is hand-written AVX-512 where the CPU has it.
//! Memory: the cost-to-go of every step, N·M f64 per engine state
//! (1800 × 1001 × 8 B = 14 MiB for WLTC at 1001 points; 28 MiB with the
//! engine state), kept in [`DpSolution`] for export.
//!
//! **Refined stage grids, priced final SOC, engine state**: see
//! `StageGrid`, [`TerminalSetting`] and [`DpInput::engine_start_g`]; the
//! README's *Dynamic programming* section gives the measurements behind them.
//!
//! **On the plant**: [`Dp`] replays its plan; when the plant (RC branches)
//! misses the target window it re-solves with the final window shifted by the
//! measured plant − embedded offset.

use crate::threads::Crew;
use serde::Serialize;

use super::{Observer, Plan, Problem, Strategy, StrategyError};
use crate::memory::{MemoryError, MemoryLimit};

/// The one-state DP problem (the arrays of `hevopt problem export`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DpInput {
    /// Δt_k \[s\].
    pub dt_s: Vec<f64>,
    /// Controls per step U.
    pub n_controls: usize,
    /// ṁ_f\[k·U + u\] \[g/s\], NaN where infeasible.
    pub fuel_g_per_s: Vec<f64>,
    /// P_batt\[k·U + u\] \[W\], positive = discharge, NaN where infeasible.
    pub battery_power_w: Vec<f64>,
    /// SOC axis of the battery tables.
    pub soc_axis: Vec<f64>,
    /// V_oc(SOC) \[V\].
    pub voc_v: Vec<f64>,
    /// R when discharging \[Ω\].
    pub r_discharge_ohm: Vec<f64>,
    /// R when charging \[Ω\].
    pub r_charge_ohm: Vec<f64>,
    /// Q \[Ah\].
    pub capacity_ah: f64,
    /// η_c.
    pub coulombic_efficiency_charge: f64,
    /// Discharge current limit \[A\].
    pub current_max_discharge_a: f64,
    /// Charge current limit (magnitude) \[A\].
    pub current_max_charge_a: f64,
    /// SOC window.
    pub soc_min: f64,
    /// SOC window.
    pub soc_max: f64,
    /// Initial SOC.
    pub soc_initial: f64,
    /// Final window.
    pub soc_final_min: f64,
    /// Final window.
    pub soc_final_max: f64,
    /// Terminal cost on the final SOC inside the final window (zero by default).
    pub terminal: TerminalCost,
    /// Engine running under control u at step k, \[k·U + u\] (empty: no engine
    /// state).
    pub engine_on: Vec<bool>,
    /// Equivalent fuel charged per engine start \[g\]; above zero (with
    /// `engine_on`) the DP has the engine state as a second state.
    pub engine_start_g: f64,
    /// The engine runs before the first step.
    pub engine_on_initial: bool,
}

/// A terminal cost on the final SOC x_N, in equivalent fuel \[g\]:
/// `deficit_g_per_soc`·(x_t − x_N) below the reference x_t and
/// −`surplus_g_per_soc`·(x_N − x_t) above it. Convex when deficit ≥ surplus
/// (a deficit is charged at least at what a surplus is credited).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TerminalCost {
    /// x_t.
    pub soc_reference: f64,
    /// g per unit SOC below x_t.
    pub deficit_g_per_soc: f64,
    /// g per unit SOC above x_t.
    pub surplus_g_per_soc: f64,
}

impl TerminalCost {
    /// No terminal cost.
    pub const NONE: Self = Self {
        soc_reference: 0.0,
        deficit_g_per_soc: 0.0,
        surplus_g_per_soc: 0.0,
    };

    /// The cost at x_N \[g\].
    #[inline]
    pub fn at(&self, x: f64) -> f64 {
        let d = self.soc_reference - x;
        if d > 0.0 {
            self.deficit_g_per_soc * d
        } else {
            self.surplus_g_per_soc * d
        }
    }
}

fn interp(axis: &[f64], values: &[f64], x: f64) -> f64 {
    let n = axis.len();
    let i = axis.partition_point(|&a| a <= x).clamp(1, n - 1) - 1;
    let w = ((x - axis[i]) / (axis[i + 1] - axis[i])).clamp(0.0, 1.0);
    values[i] + w * (values[i + 1] - values[i])
}

impl DpInput {
    /// The DP problem of a [`Problem`]: its stage table and its battery, with
    /// the final window target ± the problem's tolerance.
    pub fn from_problem(problem: &Problem) -> Result<Self, StrategyError> {
        let b = problem.require_battery("DP")?;
        let pack = &b.pack;
        let (lo, hi) = pack.soc_range();
        let soc_axis: Vec<f64> = (0..=100)
            .map(|i| lo + (hi - lo) * f64::from(i) / 100.0)
            .collect();
        let voc_v = soc_axis
            .iter()
            .map(|&x| pack.open_circuit_v(x).unwrap_or(f64::NAN))
            .collect();
        let r_discharge_ohm = soc_axis
            .iter()
            .map(|&x| pack.r0_ohm(x, true).unwrap_or(f64::NAN))
            .collect();
        let r_charge_ohm = soc_axis
            .iter()
            .map(|&x| pack.r0_ohm(x, false).unwrap_or(f64::NAN))
            .collect();
        let t = &problem.table;
        Ok(Self {
            dt_s: t.dt_s.clone(),
            n_controls: t.n_controls,
            fuel_g_per_s: t.fuel_g_per_s.clone(),
            battery_power_w: t.battery_power_w.clone(),
            soc_axis,
            voc_v,
            r_discharge_ohm,
            r_charge_ohm,
            capacity_ah: pack.capacity_ah(),
            coulombic_efficiency_charge: pack.coulombic_efficiency_charge,
            current_max_discharge_a: pack.current_max_discharge_a,
            current_max_charge_a: pack.current_max_charge_a,
            soc_min: b.soc_min,
            soc_max: b.soc_max,
            soc_initial: problem.soc_initial,
            soc_final_min: (problem.soc_target - problem.soc_tolerance).max(b.soc_min),
            soc_final_max: (problem.soc_target + problem.soc_tolerance).min(b.soc_max),
            terminal: TerminalCost::NONE,
            engine_on: (0..t.n_steps)
                .flat_map(|k| {
                    let d = &problem.demands[k];
                    (0..t.n_controls).map(move |u| problem.powertrain.describe(d, u).engine_on)
                })
                .collect(),
            engine_start_g: 0.0,
            engine_on_initial: false,
        })
    }

    /// The DP has the engine state (a start penalty and the engine flags).
    pub fn has_engine_state(&self) -> bool {
        self.engine_start_g > 0.0 && !self.engine_on.is_empty()
    }

    /// Control u at step k runs the engine.
    #[inline]
    fn engine_runs(&self, k: usize, u: usize) -> bool {
        self.engine_on
            .get(k * self.n_controls + u)
            .copied()
            .unwrap_or(false)
    }

    /// Number of steps.
    pub fn n_steps(&self) -> usize {
        self.dt_s.len()
    }

    /// Checks shapes and ranges.
    pub fn validate(&self) -> Result<(), String> {
        let n = self.n_steps();
        if n == 0 || self.n_controls == 0 {
            return Err("no steps or no controls".into());
        }
        if self.fuel_g_per_s.len() != n * self.n_controls
            || self.battery_power_w.len() != n * self.n_controls
        {
            return Err(format!(
                "fuel and power arrays must have {n} × {} entries",
                self.n_controls
            ));
        }
        let m = self.soc_axis.len();
        if m < 2
            || self.voc_v.len() != m
            || self.r_discharge_ohm.len() != m
            || self.r_charge_ohm.len() != m
        {
            return Err("battery tables must share one SOC axis of at least 2 points".into());
        }
        if self.soc_axis.windows(2).any(|w| w[1] <= w[0]) {
            return Err("soc_axis must increase strictly".into());
        }
        if let Some(i) = self.voc_v.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(format!(
                "voc_v[{i}] = {}: open-circuit voltages must be finite and > 0 V",
                self.voc_v[i]
            ));
        }
        for (name, r) in [
            ("r_discharge_ohm", &self.r_discharge_ohm),
            ("r_charge_ohm", &self.r_charge_ohm),
        ] {
            if let Some(i) = r.iter().position(|r| !(r.is_finite() && *r >= 0.0)) {
                return Err(format!(
                    "{name}[{i}] = {}: resistances must be finite and ≥ 0 Ω",
                    r[i]
                ));
            }
        }
        if let Some(k) = self.dt_s.iter().position(|d| !(d.is_finite() && *d > 0.0)) {
            return Err(format!(
                "dt_s[{k}] = {}: steps must be finite and > 0 s",
                self.dt_s[k]
            ));
        }
        let u_of = |i: usize| (i / self.n_controls, i % self.n_controls);
        if let Some(i) = self
            .fuel_g_per_s
            .iter()
            .position(|f| !(f.is_nan() || (f.is_finite() && *f >= 0.0)))
        {
            let (k, u) = u_of(i);
            return Err(format!(
                "fuel_g_per_s[{k}, {u}] = {}: fuel rates must be finite and ≥ 0 g/s (NaN marks an infeasible control)",
                self.fuel_g_per_s[i]
            ));
        }
        if let Some(i) = (0..self.fuel_g_per_s.len())
            .position(|i| !self.fuel_g_per_s[i].is_nan() && !self.battery_power_w[i].is_finite())
        {
            let (k, u) = u_of(i);
            return Err(format!(
                "battery_power_w[{k}, {u}] = {} for a feasible control (fuel {} g/s): powers must be finite",
                self.battery_power_w[i], self.fuel_g_per_s[i]
            ));
        }
        if !(self.current_max_discharge_a > 0.0 && self.current_max_charge_a > 0.0) {
            return Err(format!(
                "current limits must be > 0 A (∞ for none), found {} and {}",
                self.current_max_discharge_a, self.current_max_charge_a
            ));
        }
        if !(self.soc_min < self.soc_max && self.soc_final_min <= self.soc_final_max) {
            return Err("SOC window and final window must be ordered".into());
        }
        if !(self.soc_initial >= self.soc_min && self.soc_initial <= self.soc_max) {
            return Err(format!(
                "initial SOC {} outside the window",
                self.soc_initial
            ));
        }
        if !(self.capacity_ah > 0.0
            && self.coulombic_efficiency_charge > 0.0
            && self.coulombic_efficiency_charge <= 1.0)
        {
            return Err("capacity must be positive and η_c in (0, 1]".into());
        }
        if !self.engine_on.is_empty() && self.engine_on.len() != n * self.n_controls {
            return Err(format!(
                "engine_on must have {n} × {} entries, found {}",
                self.n_controls,
                self.engine_on.len()
            ));
        }
        if !(self.engine_start_g.is_finite() && self.engine_start_g >= 0.0) {
            return Err(format!(
                "engine_start_g must be finite and ≥ 0, found {}",
                self.engine_start_g
            ));
        }
        let t = &self.terminal;
        if !(t.soc_reference.is_finite()
            && t.deficit_g_per_soc.is_finite()
            && t.surplus_g_per_soc.is_finite()
            && t.deficit_g_per_soc >= t.surplus_g_per_soc)
        {
            return Err(format!(
                "the terminal cost must be finite with deficit ≥ surplus g per SOC, found {} and {}",
                t.deficit_g_per_soc, t.surplus_g_per_soc
            ));
        }
        Ok(())
    }

    /// x_{k+1} from x with battery power `p` over step k, or `None` if the
    /// battery cannot (ignores the SOC window).
    #[inline]
    pub fn step(&self, k: usize, x: f64, p: f64) -> Option<f64> {
        self.step_with(k, x, p, &self.battery_at(x))
    }

    /// V_oc, R_dis and R_chg at x.
    #[inline]
    fn battery_at(&self, x: f64) -> [f64; 3] {
        [
            interp(&self.soc_axis, &self.voc_v, x),
            interp(&self.soc_axis, &self.r_discharge_ohm, x),
            interp(&self.soc_axis, &self.r_charge_ohm, x),
        ]
    }

    /// [`Self::step`] with the battery values at x given ([`Self::battery_at`]).
    #[inline]
    fn step_with(&self, k: usize, x: f64, p: f64, battery: &[f64; 3]) -> Option<f64> {
        let [v, r_dis, r_chg] = *battery;
        let r = if p > 0.0 { r_dis } else { r_chg };
        let i = battery_current(v, r, 0.5 / r, p);
        // NaN (no real root) fails both comparisons.
        if !(i <= self.current_max_discharge_a && i >= -self.current_max_charge_a) {
            return None;
        }
        let eta = if i < 0.0 {
            self.coulombic_efficiency_charge
        } else {
            1.0
        };
        Some(x - eta * i * (self.dt_s[k] / (3600.0 * self.capacity_ah)))
    }

    #[inline]
    fn entry(&self, k: usize, u: usize) -> Option<(f64, f64)> {
        let i = k * self.n_controls + u;
        let f = self.fuel_g_per_s[i];
        (!f.is_nan()).then(|| (f, self.battery_power_w[i]))
    }
}

/// The cost-to-go of one step on the grid, exact at the feasible interval.
///
/// `nodes` holds J at the grid points inside the interval \[lo, hi\]; the
/// node just outside each end holds the *virtual* value that puts the exact
/// boundary point (lo, J(lo)) or (hi, J(hi)) on the line of its cell, so plain
/// linear interpolation of `nodes` over \[lo, hi\] is the boundary-line
/// interpolation; every other node is ∞ and queries outside \[lo, hi\] are
/// infeasible.
#[derive(Debug, Clone, PartialEq)]
struct Stage {
    /// J at the grid nodes, virtual next to the ends, ∞ elsewhere.
    nodes: Vec<f64>,
    /// Feasible interval (empty when lo > hi).
    lo: f64,
    hi: f64,
    /// SOC of node 0.
    origin: f64,
    /// 1 / grid spacing.
    inv_dx: f64,
}

impl Stage {
    /// The stage from J at the grid points (∞ where infeasible) and the
    /// exact interval with the costs at its ends.
    fn new(grid: &[f64], values: Vec<f64>, lo: f64, hi: f64, j_lo: f64, j_hi: f64) -> Self {
        let m = grid.len();
        let dx = grid[1] - grid[0];
        let mut nodes = values;
        let usable = lo <= hi && j_lo.is_finite() && j_hi.is_finite();
        if !usable {
            nodes.iter_mut().for_each(|v| *v = f64::INFINITY);
            return Self {
                nodes,
                lo: 1.0,
                hi: 0.0,
                origin: grid[0],
                inv_dx: 1.0 / dx,
            };
        }
        let first = grid.partition_point(|&g| g < lo);
        let last = grid.partition_point(|&g| g <= hi);
        for (i, v) in nodes.iter_mut().enumerate() {
            if i < first || i >= last {
                *v = f64::INFINITY;
            }
        }
        // The value at `node` of the line through (xa, ja) and (xb, jb).
        let extend = |node: usize, xa: f64, ja: f64, xb: f64, jb: f64| {
            if xb - xa <= 1e-9 * dx {
                ja.max(jb)
            } else {
                ja + (grid[node] - xa) / (xb - xa) * (jb - ja)
            }
        };
        if first < last {
            if first > 0 {
                nodes[first - 1] = extend(first - 1, lo, j_lo, grid[first], nodes[first]);
            }
            if last < m {
                nodes[last] = extend(last, grid[last - 1], nodes[last - 1], hi, j_hi);
            }
        } else {
            // The interval lies inside one cell: both nodes on the line through its ends.
            let i = first - 1;
            nodes[i] = extend(i, lo, j_lo, hi, j_hi);
            nodes[i + 1] = extend(i + 1, lo, j_lo, hi, j_hi);
        }
        Self {
            nodes,
            lo,
            hi,
            origin: grid[0],
            inv_dx: 1.0 / dx,
        }
    }
}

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
    stages: Vec<Stage>,
    /// With the engine state: J with the engine running (else empty).
    stages_on: Vec<Stage>,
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
    /// Bad input.
    #[error("DP input: {0}")]
    Input(String),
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

/// Round-off slack of the closed SOC windows and intervals.
const EPS: f64 = 1e-12;

/// Resistances below this \[Ω\] are an ideal source: I = P/V (the dropped
/// term, 4RP/V², is < 1e-8 of the current at this R for any P a vehicle
/// battery sees).
const R_IDEAL_OHM: f64 = 1e-9;

/// The current \[A\] a battery with open-circuit voltage `v` \[V\] and
/// internal resistance `r` \[Ω\] delivers at terminal power `p` \[W\]
/// (positive = discharge): the smaller root of P = V·I − R·I² (seed (2.36)),
/// I = (V − √(V² − 4RP)) / (2R) (2.37),
/// with `h` = 1/(2R) given (the stage kernel keeps it per grid point and so
/// needs no division); NaN where V² < 4RP (no real root). Below
/// [`R_IDEAL_OHM`]: P/V. The absolute round-off, ≈ ulp(V)/(2R) ≈ 1e-13 A
/// at 0.1 Ω, is far below anything a SOC grid resolves.
#[inline(always)]
fn battery_current(v: f64, r: f64, h: f64, p: f64) -> f64 {
    if r >= R_IDEAL_OHM {
        (v - (v * v - 4.0 * r * p).sqrt()) * h
    } else {
        p / v
    }
}
/// A query this close to a node (in cell fractions) takes the node's value,
/// so transitions that land on grid points stay exact.
const SNAP: f64 = 1e-9;

/// J_{k+1} at x: linear interpolation of the stage's nodes over its interval
/// (∞ outside). The stage kernel inlines the same arithmetic.
#[inline]
fn lookup(stage: &Stage, x: f64) -> f64 {
    if !(x >= stage.lo - EPS && x <= stage.hi + EPS) {
        return f64::INFINITY;
    }
    interpolate(stage, x)
}

/// The interpolation of [`lookup`], for x within the interval's slack.
#[inline(always)]
fn interpolate(stage: &Stage, x: f64) -> f64 {
    // Plain comparisons and an i32 conversion: x is finite here, and the
    // NaN-aware max/min and the saturating f64 → usize cast cost more than
    // the arithmetic in the stage kernel (perf).
    let m = stage.nodes.len();
    let xc = if x < stage.lo {
        stage.lo
    } else if x > stage.hi {
        stage.hi
    } else {
        x
    };
    let pos = (xc - stage.origin) * stage.inv_dx;
    let pos = if pos > 0.0 { pos } else { 0.0 };
    let n0 = (pos as i32 as usize).min(m - 2);
    let w = pos - n0 as f64;
    let (ja, jb) = (stage.nodes[n0], stage.nodes[n0 + 1]);
    if w <= SNAP {
        ja
    } else if w >= 1.0 - SNAP {
        jb
    } else {
        ja + w * (jb - ja)
    }
}

/// What a move from step k lands in: the final window after the last step
/// (`stages: None`), else step k+1's cost-to-go for the engine off and on
/// (the same stage twice without an engine state); and whether the engine
/// runs before the move (an engine-on control then costs no start).
#[derive(Clone, Copy)]
struct Next<'a> {
    stages: Option<(&'a Stage, &'a Stage)>,
    running: bool,
}

impl<'a> Next<'a> {
    /// Step k+1 of `off` / `on` (`on` empty: one state), engine `running`.
    fn at(off: &'a [Stage], on: &'a [Stage], k1: usize, running: bool) -> Self {
        Self {
            stages: off.get(k1).map(|s| (s, on.get(k1).unwrap_or(s))),
            running,
        }
    }
}

/// Best move from x at step k: (cost, control, x').
#[inline]
fn best_move(input: &DpInput, k: usize, x: f64, next: Next) -> Option<(f64, usize, f64)> {
    best_move_with(input, k, x, &input.battery_at(x), next)
}

/// [`best_move`] with the battery values at x given (precomputed on the grid).
#[inline]
fn best_move_with(
    input: &DpInput,
    k: usize,
    x: f64,
    battery: &[f64; 3],
    next: Next,
) -> Option<(f64, usize, f64)> {
    let mut best: Option<(f64, usize, f64)> = None;
    for (cost, u, x1) in moves(input, k, x, battery, next) {
        if best.is_none_or(|b| cost < b.0) {
            best = Some((cost, u, x1));
        }
    }
    best
}

/// The feasible moves from x at step k: (ṁ_f·Δt + J_{k+1}(x'), control, x'),
/// in control order.
#[inline]
fn moves<'a>(
    input: &'a DpInput,
    k: usize,
    x: f64,
    battery: &'a [f64; 3],
    next: Next<'a>,
) -> impl Iterator<Item = (f64, usize, f64)> + 'a {
    (0..input.n_controls).filter_map(move |u| {
        let (fuel, p) = input.entry(k, u)?;
        let x1 = input.step_with(k, x, p, battery)?;
        // Windows are closed, with EPS of slack for round-off at their edges.
        if x1 < input.soc_min - EPS || x1 > input.soc_max + EPS {
            return None;
        }
        let runs = input.engine_runs(k, u);
        let future = match next.stages {
            None => {
                let in_final = x1 >= input.soc_final_min - EPS && x1 <= input.soc_final_max + EPS;
                if in_final {
                    input.terminal.at(x1)
                } else {
                    return None;
                }
            }
            Some((off, on)) => lookup(if runs { on } else { off }, x1),
        };
        let start = if runs && !next.running {
            input.engine_start_g
        } else {
            0.0
        };
        // (stage cost + future) + start: the stage kernel's order.
        let cost = fuel * input.dt_s[k] + future + start;
        cost.is_finite().then_some((cost, u, x1))
    })
}

/// Bisection steps for an interval end: a cell (≥ 1e-5 of SOC) shrinks below
/// 1e-17, under the 1e-12 window slack.
const BISECTIONS: usize = 40;

/// Grid points per chunk of a stage: the grid split evenly over the threads
/// (a multiple of 8, the AVX-512 width), at most 512 points so that a chunk's
/// columns stay in L1. Criterion, p2 WLTC 3b on 2 threads with the crew:
/// fixed 128 → 223 ms, 256 → 212 ms, 512 → 204 ms.
fn kernel_chunk(m: usize, threads: usize) -> usize {
    m.div_ceil(threads.max(1)).next_multiple_of(8).clamp(8, 512)
}

/// The grid and its battery values as columns, for the stage kernel.
struct GridColumns {
    x: Vec<f64>,
    v: Vec<f64>,
    r_dis: Vec<f64>,
    r_chg: Vec<f64>,
    /// 1/(2R) for discharge and charge (the [`battery_current`] factor).
    h_dis: Vec<f64>,
    h_chg: Vec<f64>,
    /// Every resistance is at least [`R_IDEAL_OHM`]: the current needs no
    /// P/V branch.
    resistive: bool,
}

impl GridColumns {
    fn new(grid: &[f64], battery: &[[f64; 3]]) -> Self {
        let column = |f: &dyn Fn(&[f64; 3]) -> f64| battery.iter().map(f).collect::<Vec<f64>>();
        let resistive = battery
            .iter()
            .all(|b| b[1] >= R_IDEAL_OHM && b[2] >= R_IDEAL_OHM);
        Self {
            x: grid.to_vec(),
            v: column(&|b| b[0]),
            r_dis: column(&|b| b[1]),
            r_chg: column(&|b| b[2]),
            h_dis: column(&|b| 0.5 / b[1]),
            h_chg: column(&|b| 0.5 / b[2]),
            resistive,
        }
    }
}

/// One call of the stage kernel: step k's feasible controls (stage cost
/// ṁ_f·Δt \[g\], battery power \[W\]), the grid's columns from point
/// `start` on, and the next stage's cost-to-go.
#[derive(Clone, Copy)]
struct KernelJob<'a> {
    input: &'a DpInput,
    k: usize,
    controls: &'a [(f64, f64)],
    cols: &'a GridColumns,
    start: usize,
    next: &'a Stage,
}

/// J_k on the grid points `start..start + out.len()`: the same value as
/// [`best_move_with`] at every point, bit for bit, computed control-outer /
/// SOC-inner with the per-control constants hoisted and the interpolation of
/// [`interpolate`] inline. The inner loop has no branches (infeasible
/// transitions are masked to ∞ by selects). Variants: hand-written AVX-512
/// ([`stage_kernel_avx512`], where every resistance is above
/// [`R_IDEAL_OHM`]); otherwise [`stage_kernel_body`], which LLVM vectorises,
/// compiled for AVX-512, for AVX2 + FMA and for the baseline; the widest the
/// CPU has is chosen at run time. The same IEEE operations in the same order
/// in every variant (Rust never contracts a·b + c into an FMA), so the
/// variants agree bit for bit.
fn stage_kernel(job: &KernelJob, out: &mut [f64]) {
    let resistive = job.cols.resistive;
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512vl")
        {
            // SAFETY: the CPU has AVX-512F and VL (checked just above).
            unsafe {
                if resistive {
                    stage_kernel_avx512(job, out)
                } else {
                    stage_kernel_avx512_auto::<true>(job, out)
                }
            }
            return;
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the CPU has AVX2 and FMA (checked just above).
            unsafe {
                if resistive {
                    stage_kernel_avx2::<false>(job, out)
                } else {
                    stage_kernel_avx2::<true>(job, out)
                }
            }
            return;
        }
    }
    if resistive {
        stage_kernel_body::<false>(job, out)
    } else {
        stage_kernel_body::<true>(job, out)
    }
}

/// [`stage_kernel_body`] compiled for AVX-512 (auto-vectorised).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
fn stage_kernel_avx512_auto<const IDEAL: bool>(job: &KernelJob, out: &mut [f64]) {
    stage_kernel_body::<IDEAL>(job, out)
}

/// [`stage_kernel_body`] compiled for AVX2 + FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn stage_kernel_avx2<const IDEAL: bool>(job: &KernelJob, out: &mut [f64]) {
    stage_kernel_body::<IDEAL>(job, out)
}

/// The per-stage constants of the kernel.
struct KernelConstants {
    /// Δt_k / (3600·Q) \[1/A\].
    c: f64,
    /// Successor window with its slack.
    x_min: f64,
    x_max: f64,
    /// Current limits \[A\] (charge negative).
    imax: f64,
    imin: f64,
}

impl KernelConstants {
    fn new(input: &DpInput, k: usize, next: &Stage) -> Self {
        Self {
            c: input.dt_s[k] / (3600.0 * input.capacity_ah),
            x_min: (input.soc_min - EPS).max(next.lo - EPS),
            x_max: (input.soc_max + EPS).min(next.hi + EPS),
            imax: input.current_max_discharge_a,
            imin: -input.current_max_charge_a,
        }
    }
}

/// The stage kernel's arithmetic, inlined into each ISA variant. `IDEAL`: some resistance is
/// below [`R_IDEAL_OHM`], so each current takes [`battery_current`]'s
/// branch; otherwise its first.
#[inline(always)]
fn stage_kernel_body<const IDEAL: bool>(job: &KernelJob, out: &mut [f64]) {
    stage_kernel_span::<IDEAL>(job, out, 0)
}

/// [`stage_kernel_body`] on `out[from..]` only.
#[inline(always)]
fn stage_kernel_span<const IDEAL: bool>(job: &KernelJob, out: &mut [f64], from: usize) {
    let KernelJob {
        input,
        k,
        controls,
        cols,
        start,
        next,
    } = *job;
    let end = start + out.len();
    let (xs, vs) = (&cols.x[start..end], &cols.v[start..end]);
    let KernelConstants {
        c,
        x_min,
        x_max,
        imax,
        imin,
    } = KernelConstants::new(input, k, next);
    let nodes = &next.nodes[..];
    let m = nodes.len();
    let (g0, inv_dx, lo, hi) = (next.origin, next.inv_dx, next.lo, next.hi);
    let out = &mut out[from..];
    let (xs, vs) = (&xs[from..], &vs[from..]);
    for &(cost, p) in controls {
        // Signs: I has the sign of P, so R and η are per control.
        let (rs, hs) = if p > 0.0 {
            (&cols.r_dis[start..end], &cols.h_dis[start..end])
        } else {
            (&cols.r_chg[start..end], &cols.h_chg[start..end])
        };
        let (rs, hs) = (&rs[from..], &hs[from..]);
        let eta = if p < 0.0 {
            input.coulombic_efficiency_charge
        } else {
            1.0
        };
        for (j, best) in out.iter_mut().enumerate() {
            let (x, v, r, h) = (xs[j], vs[j], rs[j], hs[j]);
            let i = if IDEAL {
                battery_current(v, r, h, p)
            } else {
                (v - (v * v - 4.0 * r * p).sqrt()) * h
            };
            let x1 = x - eta * i * c;
            // `&`, not `&&`: no branches. A NaN (no real root) fails every compare.
            let ok = (i <= imax) & (i >= imin) & (x1 >= x_min) & (x1 <= x_max);
            // `interpolate`, as selects.
            let xc = if x1 < lo { lo } else { x1 };
            let xc = if xc > hi { hi } else { xc };
            let pos = (xc - g0) * inv_dx;
            let pos = if pos > 0.0 { pos } else { 0.0 };
            // SAFETY: pos is finite and in [0, m] ⊂ i32 (x1 clamped to
            // [lo, hi] inside the grid, m ≤ MAX_SOC_POINTS; a NaN x1 becomes pos = 0
            // above), so the truncation is defined and equal to `as i32`, while
            // it compiles to one vector conversion instead of the saturating
            // cast's scalar code: 1.26 → 0.58 s on p2 WLTC 3b (criterion).
            let n0 = unsafe { pos.to_int_unchecked::<i32>() }.min(m as i32 - 2);
            let w = pos - f64::from(n0);
            // SAFETY: 0 ≤ n0 ≤ m − 2, so n0 and n0 + 1 index `nodes` (length m).
            let (ja, jb) = unsafe {
                let n0 = n0 as usize;
                (*nodes.get_unchecked(n0), *nodes.get_unchecked(n0 + 1))
            };
            let future = if w <= SNAP {
                ja
            } else if w >= 1.0 - SNAP {
                jb
            } else {
                ja + w * (jb - ja)
            };
            let total = if ok { cost + future } else { f64::INFINITY };
            *best = if total < *best { total } else { *best };
        }
    }
}

/// The stage kernel by hand in AVX-512, for grids whose every resistance is
/// at least [`R_IDEAL_OHM`]: [`stage_kernel_body`]'s operations in its order,
/// 8 grid points per vector, and the two cost-to-go values of each point as
/// two contiguous loads where the 8 points' cells are consecutive (nearly
/// always: the successor SOC moves with the SOC), a gather otherwise. The
/// index arithmetic in i32 lanes. The last `out.len() % 8` points go through
/// [`stage_kernel_span`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
fn stage_kernel_avx512(job: &KernelJob, out: &mut [f64]) {
    use std::arch::x86_64::*;
    let KernelJob {
        input,
        k,
        controls,
        cols,
        start,
        next,
    } = *job;
    debug_assert!(cols.resistive);
    let n = out.len();
    let end = start + n;
    let full = n / 8 * 8;
    let KernelConstants {
        c,
        x_min,
        x_max,
        imax,
        imin,
    } = KernelConstants::new(input, k, next);
    let nodes = &next.nodes[..];
    let m = nodes.len();
    let (g0, inv_dx, lo, hi) = (next.origin, next.inv_dx, next.lo, next.hi);
    let (xs, vs) = (&cols.x[start..end], &cols.v[start..end]);
    let splat = _mm512_set1_pd;
    let (four, c_v, imax_v, imin_v) = (splat(4.0), splat(c), splat(imax), splat(imin));
    let (x_min_v, x_max_v, lo_v, hi_v) = (splat(x_min), splat(x_max), splat(lo), splat(hi));
    let (g0_v, inv_dx_v, zero, inf) = (splat(g0), splat(inv_dx), splat(0.0), splat(f64::INFINITY));
    let (snap_lo, snap_hi) = (splat(SNAP), splat(1.0 - SNAP));
    let iota = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    let n_max = _mm256_set1_epi32(m as i32 - 2);
    for &(cost, p) in controls {
        let (rs, hs) = if p > 0.0 {
            (&cols.r_dis[start..end], &cols.h_dis[start..end])
        } else {
            (&cols.r_chg[start..end], &cols.h_chg[start..end])
        };
        let eta = if p < 0.0 {
            input.coulombic_efficiency_charge
        } else {
            1.0
        };
        let (p_v, eta_v, cost_v) = (splat(p), splat(eta), splat(cost));
        for j in (0..full).step_by(8) {
            // SAFETY: j + 8 ≤ full ≤ n = the length of out and of every column
            // slice; the cost-to-go indices are in [0, m − 2] (see
            // `stage_kernel_span`), and the contiguous loads read
            // nodes[base..base + 9] only when lane 7's index base + 7 ≤ m − 2.
            unsafe {
                let x = _mm512_loadu_pd(xs.as_ptr().add(j));
                let v = _mm512_loadu_pd(vs.as_ptr().add(j));
                let r = _mm512_loadu_pd(rs.as_ptr().add(j));
                let h = _mm512_loadu_pd(hs.as_ptr().add(j));
                let disc = _mm512_sub_pd(
                    _mm512_mul_pd(v, v),
                    _mm512_mul_pd(_mm512_mul_pd(four, r), p_v),
                );
                let i = _mm512_mul_pd(_mm512_sub_pd(v, _mm512_sqrt_pd(disc)), h);
                let x1 = _mm512_sub_pd(x, _mm512_mul_pd(_mm512_mul_pd(eta_v, i), c_v));
                let ok = _mm512_cmp_pd_mask::<_CMP_LE_OQ>(i, imax_v);
                let ok = _mm512_mask_cmp_pd_mask::<_CMP_GE_OQ>(ok, i, imin_v);
                let ok = _mm512_mask_cmp_pd_mask::<_CMP_GE_OQ>(ok, x1, x_min_v);
                let ok = _mm512_mask_cmp_pd_mask::<_CMP_LE_OQ>(ok, x1, x_max_v);
                // max(a, b) = a > b ? a : b and min(a, b) = a < b ? a : b,
                // the second operand on NaN: the selects of the generic body.
                let xc = _mm512_min_pd(hi_v, _mm512_max_pd(lo_v, x1));
                let pos = _mm512_mul_pd(_mm512_sub_pd(xc, g0_v), inv_dx_v);
                let pos = _mm512_max_pd(pos, zero);
                let n0 = _mm256_min_epi32(_mm512_cvttpd_epi32(pos), n_max);
                let w = _mm512_sub_pd(pos, _mm512_cvtepi32_pd(n0));
                let base = _mm256_extract_epi32::<0>(n0);
                let consecutive = _mm256_add_epi32(_mm256_set1_epi32(base), iota);
                let (ja, jb) = if _mm256_cmpeq_epi32_mask(n0, consecutive) == 0xFF {
                    let q = nodes.as_ptr().add(base as usize);
                    (_mm512_loadu_pd(q), _mm512_loadu_pd(q.add(1)))
                } else {
                    (
                        _mm512_i32gather_pd::<8>(n0, nodes.as_ptr()),
                        _mm512_i32gather_pd::<8>(n0, nodes.as_ptr().add(1)),
                    )
                };
                let line = _mm512_add_pd(ja, _mm512_mul_pd(w, _mm512_sub_pd(jb, ja)));
                let future =
                    _mm512_mask_mov_pd(line, _mm512_cmp_pd_mask::<_CMP_GE_OQ>(w, snap_hi), jb);
                let future =
                    _mm512_mask_mov_pd(future, _mm512_cmp_pd_mask::<_CMP_LE_OQ>(w, snap_lo), ja);
                let total = _mm512_mask_add_pd(inf, ok, cost_v, future);
                let o = out.as_mut_ptr().add(j);
                _mm512_storeu_pd(o, _mm512_min_pd(total, _mm512_loadu_pd(o)));
            }
        }
    }
    stage_kernel_span::<false>(job, out, full);
}

/// Solves the DP on `soc_points` grid points in the current rayon pool,
/// within the machine's default memory limit ([`MemoryLimit::machine`]).
pub fn solve(
    input: &DpInput,
    soc_points: usize,
    observer: &mut dyn Observer,
) -> Result<DpSolution, DpError> {
    solve_within(input, soc_points, MemoryLimit::machine(), observer)
}

/// [`solve`] within `limit`: refused before anything is allocated when
/// [`memory_estimate_bytes`] exceeds it.
pub fn solve_within(
    input: &DpInput,
    soc_points: usize,
    limit: MemoryLimit,
    observer: &mut dyn Observer,
) -> Result<DpSolution, DpError> {
    solve_with(input, soc_points, limit, observer, false)
}

/// The memory a solve keeps \[bytes\]: J_k at every node of every step (twice
/// with the engine state), the battery columns of the window's grid and of
/// one refined grid, the plan.
pub fn memory_estimate_bytes(input: &DpInput, soc_points: usize) -> u64 {
    let (n, m) = (input.n_steps() as u64, soc_points as u64);
    let states = if input.has_engine_state() { 2 } else { 1 };
    let per_stage = (m + 2) * 8 + std::mem::size_of::<Stage>() as u64;
    let columns = 2 * 7 * m * 8;
    let plan = n * 16;
    (states * n).saturating_mul(per_stage) + columns + plan
}

/// What a solve of `input` on `soc_points` points is, for a memory error.
pub fn describe_solve(input: &DpInput, soc_points: usize) -> String {
    let states = if input.has_engine_state() {
        " × 2 engine states"
    } else {
        ""
    };
    format!(
        "DP on {} steps × {soc_points} SOC points{states}",
        input.n_steps()
    )
}

/// [`solve_within`], with `plain` the reference recursion (every grid point
/// through [`best_move_with`]) instead of the stage kernel: tests prove them equal.
fn solve_with(
    input: &DpInput,
    soc_points: usize,
    limit: MemoryLimit,
    observer: &mut dyn Observer,
    plain: bool,
) -> Result<DpSolution, DpError> {
    input.validate().map_err(DpError::Input)?;
    if !(3..=MAX_SOC_POINTS).contains(&soc_points) {
        return Err(DpError::Input(format!(
            "3 to {MAX_SOC_POINTS} SOC points are needed, found {soc_points}"
        )));
    }
    limit.check(
        || describe_solve(input, soc_points),
        memory_estimate_bytes(input, soc_points),
    )?;
    let n = input.n_steps();
    let m = soc_points;
    // The window's grid (level 0) and its battery values, reused by every
    // stage whose feasible interval needs the whole window.
    let window = StageGrid::new(input, m, 0, 0);
    let window_columns = window.columns(input);
    let mut refined: Option<(StageGrid, GridColumns)> = None;
    let two = input.has_engine_state();
    // J_k(x) with the engine off (or the only state), and with it on.
    let mut stages: Vec<Stage> = Vec::with_capacity(n);
    let mut stages_on: Vec<Stage> = Vec::with_capacity(if two { n } else { 0 });
    let mut transitions = 0u64;
    // Stages of one chunk are too short to share.
    let chunk = kernel_chunk(m, rayon::current_num_threads());
    let mut controls: Vec<(f64, f64)> = Vec::with_capacity(input.n_controls);
    Crew::with(m > chunk, |crew| {
        for k in (0..n).rev() {
            let next_off = stages.last();
            let next_on = if two { stages_on.last() } else { next_off };
            let next_pair = next_off.zip(next_on);
            let next = |running: bool| Next {
                stages: next_pair,
                running,
            };
            let reach = match next_off {
                None => (
                    input.soc_final_min.max(input.soc_min),
                    input.soc_final_max.min(input.soc_max),
                ),
                Some(stage) => (stage.lo, stage.hi),
            };
            let grid = StageGrid::covering(input, k, m, reach);
            let cols = if grid == window {
                &window_columns
            } else {
                if refined.as_ref().is_none_or(|(g, _)| *g != grid) {
                    refined = Some((grid, grid.columns(input)));
                }
                &refined.as_ref().expect("just set").1
            };
            let plain_values = |running: bool| {
                let mut values = vec![f64::INFINITY; m];
                crew.for_chunks_mut(&mut values, chunk, |start, out| {
                    for (j, v) in out.iter_mut().enumerate() {
                        let i = start + j;
                        let battery = [cols.v[i], cols.r_dis[i], cols.r_chg[i]];
                        *v = best_move_with(input, k, cols.x[i], &battery, next(running))
                            .map_or(f64::INFINITY, |b| b.0);
                    }
                });
                values
            };
            // J over the controls with engine state `runs` (all: `None`) into
            // `values`; `controls` is the solve's buffer for them.
            let kernel_values = |runs: Option<bool>,
                                 stage: &Stage,
                                 controls: &mut Vec<(f64, f64)>,
                                 values: &mut [f64]| {
                controls.clear();
                controls.extend(
                    (0..input.n_controls)
                        .filter(|&u| runs.is_none_or(|r| input.engine_runs(k, u) == r))
                        .filter_map(|u| input.entry(k, u))
                        .map(|(f, p)| (f * input.dt_s[k], p)),
                );
                values.fill(f64::INFINITY);
                let controls = &controls[..];
                crew.for_chunks_mut(values, chunk, |start, out| {
                    let job = KernelJob {
                        input,
                        k,
                        controls,
                        cols,
                        start,
                        next: stage,
                    };
                    stage_kernel(&job, out)
                });
            };
            // The last step checks the final window itself.
            let (values_off, values_on) = match next_pair.filter(|_| !plain) {
                None if two => (plain_values(false), plain_values(true)),
                None => (plain_values(false), Vec::new()),
                Some((off, _)) if !two => {
                    // The stage's own storage: the only allocation of a step.
                    let mut values = vec![0.0; m];
                    kernel_values(None, off, &mut controls, &mut values);
                    (values, Vec::new())
                }
                Some((off, on)) => {
                    // A: engine-off controls into the off stage; B: engine-on
                    // controls into the on stage. From an off engine B pays the
                    // start: J_off = min(A, B + start), J_on = min(A, B).
                    let (mut j_off, mut j_on) = (vec![0.0; m], vec![0.0; m]);
                    kernel_values(Some(false), off, &mut controls, &mut j_off);
                    kernel_values(Some(true), on, &mut controls, &mut j_on);
                    let start = input.engine_start_g;
                    for (a, b) in j_off.iter_mut().zip(j_on.iter_mut()) {
                        (*a, *b) = (a.min(*b + start), a.min(*b));
                    }
                    (j_off, j_on)
                }
            };
            transitions += (m * input.n_controls) as u64;
            let (lo, hi) = interval(input, k, &cols.x, &values_off, next(true));
            let cost = |x: f64, running: bool| {
                best_move(input, k, x, next(running)).map_or(f64::INFINITY, |b| b.0)
            };
            // An end on a grid point (the whole window, mostly) has its value
            // already: the kernel equals the plain recursion there, bit for bit.
            let ends = |running: bool| {
                let values = if running && two {
                    &values_on
                } else {
                    &values_off
                };
                let at = |x: f64| {
                    if x == cols.x[0] {
                        values[0]
                    } else if x == cols.x[m - 1] {
                        values[m - 1]
                    } else {
                        cost(x, running)
                    }
                };
                if lo <= hi {
                    (at(lo), at(hi))
                } else {
                    (f64::INFINITY, f64::INFINITY)
                }
            };
            let (ends_off, ends_on) = (ends(false), two.then(|| ends(true)));
            let stage_off = Stage::new(&cols.x, values_off, lo, hi, ends_off.0, ends_off.1);
            let stage_on = ends_on.map(|(a, b)| Stage::new(&cols.x, values_on, lo, hi, a, b));
            stages.push(stage_off);
            stages_on.extend(stage_on);
            observer.on_progress((n - k) as f64 / n as f64 * 0.95);
        }
    });
    stages.reverse();
    stages_on.reverse();
    let initial = if two && input.engine_on_initial {
        &stages_on[0]
    } else {
        &stages[0]
    };
    let j0 = lookup(initial, input.soc_initial);
    let (controls, soc) = forward_pass(input, &stages, &stages_on)?;
    let fuel = controls
        .iter()
        .enumerate()
        .map(|(k, &u)| input.entry(k, u).map_or(0.0, |e| e.0) * input.dt_s[k])
        .sum();
    let mut running = input.engine_on_initial;
    let mut engine_starts = 0;
    for (k, &u) in controls.iter().enumerate() {
        let runs = input.engine_runs(k, u);
        engine_starts += usize::from(runs && !running);
        running = runs;
    }
    observer.on_progress(1.0);
    Ok(DpSolution {
        controls,
        fuel_g: fuel,
        soc,
        cost_to_go_initial_g: j0,
        soc_points: m,
        transitions,
        engine_starts,
        cost_to_go: CostToGo { stages, stages_on },
    })
}

/// The most SOC points a solve takes (the stage kernel's indices are i32).
pub const MAX_SOC_POINTS: usize = 1_000_000;

/// Dead ends the forward pass may back out of, per step.
const BACKTRACKS_PER_STEP: usize = 64;

/// The forward pass: from the initial SOC, each step re-minimises
/// ṁ_f·Δt + J_{k+1}(x_{k+1}) at the actual, off-grid SOC. Where the final
/// window is narrower than a cell, the SOCs that reach it are many short
/// intervals, and a cell whose two nodes are feasible can hide a gap: a move
/// into it finds no feasible move at the next step. The pass then backs out
/// of that move and takes the next best one (depth first, deterministic,
/// [`BACKTRACKS_PER_STEP`]·N at most); with windows wider than a cell it
/// never does. Returns the controls and the SOC after each step.
fn forward_pass(
    input: &DpInput,
    stages: &[Stage],
    stages_on: &[Stage],
) -> Result<(Vec<usize>, Vec<f64>), DpError> {
    let n = input.n_steps();
    let mut xs = Vec::with_capacity(n + 1);
    xs.push(input.soc_initial);
    let mut controls: Vec<usize> = Vec::with_capacity(n);
    let mut dead_ends: Vec<Vec<usize>> = vec![Vec::new(); n];
    let mut budget = BACKTRACKS_PER_STEP * n;
    let mut k = 0;
    while k < n {
        let x = xs[k];
        let running = match k {
            0 => input.engine_on_initial,
            _ => input.engine_runs(k - 1, controls[k - 1]),
        };
        let next = Next::at(stages, stages_on, k + 1, running);
        let battery = input.battery_at(x);
        let best = moves(input, k, x, &battery, next)
            .filter(|m| !dead_ends[k].contains(&m.1))
            .fold(None, |best: Option<(f64, usize, f64)>, m| {
                if best.is_none_or(|b| m.0 < b.0) {
                    Some(m)
                } else {
                    best
                }
            });
        match best {
            Some((_, u, x1)) => {
                controls.push(u);
                xs.push(x1);
                k += 1;
            }
            None if k > 0 && budget > 0 => {
                budget -= 1;
                dead_ends[k].clear();
                k -= 1;
                let u = controls.pop().expect("a control per step taken");
                xs.pop();
                dead_ends[k].push(u);
            }
            None => {
                let s = &stages[k];
                return Err(DpError::Unreachable {
                    initial: input.soc_initial,
                    min: input.soc_final_min,
                    max: input.soc_final_max,
                    step: k,
                    lo: s.lo,
                    hi: s.hi,
                });
            }
        }
    }
    xs.remove(0);
    Ok((controls, xs))
}

/// Finest refinement of a stage grid: cells of the window's spacing / 2^20.
const MAX_LEVEL: u32 = 20;

/// The grid of one stage: `m` nodes of the window's lattice refined by
/// 2^`level`, from lattice node `first` on. Level 0, first 0 is the uniform
/// grid over the SOC window. Near the end of the cycle the SOCs that can
/// still reach the final window shrink to a narrow interval; the stage's m
/// nodes are then spread over it (finer cells where the cost-to-go has the
/// steps and kinks the discrete controls and the hard final window make),
/// and every coarser lattice node stays a node, so transitions that land on
/// the window's grid points stay exact.
#[derive(Debug, Clone, Copy, PartialEq)]
struct StageGrid {
    soc_min: f64,
    span: f64,
    m: usize,
    level: u32,
    first: u64,
}

impl StageGrid {
    fn new(input: &DpInput, m: usize, level: u32, first: u64) -> Self {
        Self {
            soc_min: input.soc_min,
            span: input.soc_max - input.soc_min,
            m,
            level,
            first,
        }
    }

    /// Lattice nodes over the window at this level.
    fn cells(&self) -> u64 {
        ((self.m - 1) as u64) << self.level
    }

    fn points(&self) -> Vec<f64> {
        let cells = self.cells() as f64;
        (0..self.m as u64)
            .map(|i| self.soc_min + self.span * ((self.first + i) as f64 / cells))
            .collect()
    }

    fn columns(&self, input: &DpInput) -> GridColumns {
        let x = self.points();
        let battery: Vec<[f64; 3]> = x.iter().map(|&x| input.battery_at(x)).collect();
        GridColumns::new(&x, &battery)
    }

    /// The finest grid whose nodes cover, with two cells to spare each side,
    /// an estimate of the SOCs at step k from which some control lands in
    /// `reach` (the next stage's feasible interval): each control's SOC change
    /// at the middle of `reach`. The estimate only sets the resolution; the
    /// stage's interval is then found exactly ([`boundaries`]).
    fn covering(input: &DpInput, k: usize, m: usize, (a, b): (f64, f64)) -> Self {
        let window = Self::new(input, m, 0, 0);
        if a.is_nan() || b.is_nan() || a > b {
            return window;
        }
        let mid = 0.5 * (a + b);
        let battery = input.battery_at(mid);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for u in 0..input.n_controls {
            let Some((_, p)) = input.entry(k, u) else {
                continue;
            };
            let Some(x1) = input.step_with(k, mid, p, &battery) else {
                continue;
            };
            let drop = mid - x1;
            lo = lo.min(a + drop);
            hi = hi.max(b + drop);
        }
        let (lo, hi) = (lo.max(input.soc_min), hi.min(input.soc_max));
        if lo > hi {
            return window;
        }
        let dx0 = window.span / (m - 1) as f64;
        let mut level = 0;
        while level < MAX_LEVEL {
            let dx = dx0 / f64::from(1u32 << (level + 1));
            if (hi - lo) / dx + 4.0 > (m - 1) as f64 {
                break;
            }
            level += 1;
        }
        if level == 0 {
            return window;
        }
        let grid = Self::new(input, m, level, 0);
        let dx = dx0 / f64::from(1u32 << level);
        let below = ((lo - input.soc_min) / dx).floor() - 2.0;
        let last_first = grid.cells() - (m - 1) as u64;
        let first = (below.max(0.0) as u64).min(last_first);
        Self { first, ..grid }
    }
}

/// The feasible interval of step k: from the lowest (highest) feasible grid
/// point, bisection outward on x for the largest interval of SOCs that have
/// a feasible move (the same for both engine states: a start only costs).
fn interval(input: &DpInput, k: usize, grid: &[f64], values: &[f64], next: Next) -> (f64, f64) {
    // Feasibility stops at the first feasible move: the same answer as
    // `cost_at(x).is_some()`, cheaper inside the bisections.
    let feasible = |x: f64| {
        moves(input, k, x, &input.battery_at(x), next)
            .next()
            .is_some()
    };
    // The feasible end between a feasible `inside` and an infeasible `out`.
    let edge = |mut inside: f64, mut out: f64| {
        for _ in 0..BISECTIONS {
            let mid = 0.5 * (out + inside);
            if feasible(mid) {
                inside = mid
            } else {
                out = mid
            }
        }
        inside
    };
    let first = values.iter().position(|v| v.is_finite());
    let last = values.iter().rposition(|v| v.is_finite());
    let (lo, hi) = match (first, last) {
        (Some(a), Some(b)) => (
            if a == 0 {
                grid[0]
            } else {
                edge(grid[a], grid[a - 1])
            },
            if b == grid.len() - 1 {
                grid[b]
            } else {
                edge(grid[b], grid[b + 1])
            },
        ),
        _ => {
            // No grid point is feasible: the interval may still lie inside one
            // cell. Scan each cell finely for a feasible SOC.
            let found = grid.windows(2).find_map(|w| {
                (0..=64)
                    .map(|j| w[0] + (w[1] - w[0]) * f64::from(j) / 64.0)
                    .find(|&x| feasible(x))
                    .map(|x| (w[0], w[1], x))
            });
            match found {
                None => return (1.0, 0.0),
                Some((a, b, x)) => (edge(x, a), edge(x, b)),
            }
        }
    };
    (lo, hi)
}

/// Parameters of the DP strategy.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DpParams {
    /// SOC grid points over the window.
    pub soc_points: usize,
    /// The terminal cost inside the hard final window.
    #[serde(default)]
    pub terminal_cost: TerminalSetting,
    /// g per unit SOC, for `terminal_cost = "fixed"`.
    #[serde(default)]
    pub terminal_cost_g_per_soc: Option<f64>,
    /// Equivalent fuel per engine start \[g\]; above zero the engine state
    /// becomes a second DP state, so the penalty is charged exactly.
    #[serde(default)]
    pub engine_start_g: f64,
    /// Memory a solve may use \[bytes\]; `None`: [`MemoryLimit::machine`].
    #[serde(default)]
    pub max_memory_bytes: Option<u64>,
}

/// How the DP values the final SOC inside the hard final window.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TerminalSetting {
    /// The SOC's marginal fuel value −∂J₀/∂x at the initial SOC, from a
    /// 101-point pre-solve: the window then rarely binds, and the optimum
    /// keeps clear of the steps a hard edge puts into the cost-to-go.
    #[default]
    Marginal,
    /// None: the least fuel in the window (the optimum then sits on the
    /// window's lower edge, where a grid cell costs ≈ 0.1 % of fuel).
    None,
    /// `terminal_cost_g_per_soc`.
    Fixed,
}

impl DpParams {
    /// `soc_points` grid points, the final SOC priced at its marginal value.
    pub fn new(soc_points: usize) -> Self {
        Self {
            soc_points,
            terminal_cost: TerminalSetting::Marginal,
            terminal_cost_g_per_soc: None,
            engine_start_g: 0.0,
            max_memory_bytes: None,
        }
    }

    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), String> {
        if !(3..=100_001).contains(&self.soc_points) {
            return Err(format!(
                "soc_points must be in 3–100001, found {}",
                self.soc_points
            ));
        }
        if !(self.engine_start_g.is_finite() && (0.0..=100.0).contains(&self.engine_start_g)) {
            return Err(format!(
                "engine_start_g must be in 0–100 g, found {}",
                self.engine_start_g
            ));
        }
        match (self.terminal_cost, self.terminal_cost_g_per_soc) {
            (TerminalSetting::Fixed, Some(g)) if g.is_finite() && g >= 0.0 => Ok(()),
            (TerminalSetting::Fixed, Some(g)) => Err(format!(
                "terminal_cost_g_per_soc must be finite and ≥ 0, found {g}"
            )),
            (TerminalSetting::Fixed, None) => {
                Err("terminal_cost = \"fixed\" needs terminal_cost_g_per_soc".into())
            }
            (_, Some(_)) => {
                Err("terminal_cost_g_per_soc is only read with terminal_cost = \"fixed\"".into())
            }
            _ => Ok(()),
        }
    }
}

/// Grid points of the pre-solve that prices the final SOC.
const PRICING_POINTS: usize = 101;

/// The SOC's marginal fuel value at x₀ \[g per unit SOC\], −∂J₀/∂x by a
/// central difference of two pre-solve cells (one-sided at a window edge);
/// `None` where J₀ is not finite on both sides.
pub fn marginal_soc_value(input: &DpInput, observer: &mut dyn Observer) -> Option<f64> {
    // Priced without a terminal cost: copy the problem only when it has one.
    let unpriced;
    let input = if input.terminal == TerminalCost::NONE {
        input
    } else {
        unpriced = DpInput {
            terminal: TerminalCost::NONE,
            ..input.clone()
        };
        &unpriced
    };
    let sol = solve(input, PRICING_POINTS, observer).ok()?;
    sol.initial_gradient(input).map(|g| (-g).max(0.0))
}

/// The DP strategy.
pub struct Dp {
    /// Preset name.
    pub name: String,
    /// Parameters.
    pub params: DpParams,
}

impl Strategy for Dp {
    fn name(&self) -> &str {
        &self.name
    }

    fn limit_memory(&mut self, bytes: u64) {
        self.params.max_memory_bytes = Some(bytes);
    }

    fn is_optimum(&self) -> bool {
        true
    }

    /// Prices the final SOC ([`TerminalSetting`]), solves the embedded
    /// problem, then checks the plan on the plant: the plant (RC branches,
    /// its own losses) ends a little off the embedded final SOC, so when it
    /// misses the target window the embedded window is shifted by the
    /// measured offset and the DP solved again (at most [`PLANT_CORRECTIONS`]
    /// times; the solves are counted in `iterations`). `costate0` reports
    /// ∂J₀/∂x, the DP's counterpart of PMP's λ(0).
    fn plan(&self, problem: &Problem, observer: &mut dyn Observer) -> Result<Plan, StrategyError> {
        let mut input = DpInput::from_problem(problem)?;
        input.engine_start_g = self.params.engine_start_g;
        let limit = MemoryLimit::or_machine(self.params.max_memory_bytes);
        let (lo_limit, hi_limit) = (input.soc_min, input.soc_max);
        let (target, tol) = (problem.soc_target, problem.soc_tolerance);
        let price = match self.params.terminal_cost {
            TerminalSetting::None => None,
            TerminalSetting::Fixed => self.params.terminal_cost_g_per_soc,
            TerminalSetting::Marginal => marginal_soc_value(&input, &mut super::Silent),
        };
        let terminal = |reference: f64| match price {
            Some(g) => TerminalCost {
                soc_reference: reference,
                deficit_g_per_soc: g,
                surplus_g_per_soc: g,
            },
            None => TerminalCost::NONE,
        };
        input.terminal = terminal(target);
        let mut evaluations = 0;
        let mut solves = 0;
        loop {
            let sol = solve_within(&input, self.params.soc_points, limit, observer)?;
            solves += 1;
            evaluations += sol.transitions;
            let embedded_final = *sol.soc.last().expect("at least one step");
            let plant_final = super::ecms::plant_soc_final(problem, &sol.controls)?;
            let miss = plant_final - target;
            if miss.abs() <= tol || solves > PLANT_CORRECTIONS {
                let gradient = sol.initial_gradient(&input);
                return Ok(Plan {
                    controls: sol.controls,
                    equivalence_factor: None,
                    costate0: gradient,
                    iterations: Some(solves),
                    evaluations,
                    convex: None,
                });
            }
            // Plant ≈ embedded + offset: aim the embedded final SOC at target − offset.
            let shift = embedded_final - plant_final;
            input.soc_final_min = (target - tol + shift).max(lo_limit);
            input.soc_final_max = (target + tol + shift).min(hi_limit);
            input.terminal = terminal(target + shift);
        }
    }
}

/// Extra DP solves allowed to bring the plant's final SOC into the window.
pub const PLANT_CORRECTIONS: usize = 3;

#[cfg(test)]
mod tests {
    use super::*;

    /// A tiny problem whose transitions land on grid points: a linear battery
    /// (R = 0), 8 steps, 3 controls moving the SOC by −0.1, 0, +0.1.
    fn tiny(final_window: (f64, f64)) -> DpInput {
        let n = 8;
        // ΔSOC = −I·dt/(3600 Q) with I = P/V: V = 100 V, Q = 1 Ah, dt = 1 s:
        // P = 36 kW gives ΔSOC = −0.1.
        let mut fuel = Vec::new();
        let mut power = Vec::new();
        for k in 0..n {
            let base = 1.0 + 0.3 * ((k * 7 % 5) as f64);
            fuel.extend([0.2 * base, 0.6 * base, 1.1 * base]); // discharge, hold, charge
            power.extend([36_000.0, 0.0, -36_000.0]);
        }
        DpInput {
            dt_s: vec![1.0; n],
            n_controls: 3,
            fuel_g_per_s: fuel,
            battery_power_w: power,
            soc_axis: vec![0.0, 1.0],
            voc_v: vec![100.0, 100.0],
            r_discharge_ohm: vec![0.0, 0.0],
            r_charge_ohm: vec![0.0, 0.0],
            capacity_ah: 1.0,
            coulombic_efficiency_charge: 1.0,
            current_max_discharge_a: 1e6,
            current_max_charge_a: 1e6,
            soc_min: 0.2,
            soc_max: 0.8,
            soc_initial: 0.5,
            soc_final_min: final_window.0,
            soc_final_max: final_window.1,
            terminal: TerminalCost::NONE,
            // Discharging runs on the battery alone; holding and charging run the engine.
            engine_on: (0..n).flat_map(|_| [false, true, true]).collect(),
            engine_start_g: 0.0,
            engine_on_initial: false,
        }
    }

    /// Engine starts of the plan coded by `code` (base 3, step 0 first).
    fn starts(input: &DpInput, mut code: usize) -> usize {
        let (mut running, mut starts) = (input.engine_on_initial, 0);
        for k in 0..input.n_steps() {
            let runs = input.engine_runs(k, code % 3);
            starts += usize::from(runs && !running);
            running = runs;
            code /= 3;
        }
        starts
    }

    fn brute_force(input: &DpInput) -> Option<f64> {
        let n = input.n_steps();
        let mut best: Option<f64> = None;
        for code in 0..3usize.pow(n as u32) {
            let (mut c, mut x, mut cost) = (code, input.soc_initial, 0.0);
            let mut ok = true;
            for k in 0..n {
                let u = c % 3;
                c /= 3;
                let (f, p) = input.entry(k, u).unwrap();
                x = input.step(k, x, p).unwrap();
                if x < input.soc_min - 1e-12 || x > input.soc_max + 1e-12 {
                    ok = false;
                    break;
                }
                cost += f * input.dt_s[k];
            }
            let cost =
                cost + input.terminal.at(x) + input.engine_start_g * starts(input, code) as f64;
            if ok
                && x >= input.soc_final_min - 1e-12
                && x <= input.soc_final_max + 1e-12
                && best.is_none_or(|b| cost < b)
            {
                best = Some(cost);
            }
        }
        best
    }

    #[test]
    fn dp_equals_exhaustive_enumeration_on_a_tiny_problem() {
        let mut silent = super::super::Silent;
        for window in [
            (0.5 - 1e-9, 0.5 + 1e-9),
            (0.45, 0.75),
            (0.2, 0.35),
            (0.6, 0.7),
        ] {
            let input = tiny(window);
            let exact = brute_force(&input).unwrap();
            // 61 points: every reachable SOC (multiples of 0.1 from 0.5) is a grid point.
            let sol = solve(&input, 61, &mut silent).unwrap();
            assert!(
                (sol.fuel_g - exact).abs() < 1e-9,
                "{window:?}: DP {} vs {exact}",
                sol.fuel_g
            );
            assert!((sol.cost_to_go_initial_g - exact).abs() < 1e-9);
            // A coarse grid whose cells are wider than the final window still finds a
            // feasible plan that lands in the window (the last step checks the window
            // itself; the boundaries are exact), at no less than the optimum.
            let coarse = solve(&input, 4, &mut silent).unwrap();
            let last = *coarse.soc.last().unwrap();
            assert!(
                last >= window.0 - 1e-12 && last <= window.1 + 1e-12,
                "{window:?}: ends at {last}"
            );
            assert!(coarse.fuel_g >= exact - 1e-9);
        }
    }

    /// With a terminal cost (convex, kinked at its reference) the DP still
    /// equals enumeration: stage cost plus the terminal cost at x_N.
    #[test]
    fn dp_with_a_terminal_cost_equals_exhaustive_enumeration() {
        let mut silent = super::super::Silent;
        for (window, reference, deficit, surplus) in [
            ((0.2, 0.8), 0.5, 7.0, 3.0),
            ((0.2, 0.8), 0.5, 30.0, 30.0),
            ((0.35, 0.65), 0.6, 12.0, -4.0),
        ] {
            let mut input = tiny(window);
            input.terminal = TerminalCost {
                soc_reference: reference,
                deficit_g_per_soc: deficit,
                surplus_g_per_soc: surplus,
            };
            let exact = brute_force(&input).unwrap();
            let sol = solve(&input, 61, &mut silent).unwrap();
            let last = *sol.soc.last().unwrap();
            let total = sol.fuel_g + input.terminal.at(last);
            assert!(
                (total - exact).abs() < 1e-9,
                "{window:?} {deficit}/{surplus}: DP {total} vs {exact}"
            );
            assert!((sol.cost_to_go_initial_g - exact).abs() < 1e-9);
        }
    }

    /// With the engine state and a start penalty the DP equals enumeration
    /// that charges every start (from an engine off or running at the start),
    /// and its plan's starts are the ones J₀ paid for.
    #[test]
    fn dp_with_engine_starts_equals_exhaustive_enumeration() {
        let mut silent = super::super::Silent;
        for (window, penalty, initially_on) in [
            ((0.45, 0.75), 0.7, false),
            ((0.45, 0.75), 0.7, true),
            ((0.2, 0.35), 2.5, false),
            ((0.5 - 1e-9, 0.5 + 1e-9), 0.4, false),
        ] {
            let mut input = tiny(window);
            input.engine_start_g = penalty;
            input.engine_on_initial = initially_on;
            assert!(input.has_engine_state());
            let exact = brute_force(&input).unwrap();
            let sol = solve(&input, 61, &mut silent).unwrap();
            let total = sol.fuel_g + penalty * sol.engine_starts as f64;
            assert!(
                (total - exact).abs() < 1e-9,
                "{window:?} {penalty}: DP {total} vs {exact}"
            );
            assert!((sol.cost_to_go_initial_g - exact).abs() < 1e-9);
            // The kernel path equals the plain recursion here too.
            let plain = solve_with(&input, 61, MemoryLimit::machine(), &mut silent, true).unwrap();
            assert_eq!(plain, sol);
        }
    }

    /// A start penalty on a real problem: fewer starts, the same final window,
    /// bit-identical for 1 and 2 threads.
    #[test]
    fn an_engine_start_penalty_reduces_the_starts_on_a_real_problem() {
        let mut silent = super::super::Silent;
        let mut input = p2_jn1015();
        let free = solve(&input, 201, &mut silent).unwrap();
        input.engine_start_g = 1.0;
        let run = |threads: usize| {
            crate::threads::Threads::from_count(threads)
                .install(|| solve(&input, 201, &mut super::super::Silent).unwrap())
        };
        let penalised = run(1);
        assert_eq!(penalised, run(2));
        assert!(
            penalised.engine_starts < free.engine_starts,
            "{} starts with the penalty, {} without",
            penalised.engine_starts,
            free.engine_starts
        );
        let last = *penalised.soc.last().unwrap();
        assert!(last >= input.soc_final_min - 1e-12 && last <= input.soc_final_max + 1e-12);
        assert!(penalised.fuel_g >= free.fuel_g - 1e-9);
        let plain = solve_with(&input, 61, MemoryLimit::machine(), &mut silent, true).unwrap();
        assert_eq!(plain, solve(&input, 61, &mut silent).unwrap());
    }

    /// A final window far narrower than a cell on a real problem (±10⁻⁵ around
    /// a final SOC known to be reachable): the stage grids refine toward the
    /// end and the plan lands in it, at 101 and 1001 points. Before the
    /// refinement, 1001 points reported such windows unreachable.
    #[test]
    fn a_final_window_narrower_than_a_cell_is_reached_on_a_real_problem() {
        let mut silent = super::super::Silent;
        let mut input = p2_jn1015();
        let reachable = *solve(&input, 201, &mut silent).unwrap().soc.last().unwrap();
        input.soc_final_min = reachable - 1e-5;
        input.soc_final_max = reachable + 1e-5;
        for points in [101, 1001] {
            let sol = solve(&input, points, &mut silent).unwrap();
            let last = *sol.soc.last().unwrap();
            assert!(
                (last - reachable).abs() <= 1e-5 + 1e-12,
                "{points}: ends at {last}, window {reachable} ± 1e-5"
            );
        }
    }

    /// The cost-to-go prices SOC like PMP's costate: −∂J₀/∂x from a 101-point
    /// solve equals the λ(0) PMP's shooting finds on p2/UDDS within 1 %.
    #[test]
    fn the_marginal_soc_value_equals_the_pmp_costate() {
        let problem = Problem::new(
            crate::vehicle::Vehicle::preset("p2").unwrap(),
            crate::cycle::DriveCycle::builtin("udds").unwrap(),
            super::super::ProblemOptions::default(),
        )
        .unwrap();
        let input = DpInput::from_problem(&problem).unwrap();
        let price = marginal_soc_value(&input, &mut super::super::Silent).unwrap();
        let pmp = super::super::preset::load("pmp").unwrap();
        let lambda0 = pmp
            .plan(&problem, &mut super::super::Silent)
            .unwrap()
            .costate0
            .unwrap();
        assert!(
            ((price + lambda0) / lambda0).abs() < 0.01,
            "DP {price} g/SOC, PMP λ(0) {lambda0}"
        );
    }

    /// The p2 on the 10-15 mode, a real stage table and battery.
    fn p2_jn1015() -> DpInput {
        let problem = Problem::new(
            crate::vehicle::Vehicle::preset("p2").unwrap(),
            crate::cycle::DriveCycle::builtin("jn1015").unwrap(),
            super::super::ProblemOptions::default(),
        )
        .unwrap();
        DpInput::from_problem(&problem).unwrap()
    }

    #[test]
    fn the_stage_kernel_equals_the_plain_recursion_bit_for_bit() {
        let mut silent = super::super::Silent;
        let input = p2_jn1015();
        for points in [61, 301] {
            let fast =
                solve_with(&input, points, MemoryLimit::machine(), &mut silent, false).unwrap();
            let plain =
                solve_with(&input, points, MemoryLimit::machine(), &mut silent, true).unwrap();
            assert_eq!(fast, plain, "{points} points");
        }
    }

    /// Every variant of the stage kernel this CPU runs gives the baseline's
    /// values bit for bit, on a real stage with a boundary-line interval: the
    /// hand-written AVX-512 kernel and the compiled ones on p2's battery, and
    /// the ideal-source branch on a battery whose resistance is zero over
    /// part of the SOC axis. The stage's grid is finer than the next stage's,
    /// so the AVX-512 kernel takes both its contiguous loads and its gathers.
    #[test]
    fn every_kernel_variant_equals_the_baseline_bit_for_bit() {
        let input = p2_jn1015();
        let mut ideal = input.clone();
        let half = ideal.soc_axis.len() / 2;
        ideal.r_discharge_ohm[..half].fill(0.0);
        ideal.r_charge_ohm[..half].fill(0.0);
        let window = |m: usize| -> Vec<f64> {
            (0..m)
                .map(|i| {
                    input.soc_min + (input.soc_max - input.soc_min) * i as f64 / (m - 1) as f64
                })
                .collect()
        };
        let (m, coarse) = (301, window(301));
        // A next stage: a smooth cost-to-go on an interval inside the window.
        let values: Vec<f64> = coarse.iter().map(|&x| 40.0 * (0.7 - x).powi(2)).collect();
        let (lo, hi) = (
            coarse[40] + 0.3 * (coarse[1] - coarse[0]),
            coarse[260] - 0.7e-3,
        );
        let next = Stage::new(&coarse, values, lo, hi, 5.0, 0.1);
        let k = input.n_steps() / 2;
        for (label, input, grid) in [
            ("p2", &input, coarse.clone()),
            ("p2, a finer stage grid", &input, window(2 * m - 1)),
            ("ideal over half the axis", &ideal, coarse.clone()),
        ] {
            let battery: Vec<[f64; 3]> = grid.iter().map(|&x| input.battery_at(x)).collect();
            let cols = GridColumns::new(&grid, &battery);
            assert_eq!(cols.resistive, label.starts_with("p2"), "{label}");
            let controls: Vec<(f64, f64)> = (0..input.n_controls)
                .filter_map(|u| input.entry(k, u))
                .map(|(f, p)| (f * input.dt_s[k], p))
                .collect();
            let n = grid.len() - 3; // not a multiple of 8: the scalar tail runs
            let run = |variant: &dyn Fn(&mut [f64])| {
                let mut out = vec![f64::INFINITY; n];
                variant(&mut out);
                out.iter().map(|v| v.to_bits()).collect::<Vec<u64>>()
            };
            let start = 2;
            let job = KernelJob {
                input,
                k,
                controls: &controls,
                cols: &cols,
                start,
                next: &next,
            };
            let base = run(&|out| stage_kernel_body::<true>(&job, out));
            let finite = base
                .iter()
                .filter(|&&b| f64::from_bits(b).is_finite())
                .count();
            assert!(finite > n / 2, "{label}: {finite} of {n} finite");
            // The plain recursion, point by point.
            let plain: Vec<u64> = (start..start + n)
                .map(|i| {
                    let b = [cols.v[i], cols.r_dis[i], cols.r_chg[i]];
                    let next = Next {
                        stages: Some((&next, &next)),
                        running: true,
                    };
                    best_move_with(input, k, cols.x[i], &b, next).map_or(f64::INFINITY, |b| b.0)
                })
                .map(f64::to_bits)
                .collect();
            assert_eq!(plain, base, "{label}: plain recursion");
            let dispatched = run(&|out| stage_kernel(&job, out));
            assert_eq!(dispatched, base, "{label}: dispatched");
            if cols.resistive {
                let fast = run(&|out| stage_kernel_body::<false>(&job, out));
                assert_eq!(fast, base, "{label}: resistive body");
            }
            #[cfg(target_arch = "x86_64")]
            {
                if std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512vl")
                {
                    // SAFETY: checked just above.
                    let auto = run(&|out| unsafe { stage_kernel_avx512_auto::<true>(&job, out) });
                    assert_eq!(auto, base, "{label}: AVX-512, compiled");
                    if cols.resistive {
                        // SAFETY: checked just above.
                        let by_hand = run(&|out| unsafe { stage_kernel_avx512(&job, out) });
                        assert_eq!(by_hand, base, "{label}: AVX-512, by hand");
                    }
                }
                if std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                {
                    // SAFETY: checked just above.
                    let wide = run(&|out| unsafe { stage_kernel_avx2::<true>(&job, out) });
                    assert_eq!(wide, base, "{label}: AVX2");
                }
            }
        }
    }

    #[test]
    fn results_are_bit_identical_for_one_two_and_three_threads() {
        let input = p2_jn1015();
        let run = |threads: usize| {
            crate::threads::Threads::from_count(threads)
                .install(|| solve(&input, 201, &mut super::super::Silent).unwrap())
        };
        let one = run(1);
        assert_eq!(one, run(2));
        assert_eq!(one, run(3));
    }

    #[test]
    fn the_forward_pass_stays_in_the_window_and_lands_in_the_final_window() {
        let mut silent = super::super::Silent;
        let input = p2_jn1015();
        for points in [11, 101, 1001] {
            let sol = solve(&input, points, &mut silent).unwrap();
            assert!(
                sol.soc
                    .iter()
                    .all(|&x| x >= input.soc_min - 1e-12 && x <= input.soc_max + 1e-12)
            );
            let last = *sol.soc.last().unwrap();
            assert!(
                last >= input.soc_final_min - 1e-12 && last <= input.soc_final_max + 1e-12,
                "{points}: {last}"
            );
            assert!(sol.fuel_g.is_finite() && sol.fuel_g > 0.0);
        }
    }

    #[test]
    fn an_unreachable_final_window_is_reported() {
        let mut silent = super::super::Silent;
        let input = tiny((0.95, 0.99)); // above SOC_max: unreachable
        assert!(matches!(
            solve(&input, 61, &mut silent),
            Err(DpError::Unreachable { .. })
        ));
    }

    /// Bad battery tables, steps and stage tables are refused with the array,
    /// the index and what was expected.
    #[test]
    fn bad_values_are_refused_by_name() {
        type Edit = fn(&mut DpInput);
        let cases: [(Edit, &str); 8] = [
            (|i| i.voc_v[1] = f64::NAN, "voc_v[1] = NaN"),
            (|i| i.voc_v[0] = 0.0, "voc_v[0] = 0"),
            (|i| i.r_charge_ohm[1] = -0.1, "r_charge_ohm[1] = -0.1"),
            (
                |i| i.r_discharge_ohm[0] = f64::INFINITY,
                "r_discharge_ohm[0] = inf",
            ),
            (|i| i.dt_s[3] = 0.0, "dt_s[3] = 0"),
            (
                |i| i.fuel_g_per_s[3 * 3 + 2] = -1.0,
                "fuel_g_per_s[3, 2] = -1",
            ),
            (
                |i| i.battery_power_w[4] = f64::NAN,
                "battery_power_w[1, 1] = NaN",
            ),
            (
                |i| i.current_max_charge_a = f64::NAN,
                "current limits must be > 0 A",
            ),
        ];
        for (edit, expected) in cases {
            let mut input = tiny((0.4, 0.6));
            edit(&mut input);
            let message = input.validate().unwrap_err();
            assert!(message.contains(expected), "{message:?} lacks {expected:?}");
        }
        // NaN fuel marks an infeasible control, whatever its power.
        let mut input = tiny((0.4, 0.6));
        input.fuel_g_per_s[4] = f64::NAN;
        input.battery_power_w[4] = f64::NAN;
        assert_eq!(input.validate(), Ok(()));
    }
}
