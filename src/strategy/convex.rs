//! Convex energy management (Murgovski, Johannesson, Egardt; Nüesch,
//! Elbert, Flankl, Onder, Guzzella 2014): for a fixed engine on/off and gear
//! sequence, the optimum of the continuous power split as a second-order cone
//! program solved with clarabel, cross-checking DP without a SOC grid.
//!
//! **The modes** (engine on/off, gear per step) come from DP's plan or the
//! OOL rule's ([`ModeSource`]). At step k the controls of that mode are the
//! stage table's samples of the embedded model — the engine map at that
//! step's engine speed composed with the machines' and the gearbox's losses —
//! with their battery terminal power P_b and fuel rate.
//!
//! **Per step, convex models fitted by least squares** (faer,
//! [`crate::fit::convex_quadratic`]): with the engine on, ṁ_f,k ≈ a₀ + a₁·P_b +
//! a₂·P_b², a₂ ≥ 0, over the mode's samples that burn fuel within a trust
//! region around the mode plan's own P_b (±15 % of the mode's power range,
//! halved while R² < 0.99: one quadratic over the whole range misses the
//! curvature at full load and where a clutch slips, and cost 3 % of fuel);
//! P_b is bounded to that region. The fits' smallest R² and largest error are
//! reported, and so are the engine map's own per-speed quadratic fits
//! ([`engine_fuel_fit`]). With the engine off (or too few samples) P_b is fixed
//! and the fuel is its sample's. The per-step fit is of the composed
//! powertrain (engine at that step's speed, machines, gears, as the stage
//! table holds them), not of the engine and machine maps separately: one
//! convex model per step that is exactly the embedded model's at its samples.
//!
//! **The battery** (seed (2.33)–(2.37), zero-RC, V_oc and R at the target SOC):
//! chemical power P_c = V_oc·I = P⁺ − P⁻ (P⁺, P⁻ ≥ 0, discharge and charge),
//! internal loss R·I², so P_c − P_b = ρ_d·P⁺² + ρ_c·P⁻² with ρ = R/V_oc²; relaxed
//! to P_c − P_b ≥ ρ_d·P⁺² + ρ_c·P⁻², a rotated second-order cone
//! ‖(2√ρ_d P⁺, 2√ρ_c P⁻, y − 1)‖ ≤ y + 1, y = P_c − P_b. Stored energy E
//! (E = 3.6·Q·V_oc·SOC kJ) follows E_{k+1} = E_k − Δt_k·(P⁺ − η_c·P⁻): linear.
//! Window and current limits are bounds; the final energy equals the target's.
//! Units inside the program: kW, kJ, s (for conditioning).
//!
//! **Tightness.** At the optimum the cone should be active (the relaxation
//! exact): the largest slack y − ρ_d P⁺² − ρ_c P⁻² is reported in W, and the
//! result says whether it is below [`TIGHT_W`].
//!
//! **Back to controls.** At each step the mode's control whose embedded SOC
//! step lands nearest the optimum's energy trajectory (so rounding errors do
//! not accumulate); the plan is replayed on the plant like every strategy, and
//! when the plant misses the target window the final energy is shifted by the
//! measured offset and the program solved again (as DP does).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use serde::Serialize;

use super::dp::{Dp, DpParams};
use super::ool::{OolParams, OolRule};
use super::plant::plan_on_plant;
use super::{Observer, Plan, Problem, Strategy, StrategyError};
use crate::fit::{ConvexQuadratic, convex_quadratic, engine_fuel_fit};
use crate::param::{ParamError, pair};

/// Speeds × torques of the engine-map fit reported with every run.
const ENGINE_FIT_SPEEDS: usize = 20;
const ENGINE_FIT_TORQUES: usize = 40;

/// Where the engine on/off and gear sequence comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ModeSource {
    /// DP's plan (with [`ConvexParams::mode_dp`]).
    Dp,
    /// The OOL rule's plan (with [`ConvexParams::mode_ool`]).
    Ool,
}

/// Parameters of the convex strategy.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConvexParams {
    /// Source of the modes.
    pub modes: ModeSource,
    /// SOC points of the DP that gives the modes (the `dp` parameters'
    /// `soc_points` otherwise).
    #[serde(default)]
    pub dp_soc_points: Option<usize>,
    /// The mode DP's parameters, as a dp preset's `[dp]` (`[convex.dp]`);
    /// `None`: the embedded dp preset's.
    #[serde(default)]
    pub dp: Option<DpParams>,
    /// The OOL rule's parameters for `modes = "ool"` (`[convex.ool]`);
    /// `None`: the embedded ool preset's.
    #[serde(default)]
    pub ool: Option<OolParams>,
    /// Interior-point iterations at most.
    pub max_iterations: u32,
    /// Memory the mode DP may use \[bytes\]; `None`: the machine's default.
    #[serde(default)]
    pub max_memory_bytes: Option<u64>,
}

impl ConvexParams {
    /// The DP that gives the modes: `dp` (or the dp preset's), with
    /// `dp_soc_points` and `max_memory_bytes` where given.
    pub fn mode_dp(&self) -> DpParams {
        let base = self.dp.unwrap_or_else(super::preset::dp_params);
        DpParams {
            soc_points: self.dp_soc_points.unwrap_or(base.soc_points),
            max_memory_bytes: self.max_memory_bytes.or(base.max_memory_bytes),
            ..base
        }
    }

