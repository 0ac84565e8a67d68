//! Validation against the chassis dynamometer: the EPA test procedures run
//! on the presets and compared with EPA's measurements of the presets' own
//! test vehicles (`validation/epa_tests.csv`, rows of the EPA Test Car List
//! 2022; `validation/README.md` has the provenance), and, out of sample, of
//! their siblings: other test vehicles with the same powertrain, on whose
//! dynamometer settings (test weight, target coast-down coefficients, speed
//! ratio) the preset is run ([`Role`]).
//!
//! - **FTP-75** (40 CFR 86.144-94, 600.114): the UDDS cold (bag 1: 0–505 s,
//!   bag 2: 505–1369 s), a 10-minute soak with the engine off, then hot: bag 3
//!   (the first 505 s again) and, for the hybrids EPA tests with four bags
//!   (SAE J1711; the Test Car List's `FE Bag 4`), bag 4 (505–1369 s again).
//!   The soak is not a step of the cycle (the key is off: nothing to plan),
//!   so the test is planned as one cycle, UDDS followed by the hot part.
//!   Fuel per distance is weighted 0.43 cold / 0.57 hot:
//!   FE = 1 / (0.43/FE₁₂ + 0.57/FE₃₄) (four bags) or 1 / (0.43/FE₁₂ + 0.57/FE₃₂)
//!   (three), FE_ij the fuel economy of bags i and j together.
//! - **HWFET** and **US06**, hot (after their preparation runs the engine is
//!   warm; the warm model is the hot one). Every test is driven within the
//!   regulation's ±2 mph ([`crate::sim::trace`]): where the vehicle lacks the
//!   power to follow the trace, as the Prius on US06, it falls behind at full
//!   power as EPA's driver did, and the SAE J2951 ratings of the driven trace
//!   are reported beside the measured ones.
//! - **Charge sustaining (SAE J1711).** The strategies end each test within
//!   their SOC tolerance of the initial SOC; the net energy change |NEC|/E_fuel
//!   is reported, and the fuel is the replay's SOC-corrected fuel
//!   ([`crate::sim::replay`](mod@crate::sim::replay)), distributed over the bags in proportion to
//!   their fuel (J1711 accepts the uncorrected figure when |NEC| ≤ 1 % of
//!   the fuel energy; the correction is then below that).

use std::sync::atomic::{AtomicBool, Ordering};

use serde::Serialize;

use crate::components::thermal::EngineThermal;
use crate::cycle::CycleError;
use crate::roadload::{LB_KG, Resistance};
use crate::sim::EnergyBalance;
use crate::sim::trace::{self, DriveRatings, TraceError};
use crate::sim::warmup::{self, Soak, WarmUp};
use crate::strategy::{
    self, GearOnly, Problem, ProblemError, ProblemOptions, Silent, StrategyError,
};
use crate::vehicle::{Vehicle, VehicleError};

mod procedure;
mod table;
#[cfg(test)]
mod tests;

pub use procedure::*;
pub use table::*;

/// The measured rows, embedded.
pub const MEASURED_CSV: &str = include_str!("../../validation/epa_tests.csv");

/// The tolerance on the simulated fuel economy of the reference controller (ECMS).
pub const TOLERANCE: f64 = 0.05;

/// The presets validated against measurements.
pub const VALIDATED_PRESETS: [&str; 3] = ["prius", "p2", "mazda3"];

/// The strategies each test of a hybrid runs: the bound, the reference, the
/// causal one. A vehicle without a battery has only its gear to choose
/// ([`GearOnly`], `gear_only`), which is then its reference.
pub const STRATEGIES: [&str; 3] = ["dp", "ecms", "aecms"];

/// The reference charge-sustaining controller of a hybrid, the one the
/// tolerance applies to and the one a sibling runs.
pub const REFERENCE: &str = "ecms";

/// An EPA test procedure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Procedure {
    /// FTP-75, cold start, bags (Test Procedure Cd 21).
    Ftp75,
    /// Highway fuel economy test (3).
    Hwfet,
    /// US06 supplemental FTP (90).
    Us06,
}

impl Procedure {
    /// Every procedure, in report order.
    pub const ALL: [Procedure; 3] = [Procedure::Ftp75, Procedure::Hwfet, Procedure::Us06];

