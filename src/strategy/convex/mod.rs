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
//! not accumulate); the plan is replayed on the plant like every strategy. The
//! first solve aims the final energy at the target shifted by the plant's
//! offset from the embedded model on the mode plan; when the plant still
//! misses the target window the aim is shifted by the measured miss and the
//! program solved again (as DP does).

use clarabel::solver::SolverStatus;
use serde::Serialize;

use super::dp::{Dp, DpParams};
use super::ool::{OolParams, OolRule};
use super::plant::{plan_on_plant, plant_soc_final};
use super::{Observer, Plan, Problem, Strategy, StrategyError};
use crate::fit::{ConvexQuadratic, engine_fuel_fit};
use crate::param::ParamError;

mod program;
mod sizing;
#[cfg(test)]
mod tests;

use program::{BatteryModel, Solved, StepModel, solve_program, step_models};
pub use sizing::{SizingCosts, SizingResult};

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
    /// Fuel of the optimum on the fitted models, with the starts' synchronisation fuel \[g\].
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

/// The embedded model's final SOC after `controls` (a control the stage
/// table lacks, or a step outside the window, holds the SOC).
fn embedded_soc_final(problem: &Problem, controls: &[usize]) -> f64 {
    controls
        .iter()
        .enumerate()
        .fold(problem.soc_initial, |soc, (k, &u)| {
            let p = problem.table.get(k, u).map_or(0.0, |e| e.1);
            problem.next_soc(k, soc, p).unwrap_or(soc)
        })
}

/// The fuel the starts of the mode plan `modes` burn synchronising the
/// engine \[g\] (a P2's, [`Problem::start_fuel_g`]): the modes fix where the
/// engine starts, so it is a constant of the program, added to its optimum.
fn mode_start_fuel_g(problem: &Problem, modes: &[usize]) -> f64 {
    let mut running = false;
    let mut grams = 0.0;
    for (k, &u) in modes.iter().enumerate() {
        let runs = problem.engine_runs(k, u);
        if runs && !running {
            grams += problem.start_fuel_g(k, u);
        }
        running = runs;
    }
    grams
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
        // The plant's offset from the embedded model, first measured on the
        // mode plan (whose SOC trajectory the optimum stays near): the first
        // solve then usually lands in the plant's window.
        let first_aim = (target + embedded_soc_final(problem, mode_controls)
            - plant_soc_final(problem, mode_controls)?)
        .clamp(battery.soc_min, battery.soc_max);
        let corrected = plan_on_plant(problem, |miss| {
            // The last aim moved by the plant's miss of the target.
            let aim = miss.map_or(first_aim, |m| {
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
            objective_fuel_g: solved.objective_fuel_g + mode_start_fuel_g(problem, mode_controls),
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