    /// The OOL rule that gives the modes: `ool`, or the ool preset's.
    pub fn mode_ool(&self) -> OolParams {
        self.ool.unwrap_or_else(super::preset::ool_params)
    }

    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), ParamError> {
        if let Some(points) = self.dp_soc_points
            && !(3..=100_001).contains(&points)
        {
            return Err(ParamError::new(
                "dp_soc_points",
                "must be in 3–100001",
                points,
            ));
        }
        if let (Some(points), Some(_)) = (self.dp_soc_points, self.dp) {
            return Err(ParamError::new(
                "dp_soc_points",
                "must not be given with [convex.dp]: give the mode DP's grid once, dp_soc_points or [convex.dp] soc_points",
                points,
            ));
        }
        if let Some(dp) = &self.dp {
            dp.validate().map_err(|e| e.within("dp"))?;
        }
        if self.max_memory_bytes == Some(0) {
            return Err(ParamError::new("max_memory_bytes", "must be positive", 0));
        }
        if let Some(ool) = &self.ool {
            ool.validate().map_err(|e| e.within("ool"))?;
        }
        if !(1..=10_000).contains(&self.max_iterations) {
            return Err(ParamError::new(
                "max_iterations",
                "must be in 1–10000",
                self.max_iterations,
            ));
        }
        Ok(())
    }
}

/// Why the convex program could not be set up or solved.
#[derive(Debug, thiserror::Error)]
pub enum ConvexError {
    /// clarabel refused the program's data.
    #[error("convex program: {0}")]
    Setup(#[from] clarabel::solver::SolverError),
    /// clarabel ended with another status than `Solved`.
    #[error(
        "the convex program was not solved: clarabel status {status:?} after {iterations} iterations{}",
        if matches!(status, SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible) {
            " (no power split of these modes reaches the final SOC within the window and limits)"
        } else {
            ""
        }
    )]
    NotSolved {
        /// clarabel's status.
        status: SolverStatus,
        /// Its iterations.
        iterations: u32,
    },
    /// The battery has no value at the target SOC.
    #[error("battery at SOC {soc}: {limit}")]
    Battery {
        /// The SOC.
        soc: f64,
        /// Why.
        limit: crate::components::battery::BatteryLimit,
    },
    /// The engine map could not be fitted.
    #[error("engine map fit: {0}")]
    EngineFit(#[from] crate::fit::FitError),
    /// The mode plan does not have one control per step.
    #[error("the mode plan has {controls} controls for {steps} steps")]
    ModePlan {
        /// Controls given.
        controls: usize,
        /// Steps.
        steps: usize,
    },
    /// Sizing needs a cycle that covers a distance.
    #[error("the cycle covers no distance")]
    NoDistance,
}

impl From<ConvexError> for StrategyError {
    fn from(error: ConvexError) -> Self {
        Self::Convex(Box::new(error))
    }
}

/// A cone slack below this (W) counts as tight.
pub const TIGHT_W: f64 = 1.0;

/// What the convex strategy found, beside the controls.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConvexFacts {
    /// Source of the modes.
    pub modes: ModeSource,
    /// clarabel's status of the last solve (`Solved`).
    pub solver_status: String,
    /// Interior-point iterations of the last solve.
    pub solver_iterations: u32,
    /// clarabel's solve time of the last solve \[s\].
    pub solve_time_s: f64,
    /// Programs solved (plant corrections included).
    pub solves: usize,
    /// Fuel of the optimum on the fitted models \[g\].
    pub objective_fuel_g: f64,
    /// Steps with a fitted fuel model (the rest have P_b fixed).
    pub fitted_steps: usize,
    /// The smallest R² of the per-step fits (over steps whose samples vary).
    pub fit_r2_min: f64,
    /// The largest fit error \[g/s\].
    pub fit_max_error_g_per_s: f64,
    /// The engine map's per-speed quadratic fits ([`engine_fuel_fit`]): the smallest R².
    pub engine_fit_r2_min: Option<f64>,
    /// … and their largest error \[g/s\].
    pub engine_fit_max_error_g_per_s: Option<f64>,
    /// The largest battery-cone slack at the optimum \[W\].
    pub cone_slack_max_w: f64,
    /// Step of that slack.
    pub cone_slack_step: usize,
    /// Every slack below [`TIGHT_W`].
    pub relaxation_tight: bool,
    /// The modes' DP or OOL plan, when the modes came from a plan.
    pub mode_plan_strategy: String,
}

/// The convex strategy.
pub struct Convex {
    /// Preset name.
    pub name: String,
    /// Parameters.
    pub params: ConvexParams,
}

/// Half-width of the trust region around the planned battery power, as a
/// fraction of the mode's power range.
const TRUST_REGION: f64 = 0.15;

/// The R² a step's fit should reach before its region stops shrinking.
const FIT_R2: f64 = 0.99;

/// Samples below which a step's region is not shrunk further.
const MIN_FIT_SAMPLES: usize = 7;

/// The model of one step.
#[derive(Debug, Clone)]
struct StepModel {
    /// P_b range \[kW\] (equal ends: fixed).
    lo_kw: f64,
    hi_kw: f64,
    /// ṁ_f(P_b \[kW\]) \[g/s\]; `None`: the fixed sample's fuel `fixed_fuel`.
    fit: Option<ConvexQuadratic>,
    fixed_fuel: f64,
    /// The mode's controls and their P_b \[W\].
    candidates: Vec<(usize, f64)>,
}