    /// The name in reports.
    pub fn as_str(self) -> &'static str {
        match self {
            Procedure::Ftp75 => "ftp75",
            Procedure::Hwfet => "hwfet",
            Procedure::Us06 => "us06",
        }
    }

    /// The Test Car List's `Test Procedure Cd`.
    pub fn epa_code(self) -> u32 {
        match self {
            Procedure::Ftp75 => 21,
            Procedure::Hwfet => 3,
            Procedure::Us06 => 90,
        }
    }

    fn from_epa_code(code: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.epa_code() == code)
    }
}

/// Whose test vehicle a measurement is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// The preset's own test vehicle, whose data the preset is built on: the
    /// ±5 % tolerance applies.
    Preset,
    /// Another test vehicle with the preset's powertrain (another trim, or
    /// another car built on it): the preset run on the dynamometer settings
    /// of that vehicle (its test weight and target coast-down coefficients)
    /// with its speed ratio ([`Measurement::on_its_dynamometer`]), out of
    /// sample.
    Sibling,
}

impl Role {
    /// The name in the data and the reports.
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Preset => "preset",
            Role::Sibling => "sibling",
        }
    }
}

/// One measured test of a test vehicle: EPA's row, or the mean of its rows
/// where EPA ran the test more than once.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Measurement {
    /// The preset it validates.
    pub preset: String,
    /// The preset's own test vehicle or a sibling.
    pub role: Role,
    /// EPA's `Test Vehicle ID`.
    pub test_vehicle_id: String,
    /// Make and model as EPA lists them.
    pub vehicle: String,
    /// EPA's `Test Number`s, space-separated.
    pub test_number: String,
    /// Tests averaged.
    pub tests: usize,
    /// The procedure.
    pub procedure: Procedure,
    /// Equivalent test weight, the dynamometer's inertia \[lb\].
    pub test_weight_lb: f64,
    /// Target coast-down coefficients A \[lbf\], B \[lbf/mph\], C \[lbf/mph²\].
    pub target_coefficients: [f64; 3],
    /// EPA's `N/V Ratio`: engine speed per vehicle speed in top gear \[rpm/mph\].
    pub n_v_ratio: f64,
    /// The `N/V Ratio` of the preset's own test vehicle.
    pub preset_n_v_ratio: f64,
    /// Measured fuel economy `RND_ADJ_FE` \[mpg\] (unadjusted, not the label).
    pub mpg: f64,
    /// Bag fuel economies \[mpg\] (FTP-75: 3 or 4; US06: city and highway parts).
    pub bags_mpg: Vec<f64>,
    /// SAE J2951 inertia work ratio of the driven trace \[%\].
    pub inertia_work_ratio_pct: Option<f64>,
    /// SAE J2951 absolute speed change ratio \[%\].
    pub absolute_speed_change_ratio_pct: Option<f64>,
}