/// The battery as the program sees it.
#[derive(Debug, Clone, Copy)]
struct BatteryModel {
    /// kJ per unit SOC: 3.6·Q·V_oc.
    kj_per_soc: f64,
    rho_dis: f64,
    rho_chg: f64,
    eta_chg: f64,
    /// η_d: a discharge of chemical power P takes P/η_d from the stored energy.
    eta_dis: f64,
    p_dis_max_kw: f64,
    p_chg_max_kw: f64,
    soc_min: f64,
    soc_max: f64,
}

/// The solution of one program.
#[derive(Debug, Clone)]
struct Solved {
    /// P_b per step \[kW\] (read by the tests; the controls follow `soc`).
    #[cfg_attr(not(test), allow(dead_code))]
    p_b_kw: Vec<f64>,
    /// SOC after each step.
    soc: Vec<f64>,
    objective_fuel_g: f64,
    /// σ (1 without sizing).
    scale: f64,
    /// The objective with its constant (EUR when sizing, else g).
    objective_eur: f64,
    status: SolverStatus,
    iterations: u32,
    solve_time_s: f64,
    slack_max_w: f64,
    slack_step: usize,
}

/// Per-step models from the mode sequence of `plan`.
fn step_models(problem: &Problem, plan: &[usize]) -> Vec<StepModel> {
    let t = &problem.table;
    let pt = problem.powertrain.as_ref();
    (0..t.n_steps)
        .map(|k| {
            let d = &problem.demands[k];
            let mode = pt.describe(d, plan[k]);
            let candidates: Vec<(usize, f64, f64)> = (0..t.n_controls)
                .filter_map(|u| {
                    let (fuel, p) = t.get(k, u)?;
                    let m = pt.describe(d, u);
                    (m.engine_on == mode.engine_on && m.gear == mode.gear).then_some((u, fuel, p))
                })
                .collect();
            // A trust region around the planned control's battery power: a
            // quadratic fits the fuel curve there far better than over the
            // mode's whole range.
            let planned_p = t.get(k, plan[k]).map_or(0.0, |e| e.1);
            let (full_lo, full_hi) = candidates
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), c| {
                    (a.min(c.2), b.max(c.2))
                });
            // Where the curve bends inside the region (full load, a clutch
            // starting to slip), the region is halved until the quadratic fits
            // (R² ≥ FIT_R2) or only a few samples are left.
            let mut reach = TRUST_REGION * (full_hi - full_lo);
            // (fit, P_b range) of the last region that could be fitted.
            let mut chosen: Option<(ConvexQuadratic, f64, f64)> = None;
            if mode.engine_on {
                loop {
                    let burning: Vec<&(usize, f64, f64)> = candidates
                        .iter()
                        .filter(|c| c.1 > 0.0 && (c.2 - planned_p).abs() <= reach)
                        .collect();
                    let (lo, hi) = burning
                        .iter()
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), c| {
                            (a.min(c.2), b.max(c.2))
                        });
                    if burning.len() < 3 || hi - lo <= 1.0 {
                        break;
                    }
                    let xs: Vec<f64> = burning.iter().map(|c| c.2 / 1000.0).collect();
                    let ys: Vec<f64> = burning.iter().map(|c| c.1).collect();
                    let Ok(fit) = convex_quadratic(&xs, &ys) else {
                        break;
                    };
                    chosen = Some((fit, lo, hi));
                    if fit.r2 >= FIT_R2 || burning.len() <= MIN_FIT_SAMPLES {
                        break;
                    }
                    reach *= 0.5;
                }
            }
            let fit = chosen.map(|c| c.0);
            let planned = t.get(k, plan[k]).unwrap_or((0.0, 0.0));
            let (lo_kw, hi_kw) = match chosen {
                Some((_, lo, hi)) => (lo / 1000.0, hi / 1000.0),
                None => (planned.1 / 1000.0, planned.1 / 1000.0),
            };
            StepModel {
                lo_kw,
                hi_kw,
                fit,
                fixed_fuel: planned.0,
                candidates: candidates.iter().map(|c| (c.0, c.2)).collect(),
            }
        })
        .collect()
}

/// Builds and solves the program: the energy from `soc0` to `soc_final`.
fn solve_program(
    models: &[StepModel],
    dt: &[f64],
    battery: &BatteryModel,
    (soc0, soc_final): (f64, f64),
    max_iterations: u32,
) -> Result<Solved, StrategyError> {
    solve_scaled(models, dt, battery, (soc0, soc_final), max_iterations, None)
}

/// Battery sizing: the pack scaled by σ (strings in parallel: capacity and
/// current limits ×σ, resistance ÷σ, voltage unchanged), σ a variable, and
/// the objective fuel·`euro_per_g` + σ·`euro_per_scale` \[EUR\].
#[derive(Debug, Clone, Copy, PartialEq)]
struct Sizing {
    euro_per_g: f64,
    euro_per_scale: f64,
    scale_range: (f64, f64),
}

/// [`solve_program`] with the pack scale σ as variable `4N` — pinned to 1
/// without `sizing`. Scaled, the energy bounds and the initial and final
/// energy are σ times the nominal ones and the cone reads
/// ρ_d·P⁺² + ρ_c·P⁻² ≤ σ·y: ‖(2√ρ_d P⁺, 2√ρ_c P⁻, y − σ)‖ ≤ y + σ.
fn solve_scaled(
    models: &[StepModel],
    dt: &[f64],
    battery: &BatteryModel,
    (soc0, soc_final): (f64, f64),
    max_iterations: u32,
    sizing: Option<Sizing>,
) -> Result<Solved, StrategyError> {
    let v = Vars { n: models.len() };
    let weight = sizing.map_or(1.0, |z| z.euro_per_g);
    let (p, q, constant) = objective(models, dt, v, weight, sizing);
    let mut rows = Rows::default();
    let zero_rows = rows.equalities(models, dt, battery, v, (soc0, soc_final), sizing);
    let nonneg_rows = rows.bounds(models, battery, v, sizing);
    rows.battery_cones(battery, v);
    let (a, b) = rows.matrix(v);
    let mut cones = vec![
        SupportedConeT::ZeroConeT(zero_rows),
        SupportedConeT::NonnegativeConeT(nonneg_rows),
    ];
    cones.extend((0..v.n).map(|_| SupportedConeT::SecondOrderConeT(4)));
    let settings = DefaultSettings {
        verbose: false,
        max_iter: max_iterations,
        ..DefaultSettings::default()
    };
    let mut solver =
        DefaultSolver::new(&p, &q, &a, &b, &cones, settings).map_err(ConvexError::from)?;
    solver.solve();
    let s = &solver.solution;
    if s.status != SolverStatus::Solved {
        return Err(ConvexError::NotSolved {
            status: s.status,
            iterations: s.iterations,
        }
        .into());
    }
    Ok(read_solution(models, dt, battery, v, s, (weight, constant)))
}

/// The program's variables per step k: P_b, P⁺, P⁻, E_k \[kW, kW, kW, kJ\],
/// then σ.
#[derive(Clone, Copy)]
struct Vars {
    n: usize,
}

impl Vars {
    fn count(self) -> usize {
        4 * self.n + 1
    }
    fn pb(self, k: usize) -> usize {
        4 * k
    }
    fn pp(self, k: usize) -> usize {
        4 * k + 1
    }
    fn pm(self, k: usize) -> usize {
        4 * k + 2
    }
    fn e(self, k: usize) -> usize {
        4 * k + 3
    }
    fn sigma(self) -> usize {
        4 * self.n
    }
}

/// The objective ½xᵀPx + qᵀx (fuel, weighted by `weight`, and the battery's
/// cost when sizing) and its constant \[g\].
fn objective(
    models: &[StepModel],
    dt: &[f64],
    v: Vars,
    weight: f64,
    sizing: Option<Sizing>,
) -> (CscMatrix<f64>, Vec<f64>, f64) {
    let mut p_diag = Vec::new();
    let mut q = vec![0.0; v.count()];
    let mut constant = 0.0;
    for (k, m) in models.iter().enumerate() {
        match &m.fit {
            Some(f) => {
                let [a0, a1, a2] = f.coefficients;
                constant += dt[k] * a0;
                q[v.pb(k)] = weight * dt[k] * a1;
                if a2 > 0.0 {
                    p_diag.push((v.pb(k), weight * 2.0 * dt[k] * a2));
                }
            }
            None => constant += dt[k] * m.fixed_fuel,
        }
    }
    if let Some(z) = sizing {
        q[v.sigma()] = z.euro_per_scale;
    }
    let p = CscMatrix::new_from_triplets(
        v.count(),
        v.count(),
        p_diag.iter().map(|d| d.0).collect(),
        p_diag.iter().map(|d| d.0).collect(),
        p_diag.iter().map(|d| d.1).collect(),
    );
    (p, q, constant)
}

/// The constraint matrix A and right-hand side b, row by row.
#[derive(Default)]
struct Rows {
    rows: Vec<usize>,
    cols: Vec<usize>,
    vals: Vec<f64>,
    b: Vec<f64>,
    row: usize,
}

impl Rows {
    fn put(&mut self, r: usize, c: usize, v: f64) {
        self.rows.push(r);
        self.cols.push(c);
        self.vals.push(v);
    }

    /// sign·x_c ≤ sign·(limit + per_sigma·σ), i.e. s = sign·(limit +
    /// per_sigma·σ − x_c) ≥ 0.
    fn bound(&mut self, v: Vars, c: usize, sign: f64, limit: f64, per_sigma: f64) {
        let row = self.row;
        self.put(row, c, sign);
        if per_sigma != 0.0 {
            self.put(row, v.sigma(), -sign * per_sigma);
        }
        self.b.push(sign * limit);
        self.row += 1;
    }