/// Why a validation cannot run.
#[derive(Debug, thiserror::Error)]
pub enum ValidationError {
    /// A row of the measured data is malformed.
    #[error("validation/epa_tests.csv, line {line}: {problem}")]
    Data {
        /// 1-based line.
        line: usize,
        /// What is wrong.
        problem: String,
    },
    /// No measurement for a preset.
    #[error("no EPA measurement for preset `{0}` (validated: {list})", list = VALIDATED_PRESETS.join(", "))]
    NotValidated(String),
    /// A preset does not load.
    #[error(transparent)]
    Vehicle(#[from] VehicleError),
    /// A cycle does not load.
    #[error(transparent)]
    Cycle(#[from] CycleError),
    /// The vehicle cannot drive the test within its tolerance.
    #[error(transparent)]
    Trace(#[from] TraceError),
    /// The problem cannot be set up.
    #[error(transparent)]
    Problem(#[from] ProblemError),
    /// The warm-up rules and the plan did not agree.
    #[error(
        "{preset}, FTP-75, {strategy}: the warm-up rules still asked for more engine-on steps after {rounds} plans"
    )]
    WarmUp {
        /// Preset.
        preset: String,
        /// Strategy.
        strategy: String,
        /// Plans made.
        rounds: usize,
    },
    /// A strategy failed.
    #[error("{preset}, {procedure}, {strategy}: {source}")]
    Strategy {
        /// Preset.
        preset: String,
        /// Strategy.
        strategy: String,
        /// Procedure.
        procedure: &'static str,
        /// Why.
        source: StrategyError,
    },
    /// A strategy preset does not load.
    #[error(transparent)]
    Preset(#[from] strategy::preset::PresetError),
    /// Stopped before every run was made ([`validate_until`]).
    #[error("stopped before every run was made")]
    Stopped,
}

/// The measured rows of `validation/epa_tests.csv`.
pub fn measurements() -> Result<Vec<Measurement>, ValidationError> {
    let mut reader = csv::Reader::from_reader(MEASURED_CSV.as_bytes());
    let headers = reader
        .headers()
        .map_err(|e| ValidationError::Data {
            line: 1,
            problem: e.to_string(),
        })?
        .clone();
    let column = |name: &str| {
        headers
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| ValidationError::Data {
                line: 1,
                problem: format!("no column `{name}`"),
            })
    };
    let c = column;
    let (role_column, weight, n_v, coefficients) = (
        c("role")?,
        c("Equivalent Test Weight (lbs.)")?,
        c("N/V Ratio")?,
        [
            c("Target Coef A (lbf)")?,
            c("Target Coef B (lbf/mph)")?,
            c("Target Coef C (lbf/mph**2)")?,
        ],
    );
    let (preset, id, make, model, number, code, fe) = (
        c("preset")?,
        c("Test Vehicle ID")?,
        c("Represented Test Veh Make")?,
        c("Represented Test Veh Model")?,
        c("Test Number")?,
        c("Test Procedure Cd")?,
        c("RND_ADJ_FE")?,
    );
    let bags = [
        c("FE Bag 1")?,
        c("FE Bag 2")?,
        c("FE Bag 3")?,
        c("FE Bag 4")?,
    ];
    let (iwr, ascr) = (
        c("DT-Inertia Work Ratio Rating")?,
        c("DT-Absolute Speed Change Ratg")?,
    );
    let mut out = Vec::new();
    for (i, record) in reader.records().enumerate() {
        let line = i + 2;
        let bad = |problem: String| ValidationError::Data { line, problem };
        let r = record.map_err(|e| bad(e.to_string()))?;
        let field = |j: usize| r.get(j).unwrap_or("").trim();
        let number_at = |j: usize| -> Result<Option<f64>, ValidationError> {
            let s = field(j);
            if s.is_empty() {
                return Ok(None);
            }
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .map(Some)
                .ok_or_else(|| bad(format!("`{}` is not a number: `{s}`", &headers[j])))
        };
        let code_value = field(code)
            .parse::<u32>()
            .map_err(|_| bad(format!("bad Test Procedure Cd `{}`", field(code))))?;
        let procedure = Procedure::from_epa_code(code_value).ok_or_else(|| {
            bad(format!(
                "procedure {code_value} is not FTP-75, HWFET or US06"
            ))
        })?;
        let mpg = number_at(fe)?.ok_or_else(|| bad("RND_ADJ_FE is empty".into()))?;
        let role = match field(role_column) {
            "preset" => Role::Preset,
            "sibling" => Role::Sibling,
            other => return Err(bad(format!("role `{other}`: expected preset or sibling"))),
        };
        let required =
            |j: usize| number_at(j)?.ok_or_else(|| bad(format!("`{}` is empty", &headers[j])));
        let test_weight_lb = required(weight)?;
        let n_v_ratio = required(n_v)?;
        if n_v_ratio <= 0.0 {
            return Err(bad(format!(
                "N/V Ratio {n_v_ratio}: expected a positive number"
            )));
        }
        let target_coefficients = [
            required(coefficients[0])?,
            required(coefficients[1])?,
            required(coefficients[2])?,
        ];
        let mut bags_mpg = Vec::new();
        for &b in &bags {
            if let Some(v) = number_at(b)? {
                bags_mpg.push(v);
            }
        }
        let m = Measurement {
            preset: field(preset).to_string(),
            role,
            test_vehicle_id: field(id).to_string(),
            vehicle: format!("{} {}", field(make), field(model)),
            test_number: field(number).to_string(),
            tests: 1,
            procedure,
            test_weight_lb,
            target_coefficients,
            n_v_ratio,
            preset_n_v_ratio: n_v_ratio,
            mpg,
            bags_mpg,
            inertia_work_ratio_pct: number_at(iwr)?,
            absolute_speed_change_ratio_pct: number_at(ascr)?,
        };
        let same =
            |o: &Measurement| o.test_vehicle_id == m.test_vehicle_id && o.procedure == m.procedure;
        match out.iter_mut().find(|o| same(o)) {
            Some(o) => o.add_test(&m).map_err(bad)?,
            None => out.push(m),
        }
    }
    for m in &mut out {
        m.average();
    }
    // A sibling's speed ratio is taken relative to its preset's own vehicle.
    let own: Vec<(String, f64)> = (out.iter())
        .filter(|m| m.role == Role::Preset)
        .map(|m| (m.preset.clone(), m.n_v_ratio))
        .collect();
    for m in out.iter_mut().filter(|m| m.role == Role::Sibling) {
        m.preset_n_v_ratio = (own.iter())
            .find(|(p, _)| *p == m.preset)
            .map(|&(_, n_v)| n_v)
            .ok_or_else(|| ValidationError::Data {
                line: 1,
                problem: format!(
                    "sibling {} of preset `{}`: no row of the preset's own test vehicle",
                    m.test_vehicle_id, m.preset
                ),
            })?;
    }
    Ok(out)
}

impl Measurement {
    /// Adds a repeat of the test to the sums [`average`](Self::average) divides.
    fn add_test(&mut self, other: &Measurement) -> Result<(), String> {
        if (self.preset.as_str(), self.role) != (other.preset.as_str(), other.role)
            || self.test_weight_lb != other.test_weight_lb
            || self.target_coefficients != other.target_coefficients
            || self.n_v_ratio != other.n_v_ratio
        {
            return Err(format!(
                "test {} of {} differs from test {} in preset, role, test weight, coefficients or N/V",
                other.test_number, other.test_vehicle_id, self.test_number
            ));
        }
        if self.bags_mpg.len() != other.bags_mpg.len() {
            return Err(format!(
                "test {} has {} bags, test {} of the same vehicle {}",
                other.test_number,
                other.bags_mpg.len(),
                self.test_number,
                self.bags_mpg.len()
            ));
        }
        self.test_number = format!("{} {}", self.test_number, other.test_number);
        self.tests += 1;
        self.mpg += other.mpg;
        for (b, o) in self.bags_mpg.iter_mut().zip(&other.bags_mpg) {
            *b += o;
        }
        let add = |a: &mut Option<f64>, b: Option<f64>| {
            *a = match (*a, b) {
                (Some(x), Some(y)) => Some(x + y),
                _ => None,
            }
        };
        add(
            &mut self.inertia_work_ratio_pct,
            other.inertia_work_ratio_pct,
        );
        add(
            &mut self.absolute_speed_change_ratio_pct,
            other.absolute_speed_change_ratio_pct,
        );
        Ok(())
    }

    /// The sums of [`add_test`](Self::add_test) as means.
    fn average(&mut self) {
        let n = self.tests as f64;
        self.mpg /= n;
        self.bags_mpg.iter_mut().for_each(|b| *b /= n);
        for x in [
            &mut self.inertia_work_ratio_pct,
            &mut self.absolute_speed_change_ratio_pct,
        ] {
            *x = x.map(|v| v / n);
        }
    }

    /// `preset` on this test vehicle's dynamometer: a sibling's test weight
    /// (the dynamometer's inertia) and target coast-down coefficients in
    /// place of the preset's own test vehicle's, and its final drive (ring
    /// to wheels for a power split) scaled by the two vehicles' N/V, so that
    /// the engine turns as fast at a speed as in the sibling; the preset
    /// unchanged for its own test vehicle, whose values it carries.
    pub fn on_its_dynamometer(&self, mut preset: Vehicle) -> Vehicle {
        if self.role == Role::Sibling {
            preset.road_load.mass_kg = self.test_weight_lb * LB_KG;
            preset.road_load.resistance = Resistance::from_epa_target(self.target_coefficients);
            let scale = self.n_v_ratio / self.preset_n_v_ratio;
            if let Some(f) = &mut preset.final_drive {
                f.ratio *= scale;
            }
            if let Some(ps) = &mut preset.power_split {
                ps.ring_to_wheels.ratio *= scale;
            }
        }
        preset
    }
}

/// One simulated test with one strategy, beside the measurement.
#[derive(Debug, Clone, Serialize)]
pub struct ValidationRow {
    /// Preset.
    pub preset: String,
    /// The preset's own test vehicle or a sibling (out of sample).
    pub role: Role,
    /// Tests EPA ran that the measured values average.
    pub measured_tests: usize,
    /// EPA's test vehicle, e.g. `TOYOTA PRIUS 16-ZV1H`.
    pub test_vehicle: String,
    /// Procedure.
    pub procedure: Procedure,
    /// Strategy.
    pub strategy: String,
    /// Simulated fuel economy \[mpg\] (SOC-corrected; the FTP composite).
    pub simulated_mpg: f64,
    /// Measured fuel economy \[mpg\].
    pub measured_mpg: f64,
    /// simulated / measured − 1 \[%\].
    pub error_pct: f64,
    /// Simulated bag fuel economies \[mpg\] (FTP-75).
    pub simulated_bags_mpg: Vec<f64>,
    /// Cold-start penalty: fuel per distance of bag 1 over bag 3 − 1 \[%\] (FTP-75).
    pub simulated_cold_start_penalty_pct: Option<f64>,
    /// The same from EPA's bag values \[%\].
    pub measured_cold_start_penalty_pct: Option<f64>,
    /// Fuel the cold engine's extra friction cost \[g\] (FTP-75).
    pub cold_friction_fuel_g: f64,
    /// Fuel the cold gearbox's extra losses cost \[g\] (FTP-75, a gearbox
    /// with `[gearbox.cold]`).
    pub cold_gearbox_fuel_g: f64,
    /// Fuel of a catalyst heating without usable power beyond what the
    /// warm engine's plan burns there \[g\] (FTP-75, an engine with
    /// `catalyst_heating_fuel_g_per_s`).
    pub catalyst_heating_fuel_g: f64,
    /// Plans made until the warm-up rules and the plan agreed (FTP-75; 0 on
    /// the hot tests).
    pub warm_up_rounds: usize,
    /// Time the warm-up rules required the engine on \[s\] (FTP-75; the
    /// catalyst heating included).
    pub warm_up_engine_on_s: f64,
    /// Measured bag fuel economies \[mpg\].
    pub measured_bags_mpg: Vec<f64>,
    /// |NEC| / E_fuel over the test (SAE J1711).
    pub nec_ratio: f64,
    /// Final − initial SOC.
    pub delta_soc: f64,
    /// Samples of the trace the vehicle could not follow and drove at full power.
    pub trace_samples_lowered: usize,
    /// Largest shortfall below the trace \[km/h\].
    pub trace_max_shortfall_kmh: f64,
    /// SAE J2951 ratings of the driven trace (simulated).
    pub simulated_ratings: DriveRatings,
    /// Measured inertia work ratio \[%\].
    pub measured_inertia_work_ratio_pct: Option<f64>,
    /// Measured absolute speed change ratio \[%\].
    pub measured_absolute_speed_change_ratio_pct: Option<f64>,
    /// Engine starts.
    pub engine_starts: usize,
    /// The energy audit of the run (warm engine; the cold start's fuel is on
    /// top: `cold_friction_fuel_g`, `cold_gearbox_fuel_g`,
    /// `catalyst_heating_fuel_g`) \[J\].
    pub audit: EnergyBalance,
    /// Wall time \[s\].
    pub runtime_s: f64,
}

impl ValidationRow {
    /// Whether the row is inside the ±5 % tolerance.
    pub fn within_tolerance(&self) -> bool {
        self.error_pct.abs() <= 100.0 * TOLERANCE
    }
}

/// Plans and replays with the controller's warm-up rules: the steps the rules
/// need the engine at (catalyst heating after the cold key-on, engine colder
/// than its threshold) are restricted to engine-on controls — those of a
/// catalyst heating without usable power to engine-off ones, its fuel
/// charged by the warm-up — and the run is
/// planned again until the restricted steps are the ones the rules need
/// along the run's own temperature ([`plan_until_the_rules_agree`]).
fn run_warming_up(
    problem: &mut Problem,
    base_table: &crate::powertrain::stage::StageTable,
    chosen: &dyn strategy::Strategy,
    thermal: &EngineThermal,
    soaks: &[Soak],
) -> Result<(strategy::RunResult, WarmUpSummary), WarmUpError> {
    // The catalyst heating after the key-on (the test's only cold start).
    let heating = warmup::catalyst_heating(thermal, &problem.demands, &[0]);
    let outcome =
        plan_until_the_rules_agree(problem, base_table, chosen, thermal, (soaks, &heating));
    problem.table = base_table.clone();
    outcome.map(|agreed| {
        let forced_s = (problem.demands.iter().enumerate())
            .filter(|&(k, _)| agreed.forced[k] || heating.get(k).copied().unwrap_or(false))
            .fold(0.0, |sum, (_, d)| sum + d.dt_s);
        let summary = WarmUpSummary {
            warm: agreed.plan.warm,
            plans: agreed.plans,
            forced_s,
        };
        (agreed.plan.result, summary)
    })
}

/// A cold test's warm-up: the temperature, the plans it took, the time the
/// rules required the engine.
struct WarmUpSummary {
    warm: WarmUp,
    plans: usize,
    forced_s: f64,
}

/// What [`plan_until_the_rules_agree`] ends with.
struct AgreedPlan {
    /// The plan made with the engine required at `forced`.
    plan: WarmPlan,
    /// The steps the engine was required at.
    forced: Vec<bool>,
    /// Plans made.
    plans: usize,
}

/// One plan with the engine required at `forced`: its run, its temperature
/// and the steps the rules need along that temperature.
struct WarmPlan {
    result: strategy::RunResult,
    warm: WarmUp,
    needed: Vec<bool>,
}

/// The rounds of [`run_warming_up`], marching forward in time because the
/// rules are causal: the first step the rules need but the plan was not
/// told of opens a forced interval [k, e), and its end e is the step where
/// the rules release the engine along the plan made with [k, e) forced (a
/// bracketed fixed point: forced longer, the engine warms sooner). Growing
/// the forced set by whatever the rules needed along the previous plan
/// instead would keep the engine on as long as the unforced plan, which
/// warms slowly, needed it: twice the rules' own time on the FTP-75.
/// `problem`'s table is `base_table` on entry; the last plan's restricted
/// table is left in it.
fn plan_until_the_rules_agree(
    problem: &mut Problem,
    base_table: &crate::powertrain::stage::StageTable,
    chosen: &dyn strategy::Strategy,
    thermal: &EngineThermal,
    (soaks, heating): (&[Soak], &[bool]),
) -> Result<AgreedPlan, WarmUpError> {
    let n = problem.demands.len();
    let mut plans = 0;
    let mut plan = |problem: &mut Problem, forced: &[bool]| {
        plans += 1;
        if plans > WARM_UP_PLANS {
            return Err(WarmUpError::Diverged);
        }
        problem.table = base_table.clone();
        problem.require_engine_on(forced);
        // A heating without usable power: the car drives on its battery.
        if thermal.catalyst_heating_fuel_g_per_s.is_some() {
            problem.require_engine_off(heating);
        }
        let result = strategy::run(problem, chosen, &mut Silent).map_err(WarmUpError::Strategy)?;
        let warm = warmup::warm_up(
            &problem.vehicle,
            thermal,
            &problem.demands,
            &result.replay,
            (FTP_AMBIENT_C, FTP_AMBIENT_C),
            soaks,
            heating,
        );
        let needed = warmup::engine_required(thermal, &warm, heating);
        Ok(WarmPlan {
            result,
            warm,
            needed,
        })
    };
    let with_interval = |forced: &[bool], k: usize, e: usize| {
        let mut f = forced.to_vec();
        f[k..e].iter_mut().for_each(|x| *x = true);
        f
    };
    // The step at or after k where the rules no longer need the engine.
    let release = |needed: &[bool], k: usize| (k..n).find(|&j| !needed[j]).unwrap_or(n);
    let mut forced = vec![false; n];
    let mut settled = 0;
    let mut current = plan(problem, &forced)?;
    loop {
        let Some(k) = (settled..n).find(|&k| current.needed[k] && !forced[k]) else {
            return Ok(AgreedPlan {
                plan: current,
                forced,
                plans,
            });
        };
        // e is too short at `lo` (released later), too long at `hi`.
        let (mut lo, mut hi) = (k, n + 1);
        let mut e = release(&current.needed, k).max(k + 1);
        loop {
            let trial = plan(problem, &with_interval(&forced, k, e))?;
            let r = release(&trial.needed, k);
            if r == e || (r > e && e == n) {
                current = trial;
                break;
            }
            if r > e {
                lo = e;
            } else {
                hi = e;
            }
            if hi - lo <= 1 {
                // No exact end between two neighbours: the longer one, so
                // that the rules hold everywhere.
                e = hi.min(n);
                current = plan(problem, &with_interval(&forced, k, e))?;
                break;
            }
            e = if r > lo && r < hi { r } else { (lo + hi) / 2 };
        }
        forced = with_interval(&forced, k, e);
        settled = e;
    }
}

/// Plans [`run_warming_up`] may make before it gives up.
const WARM_UP_PLANS: usize = 64;

/// Why a cold test could not be planned.
enum WarmUpError {
    Strategy(StrategyError),
    Diverged,
}

/// Runs `measurement`'s test on its preset with every strategy of
/// `strategies`; once `stop` is set, no further run starts.
pub fn validate_one(
    measurement: &Measurement,
    strategies: &[&str],
    stop: &AtomicBool,
) -> Result<Vec<ValidationRow>, ValidationError> {
    if stop.load(Ordering::Acquire) {
        return Err(ValidationError::Stopped);
    }
    let vehicle = measurement.on_its_dynamometer(Vehicle::preset(&measurement.preset)?);
    let four_bags = measurement.bags_mpg.len() >= 4;
    let test = test_cycle(measurement.procedure, four_bags)?;
    let options = ProblemOptions::default();
    let driven = trace::drivable(&vehicle, &test.cycle, &options.controls)?;
    let mut problem = Problem::new(vehicle.clone(), driven.cycle.clone(), options)?;
    let base_table = problem.table.clone();
    // FTP-75: a cold start at 25 °C, the soak before bag 3; the other tests are hot.
    let cold = measurement.procedure == Procedure::Ftp75;
    let soaks = if cold {
        vec![Soak {
            before_step: test.bags[2].0,
            duration_s: FTP_SOAK_S,
        }]
    } else {
        Vec::new()
    };
    let mut rows = Vec::new();
    let chosen_all: Vec<Box<dyn strategy::Strategy>> = if vehicle.battery.is_some() {
        // A sibling with the reference controller only.
        strategies
            .iter()
            .filter(|&&s| measurement.role == Role::Preset || s == REFERENCE)
            .map(|s| strategy::preset::load(s))
            .collect::<Result<_, _>>()?
    } else {
        vec![Box::new(GearOnly)]
    };
    for chosen in &chosen_all {
        if stop.load(Ordering::Acquire) {
            return Err(ValidationError::Stopped);
        }
        let name = chosen.name();
        let fail = |source| ValidationError::Strategy {
            preset: measurement.preset.clone(),
            strategy: name.to_string(),
            procedure: measurement.procedure.as_str(),
            source,
        };
        let (result, warm) = match &vehicle.engine_thermal {
            Some(thermal) if cold => {
                match run_warming_up(&mut problem, &base_table, chosen.as_ref(), thermal, &soaks) {
                    Ok((r, w)) => (r, Some(w)),
                    Err(WarmUpError::Strategy(source)) => return Err(fail(source)),
                    Err(WarmUpError::Diverged) => {
                        return Err(ValidationError::WarmUp {
                            preset: measurement.preset.clone(),
                            strategy: name.to_string(),
                            rounds: WARM_UP_PLANS,
                        });
                    }
                }
            }
            _ => (
                strategy::run(&problem, chosen.as_ref(), &mut Silent).map_err(fail)?,
                None,
            ),
        };
        let totals = &result.replay.totals;
        let bags = bags_of(
            &test.bags,
            &problem,
            &result,
            warm.as_ref().map(|w| &w.warm),
        );
        // HWFET and US06 are one bag: the whole test.
        let simulated_mpg = match measurement.procedure {
            Procedure::Ftp75 => ftp_composite(&bags).unwrap_or(0.0),
            _ => bags.first().map_or(0.0, |b| b.mpg),
        };
        let cold_fuel_g = warm.as_ref().map_or(0.0, |w| w.warm.cold_fuel_g);
        let warm_up_rounds = warm.as_ref().map_or(0, |w| w.plans);
        let warm_up_engine_on_s = warm.as_ref().map_or(0.0, |w| w.forced_s);
        let penalty = |b: &[f64]| (b.len() >= 3).then(|| 100.0 * (b[2] / b[0] - 1.0));
        let simulated_bags: Vec<f64> = bags.iter().map(|b| b.mpg).collect();
        rows.push(ValidationRow {
            preset: measurement.preset.clone(),
            role: measurement.role,
            measured_tests: measurement.tests,
            test_vehicle: format!("{} {}", measurement.vehicle, measurement.test_vehicle_id),
            procedure: measurement.procedure,
            strategy: name.to_string(),
            simulated_mpg,
            measured_mpg: measurement.mpg,
            error_pct: 100.0 * (simulated_mpg / measurement.mpg - 1.0),
            simulated_cold_start_penalty_pct: penalty(&simulated_bags),
            measured_cold_start_penalty_pct: match measurement.procedure {
                Procedure::Ftp75 => penalty(&measurement.bags_mpg),
                _ => None,
            },
            cold_friction_fuel_g: cold_fuel_g,
            cold_gearbox_fuel_g: warm.as_ref().map_or(0.0, |w| w.warm.cold_gearbox_fuel_g),
            catalyst_heating_fuel_g: warm
                .as_ref()
                .map_or(0.0, |w| w.warm.catalyst_heating_fuel_g),
            warm_up_rounds,
            warm_up_engine_on_s,
            simulated_bags_mpg: if bags.len() > 1 {
                simulated_bags
            } else {
                Vec::new()
            },
            measured_bags_mpg: measurement.bags_mpg.clone(),
            nec_ratio: totals.nec_ratio,
            delta_soc: totals.delta_soc,
            trace_samples_lowered: driven.changed_samples.len(),
            trace_max_shortfall_kmh: driven.max_shortfall_mps * 3.6,
            simulated_ratings: driven.ratings,
            measured_inertia_work_ratio_pct: measurement.inertia_work_ratio_pct,
            measured_absolute_speed_change_ratio_pct: measurement.absolute_speed_change_ratio_pct,
            engine_starts: totals.engine_starts,
            audit: totals.energy,
            runtime_s: result.runtime_s,
        });
    }
    Ok(rows)
}

/// Runs every measured test of `presets` (all validated presets when empty)
/// with `strategies`, in parallel over the tests in the current rayon pool.
pub fn validate(
    presets: &[String],
    strategies: &[&str],
) -> Result<Vec<ValidationRow>, ValidationError> {
    validate_until(presets, strategies, &AtomicBool::new(false))
}

/// [`validate`], stopping between runs once `stop` is set: the runs under
/// way finish, no other starts, and the result is
/// [`ValidationError::Stopped`].
pub fn validate_until(
    presets: &[String],
    strategies: &[&str],
    stop: &AtomicBool,
) -> Result<Vec<ValidationRow>, ValidationError> {
    use rayon::prelude::*;
    let all = measurements()?;
    for p in presets {
        if !all.iter().any(|m| &m.preset == p) {
            return Err(ValidationError::NotValidated(p.clone()));
        }
    }
    let chosen: Vec<&Measurement> = all
        .iter()
        .filter(|m| presets.is_empty() || presets.contains(&m.preset))
        .collect();
    let per_test: Vec<Vec<ValidationRow>> = chosen
        .par_iter()
        .with_max_len(1)
        .map(|m| validate_one(m, strategies, stop))
        .collect::<Result<_, _>>()?;
    let mut rows: Vec<ValidationRow> = per_test.into_iter().flatten().collect();
    let order = |r: &ValidationRow| {
        (
            VALIDATED_PRESETS
                .iter()
                .position(|p| *p == r.preset)
                .unwrap_or(usize::MAX),
            r.role == Role::Sibling,
            r.test_vehicle.clone(),
            Procedure::ALL.iter().position(|p| *p == r.procedure),
            strategies.iter().position(|s| *s == r.strategy),
        )
    };
    rows.sort_by_key(order);
    Ok(rows)
}