    /// Zero cone: the dynamics (E_0 = σ·E_nominal(SOC₀)), the fixed powers,
    /// the final energy, and σ = 1 without sizing. Returns its rows.
    fn equalities(
        &mut self,
        models: &[StepModel],
        dt: &[f64],
        battery: &BatteryModel,
        v: Vars,
        (soc0, soc_final): (f64, f64),
        sizing: Option<Sizing>,
    ) -> usize {
        let n = v.n;
        for (k, &dt_k) in dt.iter().enumerate().take(n) {
            let row = self.row;
            self.put(row, v.e(k), 1.0);
            if k > 0 {
                self.put(row, v.e(k - 1), -1.0);
            } else {
                self.put(row, v.sigma(), -battery.kj_per_soc * soc0);
            }
            self.put(row, v.pp(k), dt_k / battery.eta_dis);
            self.put(row, v.pm(k), -battery.eta_chg * dt_k);
            self.b.push(0.0);
            self.row += 1;
        }
        if sizing.is_none() {
            let row = self.row;
            self.put(row, v.sigma(), 1.0);
            self.b.push(1.0);
            self.row += 1;
        }
        for (k, m) in models.iter().enumerate() {
            if m.fit.is_none() {
                let row = self.row;
                self.put(row, v.pb(k), 1.0);
                self.b.push(m.lo_kw);
                self.row += 1;
            }
        }
        let row = self.row;
        self.put(row, v.e(n - 1), 1.0);
        self.put(row, v.sigma(), -battery.kj_per_soc * soc_final);
        self.b.push(0.0);
        self.row += 1;
        self.row
    }

    /// Nonnegative cone: the power, energy and scale bounds. Returns its rows.
    fn bounds(
        &mut self,
        models: &[StepModel],
        battery: &BatteryModel,
        v: Vars,
        sizing: Option<Sizing>,
    ) -> usize {
        let first = self.row;
        let (e_min, e_max) = (
            battery.kj_per_soc * battery.soc_min,
            battery.kj_per_soc * battery.soc_max,
        );
        for (k, m) in models.iter().enumerate() {
            if m.fit.is_some() {
                self.bound(v, v.pb(k), 1.0, m.hi_kw, 0.0);
                self.bound(v, v.pb(k), -1.0, m.lo_kw, 0.0);
            }
            self.bound(v, v.pp(k), -1.0, 0.0, 0.0);
            self.bound(v, v.pm(k), -1.0, 0.0, 0.0);
            self.bound(v, v.pp(k), 1.0, 0.0, battery.p_dis_max_kw);
            self.bound(v, v.pm(k), 1.0, 0.0, battery.p_chg_max_kw);
            if k + 1 < v.n {
                self.bound(v, v.e(k), 1.0, 0.0, e_max);
                self.bound(v, v.e(k), -1.0, 0.0, e_min);
            }
        }
        if let Some(z) = sizing {
            self.bound(v, v.sigma(), 1.0, z.scale_range.1, 0.0);
            self.bound(v, v.sigma(), -1.0, z.scale_range.0, 0.0);
        }
        self.row - first
    }

    /// Second-order cones: y = P⁺ − P⁻ − P_b, σ·y ≥ ρ_d P⁺² + ρ_c P⁻².
    fn battery_cones(&mut self, battery: &BatteryModel, v: Vars) {
        let (sd, sc) = (2.0 * battery.rho_dis.sqrt(), 2.0 * battery.rho_chg.sqrt());
        for k in 0..v.n {
            let row = self.row;
            for (offset, sign) in [(0, -1.0), (1, 1.0)] {
                self.put(row + offset, v.pp(k), -1.0);
                self.put(row + offset, v.pm(k), 1.0);
                self.put(row + offset, v.pb(k), 1.0);
                self.put(row + offset, v.sigma(), sign);
                self.b.push(0.0);
            }
            self.put(row + 2, v.pp(k), -sd);
            self.b.push(0.0);
            self.put(row + 3, v.pm(k), -sc);
            self.b.push(0.0);
            self.row += 4;
        }
    }

    fn matrix(self, v: Vars) -> (CscMatrix<f64>, Vec<f64>) {
        let a = CscMatrix::new_from_triplets(self.row, v.count(), self.rows, self.cols, self.vals);
        (a, self.b)
    }
}

/// The solution: P_b and the SOC per step, the fuel on the fitted models, the
/// cones' largest slack.
fn read_solution(
    models: &[StepModel],
    dt: &[f64],
    battery: &BatteryModel,
    v: Vars,
    s: &clarabel::solver::DefaultSolution<f64>,
    (weight, constant): (f64, f64),
) -> Solved {
    let n = v.n;
    let x = &s.x;
    let scale = x[v.sigma()];
    let (mut slack_max_w, mut slack_step) = (0.0f64, 0);
    for k in 0..n {
        let y = x[v.pp(k)] - x[v.pm(k)] - x[v.pb(k)];
        let loss =
            (battery.rho_dis * x[v.pp(k)].powi(2) + battery.rho_chg * x[v.pm(k)].powi(2)) / scale;
        let slack = (y - loss) * 1000.0;
        if slack > slack_max_w {
            (slack_max_w, slack_step) = (slack, k);
        }
    }
    Solved {
        p_b_kw: (0..n).map(|k| x[v.pb(k)]).collect(),
        soc: (0..n)
            .map(|k| x[v.e(k)] / (battery.kj_per_soc * scale))
            .collect(),
        objective_fuel_g: constant
            + models
                .iter()
                .enumerate()
                .filter_map(|(k, m)| {
                    m.fit.map(|f| {
                        let [_, a1, a2] = f.coefficients;
                        dt[k] * x[v.pb(k)] * (a1 + a2 * x[v.pb(k)])
                    })
                })
                .sum::<f64>(),
        scale,
        objective_eur: s.obj_val + weight * constant,
        status: s.status,
        iterations: s.iterations,
        solve_time_s: s.solve_time,
        slack_max_w,
        slack_step,
    }
}

/// The controls that track the optimum's SOC trajectory on the embedded model.
fn track(problem: &Problem, models: &[StepModel], solved: &Solved, plan: &[usize]) -> Vec<usize> {
    let mut soc = problem.soc_initial;
    models
        .iter()
        .enumerate()
        .map(|(k, m)| {
            let aim = solved.soc[k];
            let best = m
                .candidates
                .iter()
                .filter_map(|&(u, p)| problem.next_soc(k, soc, p).map(|x| (u, x)))
                .min_by(|a, b| (a.1 - aim).abs().total_cmp(&(b.1 - aim).abs()));
            let (u, next) = best.unwrap_or_else(|| {
                let p = problem.table.get(k, plan[k]).map_or(0.0, |e| e.1);
                (plan[k], problem.next_soc(k, soc, p).unwrap_or(soc))
            });
            soc = next;
            u
        })
        .collect()
}

impl Convex {
    /// The battery at the target SOC.
    fn battery(problem: &Problem) -> Result<BatteryModel, StrategyError> {
        let b = problem.require_battery("the convex strategy")?;
        let pack = &b.pack;
        let x = problem.soc_target;
        let v = pack
            .open_circuit_v(x)
            .map_err(|limit| ConvexError::Battery { soc: x, limit })?;
        let r = |discharging: bool| {
            pack.r0_ohm(x, discharging)
                .map_err(|limit| ConvexError::Battery { soc: x, limit })
        };
        // The currents the zero-RC step allows at V_oc: the current limits and
        // the terminal-voltage window (ZeroRcStep), as chemical powers V_oc·I.
        let (r_dis, r_chg) = (r(true)?, r(false)?);
        let (v_min, v_max) = pack.voltage_window_v();
        let i_dis = pack
            .current_max_discharge_a
            .min(((v - v_min) / r_dis).max(0.0));
        let i_chg = pack
            .current_max_charge_a
            .min(((v_max - v) / r_chg).max(0.0));
        Ok(BatteryModel {
            kj_per_soc: 3.6 * pack.capacity_ah() * v,
            rho_dis: 1000.0 * r_dis / (v * v),
            rho_chg: 1000.0 * r_chg / (v * v),
            eta_chg: pack.coulombic_efficiency_charge,
            eta_dis: pack.coulombic_efficiency_discharge,
            p_dis_max_kw: v * i_dis / 1000.0,
            p_chg_max_kw: v * i_chg / 1000.0,
            soc_min: b.soc_min,
            soc_max: b.soc_max,
        })
    }
}

impl Strategy for Convex {
    fn name(&self) -> &str {
        &self.name
    }

    fn limit_memory(&mut self, bytes: u64) {
        self.params.max_memory_bytes = Some(bytes);
    }

    fn plan(&self, problem: &Problem, observer: &mut dyn Observer) -> Result<Plan, StrategyError> {
        problem.require_battery("the convex strategy")?;
        let (mode_plan, mode_strategy) = match self.params.modes {
            ModeSource::Dp => {
                let dp = Dp {
                    name: "dp".into(),
                    params: self.params.mode_dp(),
                };
                (dp.plan(problem, &mut super::Silent)?, "dp")
            }
            ModeSource::Ool => {
                let ool = OolRule {
                    name: "ool".into(),
                    params: self.params.mode_ool(),
                };
                (ool.plan(problem, &mut super::Silent)?, "ool")
            }
        };
        observer.on_progress(0.5);
        let mut plan = self.plan_with_modes(problem, &mode_plan.controls, mode_strategy)?;
        plan.evaluations += mode_plan.evaluations;
        observer.on_progress(1.0);
        Ok(plan)
    }
}

impl Convex {
    /// The convex plan for the engine on/off and gear sequence of
    /// `mode_controls` (a plan of another strategy, named by `source`).
    pub fn plan_with_modes(
        &self,
        problem: &Problem,
        mode_controls: &[usize],
        source: &str,
    ) -> Result<Plan, StrategyError> {
        let battery = Self::battery(problem)?;
        if mode_controls.len() != problem.table.n_steps {
            return Err(ConvexError::ModePlan {
                controls: mode_controls.len(),
                steps: problem.table.n_steps,
            }
            .into());
        }
        let models = step_models(problem, mode_controls);
        let fitted: Vec<&ConvexQuadratic> = models.iter().filter_map(|m| m.fit.as_ref()).collect();
        let fit_r2_min = fitted
            .iter()
            .filter(|f| f.max_error > 0.0)
            .map(|f| f.r2)
            .fold(1.0, f64::min);
        let fit_max_error = fitted.iter().map(|f| f.max_error).fold(0.0, f64::max);
        let engine_fit = problem
            .powertrain
            .engine()
            .map(|e| engine_fuel_fit(e, ENGINE_FIT_SPEEDS, ENGINE_FIT_TORQUES))
            .transpose()
            .map_err(ConvexError::from)?;
        let dt = &problem.table.dt_s;
        let target = problem.soc_target;
        let corrected = plan_on_plant(problem, |miss| {
            // The last aim moved by the plant's miss of the target.
            let aim = miss.map_or(target, |m| {
                (m.embedded_final + (target - m.plant_final))
                    .clamp(battery.soc_min, battery.soc_max)
            });
            let solved = solve_program(
                &models,
                dt,
                &battery,
                (problem.soc_initial, aim),
                self.params.max_iterations,
            )?;
            let controls = track(problem, &models, &solved, mode_controls);
            Ok((controls, aim, solved))
        })?;
        let (solved, solves) = (corrected.extra, corrected.solves);
        let facts = ConvexFacts {
            modes: self.params.modes,
            solver_status: format!("{:?}", solved.status),
            solver_iterations: solved.iterations,
            solve_time_s: solved.solve_time_s,
            solves,
            objective_fuel_g: solved.objective_fuel_g,
            fitted_steps: fitted.len(),
            fit_r2_min,
            fit_max_error_g_per_s: fit_max_error,
            engine_fit_r2_min: engine_fit.as_ref().map(|f| f.r2_min),
            engine_fit_max_error_g_per_s: engine_fit.as_ref().map(|f| f.max_error_g_per_s),
            cone_slack_max_w: solved.slack_max_w,
            cone_slack_step: solved.slack_step,
            relaxation_tight: solved.slack_max_w <= TIGHT_W,
            mode_plan_strategy: source.into(),
        };
        Ok(Plan {
            controls: corrected.controls,
            equivalence_factor: None,
            costate0: None,
            iterations: Some(solves),
            evaluations: (models.iter().map(|m| m.candidates.len()).sum::<usize>()) as u64,
            convex: Some(facts),
        })
    }
}

/// What a battery costs and what fuel costs, for [`Convex::size`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SizingCosts {
    /// Battery price \[EUR/kWh\].
    pub battery_eur_per_kwh: f64,
    /// Fuel price \[EUR/L\].
    pub fuel_eur_per_l: f64,
    /// Distance the battery serves, the cycle repeated \[km\].
    pub distance_km: f64,
    /// Range of the pack scale σ (strings in parallel relative to the preset).
    pub scale_range: (f64, f64),
}

impl SizingCosts {
    /// Checks the costs.
    pub fn validate(&self) -> Result<(), ParamError> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        for (key, value) in [
            ("battery_cost", self.battery_eur_per_kwh),
            ("fuel_price", self.fuel_eur_per_l),
            ("distance_km", self.distance_km),
        ] {
            if !positive(value) {
                return Err(ParamError::new(key, "must be positive", value));
            }
        }
        let (a, b) = self.scale_range;
        if !(positive(a) && a <= b && b.is_finite()) {
            return Err(ParamError::new(
                "scale_range",
                "must be 0 < low ≤ high",
                pair(a, b),
            ));
        }
        Ok(())
    }
}

/// The jointly optimal battery size and power split ([`Convex::size`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SizingResult {
    /// The costs assumed.
    pub costs: SizingCosts,
    /// σ*: the pack scale (strings in parallel relative to the preset).
    pub scale: f64,
    /// Pack energy at σ* \[kWh\] (V_oc at the target SOC × capacity).
    pub capacity_kwh: f64,
    /// The preset's \[kWh\].
    pub nominal_capacity_kwh: f64,
    /// Fuel on the cycle at σ* (fitted models) \[g\].
    pub fuel_g: f64,
    /// Fuel on the cycle with the preset's pack (same modes, fitted models) \[g\].
    pub nominal_fuel_g: f64,
    /// Fuel cost over the distance at σ* \[EUR\].
    pub fuel_cost_eur: f64,
    /// Battery cost at σ* \[EUR\].
    pub battery_cost_eur: f64,
    /// Their sum \[EUR\].
    pub total_cost_eur: f64,
    /// The same sum with the preset's pack \[EUR\].
    pub nominal_total_cost_eur: f64,
    /// clarabel's status, iterations and time of the sizing solve.
    pub solver_status: String,
    /// Iterations.
    pub solver_iterations: u32,
    /// \[s\].
    pub solve_time_s: f64,
    /// Largest cone slack at the optimum \[W\], and whether it is below [`TIGHT_W`].
    pub cone_slack_max_w: f64,
    /// Tight relaxation.
    pub relaxation_tight: bool,
}

impl Convex {
    /// Sizes the battery jointly with the power split (Murgovski, Johannesson,
    /// Sjöberg, Egardt 2012): the pack scaled by σ — capacity, current limits
    /// ×σ, resistance ÷σ — minimising the fuel cost over `distance_km` (the
    /// cycle repeated) plus the battery's cost, for the modes of
    /// `mode_controls` and the fits of the preset's powertrain. The vehicle's
    /// mass and the modes do not change with σ (stated in docs/strategies.md).
    pub fn size(
        &self,
        problem: &Problem,
        mode_controls: &[usize],
        costs: SizingCosts,
    ) -> Result<SizingResult, StrategyError> {
        costs.validate()?;
        let battery = Self::battery(problem)?;
        let models = step_models(problem, mode_controls);
        let distance_km = problem.cycle.stats().distance_m / 1000.0;
        if distance_km <= 0.0 {
            return Err(ConvexError::NoDistance.into());
        }
        let density = problem
            .powertrain
            .engine()
            .map_or(745.0, |e| e.fuel.density_g_per_l);
        let repetitions = costs.distance_km / distance_km;
        let nominal_kwh = battery.kj_per_soc / 3600.0;
        let sizing = Sizing {
            euro_per_g: costs.fuel_eur_per_l / density * repetitions,
            euro_per_scale: costs.battery_eur_per_kwh * nominal_kwh,
            scale_range: costs.scale_range,
        };
        let ends = (problem.soc_initial, problem.soc_target);
        let dt = &problem.table.dt_s;
        let sized = solve_scaled(
            &models,
            dt,
            &battery,
            ends,
            self.params.max_iterations,
            Some(sizing),
        )?;
        let nominal = solve_program(&models, dt, &battery, ends, self.params.max_iterations)?;
        let fuel_cost = |g: f64| g * sizing.euro_per_g;
        Ok(SizingResult {
            costs,
            scale: sized.scale,
            capacity_kwh: sized.scale * nominal_kwh,
            nominal_capacity_kwh: nominal_kwh,
            fuel_g: sized.objective_fuel_g,
            nominal_fuel_g: nominal.objective_fuel_g,
            fuel_cost_eur: fuel_cost(sized.objective_fuel_g),
            battery_cost_eur: sized.scale * sizing.euro_per_scale,
            total_cost_eur: sized.objective_eur,
            nominal_total_cost_eur: fuel_cost(nominal.objective_fuel_g) + sizing.euro_per_scale,
            solver_status: format!("{:?}", sized.status),
            solver_iterations: sized.iterations,
            solve_time_s: sized.solve_time_s,
            cone_slack_max_w: sized.slack_max_w,
            relaxation_tight: sized.slack_max_w <= TIGHT_W,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn battery(rho: f64) -> BatteryModel {
        BatteryModel {
            kj_per_soc: 1000.0,
            rho_dis: rho,
            rho_chg: rho,
            eta_chg: 1.0,
            eta_dis: 1.0,
            p_dis_max_kw: 1e3,
            p_chg_max_kw: 1e3,
            soc_min: 0.0,
            soc_max: 1.0,
        }
    }

    fn step(lo: f64, hi: f64, a: [f64; 3]) -> StepModel {
        StepModel {
            lo_kw: lo,
            hi_kw: hi,
            fit: Some(ConvexQuadratic {
                coefficients: a,
                r2: 1.0,
                max_error: 0.0,
            }),
            fixed_fuel: 0.0,
            candidates: Vec::new(),
        }
    }

    /// Two identical steps that must spend ΔE = 20 kJ from the battery
    /// between them, fuel 1 − 0.05·P_b (linear): by symmetry and the loss's
    /// convexity each step draws P_c = 10 kW, so P_b = P_c − ρ·P_c² =
    /// 10 − 0.01·100 = 9 kW and the fuel is 2·(1 − 0.45) = 1.1 g; the cone is
    /// tight.
    #[test]
    fn a_two_step_program_has_its_closed_form_solution() {
        let models = vec![step(-50.0, 50.0, [1.0, -0.05, 0.0]); 2];
        let solved = solve_program(&models, &[1.0, 1.0], &battery(0.01), (0.5, 0.48), 100).unwrap();
        assert_eq!(solved.status, SolverStatus::Solved);
        // The objective is flat in the split (a deviation δ costs 0.001·δ² g),
        // so each step's power is only as exact as the solver's gap allows;
        // their sum and the fuel are exact.
        assert!((solved.p_b_kw.iter().sum::<f64>() - 18.0).abs() < 1e-6);
        for p in &solved.p_b_kw {
            assert!((p - 9.0).abs() < 1e-3, "{p}");
        }
        assert!(
            (solved.objective_fuel_g - 1.1).abs() < 1e-6,
            "{}",
            solved.objective_fuel_g
        );
        assert!((solved.soc[1] - 0.48).abs() < 1e-9);
        assert!(solved.slack_max_w < 1e-3, "{}", solved.slack_max_w);
    }

    /// The most power one step can draw is the matched load: P_b = 1/(4ρ) at
    /// P_c = 1/(2ρ) (maximise P_b with fuel −P_b and energy to spare).
    #[test]
    fn the_battery_cone_gives_the_matched_load() {
        let rho = 0.02;
        let models = vec![step(-100.0, 100.0, [0.0, -1.0, 0.0])];
        let solved =
            solve_program(&models, &[1.0], &battery(rho), (0.5, 0.5 - 0.025), 100).unwrap();
        // P_c = ΔE/Δt = 25 kW = 1/(2ρ): P_b = 25 − 0.02·625 = 12.5 kW = 1/(4ρ).
        assert!(
            (solved.p_b_kw[0] - 12.5).abs() < 1e-5,
            "{}",
            solved.p_b_kw[0]
        );
        assert!(solved.slack_max_w < 1e-3);
    }

    /// An unreachable final energy is an error naming clarabel's status: 200 kJ
    /// into the pack in 2 s needs P_c = −100 kW, hence P_b ≤ −200 kW, but
    /// |P_b| ≤ 1 kW.
    #[test]
    fn an_infeasible_program_names_the_status() {
        let models = vec![step(-1.0, 1.0, [1.0, -0.05, 0.0]); 2];
        let e = solve_program(&models, &[1.0, 1.0], &battery(0.01), (0.5, 0.7), 100)
            .unwrap_err()
            .to_string();
        assert!(e.contains("Infeasible"), "{e}");
    }
}
