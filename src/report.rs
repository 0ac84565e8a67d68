//! Reports: the stable JSON documents of the CLI and their text renderings.
//! Pure functions from results to strings, so they are tested directly.

use serde::Serialize;

use crate::cycle::{CycleStats, DriveCycle};
use crate::energy::{self, EnergyAnalysis, EnergyTerms};
use crate::roadload::Resistance;
use crate::vehicle::Vehicle;

/// Version of every JSON document hevopt prints; keys are only ever added.
pub const SCHEMA_VERSION: u32 = 1;

/// The `cycle` object of the JSON reports.
#[derive(Debug, Clone, Serialize)]
pub struct CycleSummary {
    /// Cycle name.
    pub name: String,
    /// Duration \[s\].
    pub duration_s: f64,
    /// Distance \[m\].
    pub distance_m: f64,
    /// Largest speed \[m/s\].
    pub max_speed_mps: f64,
    /// Distance / duration \[m/s\].
    pub mean_speed_mps: f64,
    /// Distance / time moving \[m/s\].
    pub mean_moving_speed_mps: f64,
    /// Share of the duration at standstill.
    pub idle_fraction: f64,
    /// Number of stops.
    pub stops: usize,
    /// Largest acceleration \[m/s²\].
    pub max_accel_mps2: f64,
    /// Largest deceleration (positive) \[m/s²\].
    pub max_decel_mps2: f64,
    /// Number of samples.
    pub samples: usize,
    /// Whether the cycle prescribes the gear.
    pub has_gear: bool,
    /// Whether the road has any grade.
    pub has_grade: bool,
}

impl CycleSummary {
    /// Summary of a cycle.
    pub fn new(cycle: &DriveCycle) -> Self {
        let s: CycleStats = cycle.stats();
        Self {
            name: cycle.name().to_string(),
            duration_s: s.duration_s,
            distance_m: s.distance_m,
            max_speed_mps: s.max_speed_mps,
            mean_speed_mps: s.mean_speed_mps,
            mean_moving_speed_mps: s.mean_moving_speed_mps,
            idle_fraction: s.idle_fraction,
            stops: s.stops,
            max_accel_mps2: s.max_accel_mps2,
            max_decel_mps2: s.max_decel_mps2,
            samples: s.samples,
            has_gear: cycle.gear().is_some(),
            has_grade: cycle.grade().iter().any(|&g| g != 0.0),
        }
    }
}

/// The `vehicle` object of the JSON reports. Parameters that the vehicle
/// does not use are `null`, never 0.
#[derive(Debug, Clone, Serialize)]
pub struct VehicleSummary {
    /// Vehicle name.
    pub name: String,
    /// M \[kg\].
    pub mass_kg: f64,
    /// M_eq \[kg\].
    pub equivalent_mass_kg: f64,
    /// C_d, when given physically.
    pub drag_coefficient: Option<f64>,
    /// A_f \[m²\], when given physically.
    pub frontal_area_m2: Option<f64>,
    /// c_r0, when given physically.
    pub rolling_c0: Option<f64>,
    /// c_r1 \[s/m\], when given physically.
    pub rolling_c1_s_per_m: Option<f64>,
    /// Coast-down A \[N\], when given as coast-down.
    pub coastdown_a_n: Option<f64>,
    /// Coast-down B \[N/(m/s)\], when given as coast-down.
    pub coastdown_b_n_per_mps: Option<f64>,
    /// Coast-down C \[N/(m/s)²\], when given as coast-down.
    pub coastdown_c_n_per_mps2: Option<f64>,
    /// ρ \[kg/m³\].
    pub air_density_kg_m3: f64,
    /// g \[m/s²\].
    pub gravity_mps2: f64,
    /// R_wh \[m\].
    pub wheel_radius_m: f64,
}

impl VehicleSummary {
    /// Summary of a vehicle.
    pub fn new(v: &Vehicle) -> Self {
        let r = &v.road_load;
        let (mut cd, mut af, mut c0, mut c1) = (None, None, None, None);
        let (mut a, mut b, mut c) = (None, None, None);
        match r.resistance {
            Resistance::Physical {
                drag_coefficient,
                frontal_area_m2,
                rolling_c0,
                rolling_c1_s_per_m,
            } => {
                (cd, af, c0, c1) = (
                    Some(drag_coefficient),
                    Some(frontal_area_m2),
                    Some(rolling_c0),
                    Some(rolling_c1_s_per_m),
                )
            }
            Resistance::Coastdown {
                a_n,
                b_n_per_mps,
                c_n_per_mps2,
            } => (a, b, c) = (Some(a_n), Some(b_n_per_mps), Some(c_n_per_mps2)),
        }
        Self {
            name: v.name.clone(),
            mass_kg: r.mass_kg,
            equivalent_mass_kg: r.equivalent_mass_kg(),
            drag_coefficient: cd,
            frontal_area_m2: af,
            rolling_c0: c0,
            rolling_c1_s_per_m: c1,
            coastdown_a_n: a,
            coastdown_b_n_per_mps: b,
            coastdown_c_n_per_mps2: c,
            air_density_kg_m3: r.air_density_kg_m3,
            gravity_mps2: r.gravity_mps2,
            wheel_radius_m: v.wheel_radius_m,
        }
    }
}

/// The document printed by `hevopt cycle … --json`.
#[derive(Debug, Clone, Serialize)]
pub struct CycleReport {
    /// [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// The cycle and its statistics.
    pub cycle: CycleSummary,
    /// The vehicle whose road load was used.
    pub vehicle: VehicleSummary,
    /// Energy terms \[J\].
    pub energy_j: EnergyTerms,
    /// Energy terms per kilometre \[J/km\].
    pub energy_j_per_km: EnergyTerms,
}

impl CycleReport {
    /// Statistics and energy analysis of `cycle` for `vehicle`.
    pub fn new(cycle: &DriveCycle, vehicle: &Vehicle) -> Self {
        let EnergyAnalysis {
            total_j, per_km, ..
        } = energy::analyse(cycle, &vehicle.road_load);
        Self {
            schema_version: SCHEMA_VERSION,
            cycle: CycleSummary::new(cycle),
            vehicle: VehicleSummary::new(vehicle),
            energy_j: total_j,
            energy_j_per_km: per_km,
        }
    }

    /// Pretty JSON with a trailing newline.
    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).unwrap_or_default();
        s.push('\n');
        s
    }

    /// A readable text table.
    pub fn to_text(&self) -> String {
        let c = &self.cycle;
        let v = &self.vehicle;
        let mut out = String::new();
        out.push_str(&format!("Cycle {} ({} samples)\n", c.name, c.samples));
        let rows: [(&str, String); 9] = [
            ("duration", format!("{:.0} s", c.duration_s)),
            ("distance", format!("{:.3} km", c.distance_m / 1000.0)),
            ("max speed", format!("{:.1} km/h", c.max_speed_mps * 3.6)),
            ("mean speed", format!("{:.1} km/h", c.mean_speed_mps * 3.6)),
            (
                "mean speed moving",
                format!("{:.1} km/h", c.mean_moving_speed_mps * 3.6),
            ),
            ("idle", format!("{:.1} %", c.idle_fraction * 100.0)),
            ("stops", format!("{}", c.stops)),
            ("max acceleration", format!("{:.2} m/s²", c.max_accel_mps2)),
            ("max deceleration", format!("{:.2} m/s²", c.max_decel_mps2)),
        ];
        for (label, value) in rows {
            out.push_str(&format!("  {label:<20}{value:>14}\n"));
        }
        out.push_str(&format!(
            "\nVehicle {}: M = {:.0} kg, M_eq = {:.1} kg, ",
            v.name, v.mass_kg, v.equivalent_mass_kg
        ));
        match (
            v.drag_coefficient,
            v.frontal_area_m2,
            v.rolling_c0,
            v.rolling_c1_s_per_m,
        ) {
            (Some(cd), Some(af), Some(c0), Some(c1)) => out.push_str(&format!(
                "C_d = {cd}, A_f = {af} m², c_r0 = {c0}, c_r1 = {c1} s/m"
            )),
            _ => out.push_str(&format!(
                "coast-down A = {:.2} N, B = {:.4} N/(m/s), C = {:.5} N/(m/s)²",
                v.coastdown_a_n.unwrap_or(f64::NAN),
                v.coastdown_b_n_per_mps.unwrap_or(f64::NAN),
                v.coastdown_c_n_per_mps2.unwrap_or(f64::NAN)
            )),
        }
        out.push_str(&format!(
            "\n  ρ = {} kg/m³, g = {} m/s²\n\n",
            v.air_density_kg_m3, v.gravity_mps2
        ));
        let (e, k) = (&self.energy_j, &self.energy_j_per_km);
        out.push_str("Energy at the wheels (seed (2.8)–(2.12))          kJ      kJ/km\n");
        let rows: [(&str, f64, f64); 12] = [
            (
                "traction, positive",
                e.traction_positive,
                k.traction_positive,
            ),
            ("braking", e.braking, k.braking),
            (
                "regeneration potential (2.12)",
                e.regen_potential,
                k.regen_potential,
            ),
            (
                "powertrain, accelerating (2.11)",
                e.powertrain_accel,
                k.powertrain_accel,
            ),
            ("kinetic +", e.kinetic_pos, k.kinetic_pos),
            ("kinetic −", e.kinetic_neg, k.kinetic_neg),
            ("aerodynamic +", e.aero_pos, k.aero_pos),
            ("aerodynamic −", e.aero_neg, k.aero_neg),
            ("rolling +", e.rolling_pos, k.rolling_pos),
            ("rolling −", e.rolling_neg, k.rolling_neg),
            ("grade +", e.grade_pos, k.grade_pos),
            ("grade −", e.grade_neg, k.grade_neg),
        ];
        for (label, total, per_km) in rows {
            out.push_str(&format!(
                "  {label:<40}{:>10.1} {:>10.1}\n",
                total / 1000.0,
                per_km / 1000.0
            ));
        }
        out
    }
}

/// One row of `hevopt cycles`.
#[derive(Debug, Clone, Serialize)]
pub struct CycleListing {
    /// [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// One summary per cycle.
    pub cycles: Vec<CycleSummary>,
}

impl CycleListing {
    /// Listing of the given cycles.
    pub fn new(cycles: &[DriveCycle]) -> Self {
        Self {
            schema_version: SCHEMA_VERSION,
            cycles: cycles.iter().map(CycleSummary::new).collect(),
        }
    }

    /// Pretty JSON with a trailing newline.
    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).unwrap_or_default();
        s.push('\n');
        s
    }

    /// A Markdown table.
    pub fn to_markdown(&self) -> String {
        let mut out = String::from(
            "| cycle | duration s | distance km | max km/h | mean km/h | moving km/h | idle % | stops | max accel m/s² | max decel m/s² |\n\
             |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
        );
        for c in &self.cycles {
            out.push_str(&format!(
                "| {} | {:.0} | {:.3} | {:.1} | {:.1} | {:.1} | {:.1} | {} | {:.2} | {:.2} |\n",
                c.name,
                c.duration_s,
                c.distance_m / 1000.0,
                c.max_speed_mps * 3.6,
                c.mean_speed_mps * 3.6,
                c.mean_moving_speed_mps * 3.6,
                c.idle_fraction * 100.0,
                c.stops,
                c.max_accel_mps2,
                c.max_decel_mps2
            ));
        }
        out
    }
}

/// `hevopt vehicle show`: the resolved definition as JSON (every parameter and map).
pub fn vehicle_json(v: &Vehicle) -> String {
    #[derive(Serialize)]
    struct Doc<'a> {
        schema_version: u32,
        vehicle: &'a Vehicle,
    }
    let mut s = serde_json::to_string_pretty(&Doc {
        schema_version: SCHEMA_VERSION,
        vehicle: v,
    })
    .unwrap_or_default();
    s.push('\n');
    s
}

/// `hevopt vehicle show`: a readable summary with the derived figures
/// (peak power and efficiency, OOL, battery energy and power limits).
pub fn vehicle_text(v: &Vehicle) -> String {
    use crate::components::engine::RPM_PER_RADPS as RPM;
    let mut out = format!(
        "Vehicle {} ({})\n  {}\n\n",
        v.name,
        v.architecture.as_str(),
        v.description
    );
    let r = &v.road_load;
    out.push_str(&format!(
        "Chassis: M = {:.0} kg, M_eq = {:.1} kg, R_wh = {:.3} m, driven axle {:?}, μ = {}\n",
        r.mass_kg,
        r.equivalent_mass_kg(),
        v.wheel_radius_m,
        v.wheels.driven_axle,
        v.wheels.friction_coefficient
    ));
    let c = r.to_coastdown();
    if let Resistance::Coastdown {
        a_n,
        b_n_per_mps,
        c_n_per_mps2,
    } = c
    {
        out.push_str(&format!(
            "Road load: F = {a_n:.1} N + {b_n_per_mps:.3} N/(m/s)·v + {c_n_per_mps2:.4} N/(m/s)²·v² \
             ({:.0} N at 100 km/h)\n",
            a_n + b_n_per_mps * 27.778 + c_n_per_mps2 * 27.778f64.powi(2)
        ));
    }
    if let Some(e) = &v.engine {
        let (p, w) = e.max_power();
        let (eta, we, te) = e.peak_efficiency();
        let (lo, hi) = e.speed_range();
        out.push_str(&format!(
            "Engine {}: {:.1} kW at {:.0} rpm, {:.0} N·m peak; {:.0}–{:.0} rpm; peak efficiency {:.3} \
             ({:.0} g/kWh) at {:.0} rpm, {:.0} N·m; idle {:.3} g/s\n",
            e.name,
            p / 1000.0,
            w * RPM,
            e.max_torque_curve().max_value(),
            lo * RPM,
            hi * RPM,
            eta,
            3.6e6 / (eta * e.fuel.lhv_j_per_g),
            we * RPM,
            te,
            e.idle_fuel_g_per_s()
        ));
        out.push_str("  OOL (power kW: rpm, N·m, g/s):");
        for frac in [0.1, 0.25, 0.5, 0.75, 1.0] {
            if let Some(pt) = e.ool_point(frac * p) {
                out.push_str(&format!(
                    " {:.0}: {:.0}, {:.0}, {:.2};",
                    pt.power_w / 1000.0,
                    pt.speed_radps * RPM,
                    pt.torque_nm,
                    pt.fuel_g_per_s
                ));
            }
        }
        out.push('\n');
    }
    if let Some(g) = &v.gearbox {
        let ratios: Vec<String> = g
            .gears()
            .iter()
            .map(|x| format!("{:.3}", x.ratio))
            .collect();
        out.push_str(&format!(
            "Gearbox: {} gears [{}]",
            g.len(),
            ratios.join(", ")
        ));
        if let Some(fd) = &v.final_drive {
            out.push_str(&format!(", final drive {:.3}", fd.ratio));
        }
        out.push('\n');
    }
    for (label, m) in [("Motor", &v.motor), ("Generator", &v.generator)] {
        if let Some(d) = m {
            let (eta, w, t) = d.machine.peak_efficiency();
            out.push_str(&format!(
                "{label} {}: {:.0} kW, {:.0} N·m, {:.0} rpm, gear {:.3}; peak efficiency {:.3} at {:.0} rpm, {:.0} N·m\n",
                d.machine.name,
                d.machine.max_power_w / 1000.0,
                d.machine.peak_torque_nm,
                d.machine.max_speed_radps * RPM,
                d.gear.ratio,
                eta,
                w * RPM,
                t
            ));
        }
    }
    if let Some(ps) = &v.power_split {
        out.push_str(&format!(
            "Planetary: {}/{} teeth (ρ = {:.4}), ring to wheels {:.3}\n",
            ps.planetary.sun_teeth,
            ps.planetary.ring_teeth,
            ps.planetary.rho(),
            ps.ring_to_wheels.ratio
        ));
    }
    if let Some(b) = &v.battery {
        let p = &b.pack;
        let mid = 0.5 * (b.soc_min + b.soc_max);
        let (dis, chg) = p.power_limits_w(mid).unwrap_or((f64::NAN, f64::NAN));
        out.push_str(&format!(
            "Battery {} ({}): {}s{}p, {:.1} Ah, {:.0} V at SOC 0.5, {:.2} kWh; R0 {:.3} Ω; \
             SOC window {}–{}; at SOC {:.2}: {:.1} kW discharge, {:.1} kW charge\n",
            p.name,
            p.chemistry,
            p.cells_in_series,
            p.strings_in_parallel,
            p.capacity_ah(),
            p.open_circuit_v(0.5).unwrap_or(f64::NAN),
            p.nominal_energy_wh() / 1000.0,
            p.r0_ohm(mid, true).unwrap_or(f64::NAN),
            b.soc_min,
            b.soc_max,
            mid,
            dis / 1000.0,
            -chg / 1000.0
        ));
    }
    out
}

/// How well a forward simulation followed its cycle.
#[derive(Debug, Clone, Serialize)]
pub struct TraceSummary {
    /// Samples outside the EPA tolerance (±2 mph within ±1 s).
    pub violations: usize,
    /// Time outside it \[s\].
    pub violation_time_s: f64,
    /// Largest |v − v_ref| \[m/s\].
    pub max_error_mps: f64,
    /// Samples where the powertrain limited the driver.
    pub saturated: usize,
}

/// The document printed by `hevopt simulate … --json`.
#[derive(Debug, Clone, Serialize)]
pub struct SimulateReport {
    /// [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// Vehicle name.
    pub vehicle: String,
    /// Cycle name.
    pub cycle: String,
    /// `backward`, `forward` or `backward-forward`.
    pub mode: String,
    /// The control rule used.
    pub strategy: String,
    /// Fuel \[g\].
    pub fuel_g: f64,
    /// Fuel \[L/100 km\].
    pub fuel_l_per_100km: f64,
    /// Fuel economy \[mpg\]; null without fuel.
    pub fuel_mpg: Option<f64>,
    /// SOC at the start; null without a battery.
    pub soc_initial: Option<f64>,
    /// SOC at the end.
    pub soc_final: Option<f64>,
    /// SOC change.
    pub delta_soc: Option<f64>,
    /// SOC-corrected fuel \[g\].
    pub corrected_fuel_g: f64,
    /// SOC-corrected fuel \[L/100 km\].
    pub corrected_fuel_l_per_100km: f64,
    /// SAE J1711 |NEC|/E_fuel.
    pub nec_ratio: f64,
    /// Distance \[m\].
    pub distance_m: f64,
    /// Wall time \[s\].
    pub runtime_s: f64,
    /// Engine running \[s\].
    pub engine_on_s: f64,
    /// Engine starts.
    pub engine_starts: usize,
    /// Mean engine efficiency.
    pub mean_engine_efficiency: f64,
    /// Energy balance \[J\].
    pub energy_j: crate::sim::EnergyBalance,
    /// Battery current or voltage limits broken (steps).
    pub battery_limit_violations: usize,
    /// Steps outside the SOC window.
    pub soc_window_violations: usize,
    /// Forward modes: how the trace was followed.
    pub trace: Option<TraceSummary>,
}

impl SimulateReport {
    /// Pretty JSON with a trailing newline.
    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).unwrap_or_default();
        s.push('\n');
        s
    }

    /// A readable summary.
    pub fn to_text(&self) -> String {
        let mut out = format!(
            "{} on {} ({} mode, {})\n  fuel {:.1} g, {:.2} L/100 km{}\n",
            self.vehicle,
            self.cycle,
            self.mode,
            self.strategy,
            self.fuel_g,
            self.fuel_l_per_100km,
            self.fuel_mpg
                .map(|m| format!(", {m:.1} mpg"))
                .unwrap_or_default()
        );
        if let (Some(a), Some(b)) = (self.soc_initial, self.soc_final) {
            out.push_str(&format!(
                "  SOC {a:.4} → {b:.4} (Δ {:+.4}); SOC-corrected {:.1} g, {:.2} L/100 km; |NEC|/E_fuel {:.4}\n",
                b - a,
                self.corrected_fuel_g,
                self.corrected_fuel_l_per_100km,
                self.nec_ratio
            ));
        }
        out.push_str(&format!(
            "  engine on {:.0} s, {} starts, mean efficiency {:.3}; distance {:.3} km; {:.3} s\n",
            self.engine_on_s,
            self.engine_starts,
            self.mean_engine_efficiency,
            self.distance_m / 1000.0,
            self.runtime_s
        ));
        let e = &self.energy_j;
        let l = &e.losses_j;
        out.push_str(&format!(
            "  energy (kJ): fuel {:.0} = wheels {:.0} + engine {:.0} + driveline {:.0} + machines & electronics {:.0} \
             + brakes {:.0} + auxiliaries {:.0} + rotating parts {:.0} + battery heat {:.0} + stored {:+.0} (residual {:.1e} J)\n",
            e.fuel_j / 1e3,
            e.wheel_j / 1e3,
            l.engine_w / 1e3,
            (l.clutch_w + l.torque_converter_w + l.gearbox_w + l.final_drive_w + l.fixed_gears_w) / 1e3,
            (l.machines_w + l.electronics_w) / 1e3,
            l.friction_brakes_w / 1e3,
            l.auxiliaries_w / 1e3,
            l.rotating_inertia_w / 1e3,
            e.battery_loss_j / 1e3,
            e.battery_delta_j / 1e3,
            e.residual_j
        ));
        if self.battery_limit_violations > 0 || self.soc_window_violations > 0 {
            out.push_str(&format!(
                "  warning: {} steps beyond the battery's current/voltage limits, {} outside the SOC window\n",
                self.battery_limit_violations, self.soc_window_violations
            ));
        }
        if let Some(t) = &self.trace {
            out.push_str(&format!(
                "  trace: {} samples ({:.1} s) outside ±2 mph / ±1 s, max error {:.2} km/h, {} samples at the powertrain's limit\n",
                t.violations,
                t.violation_time_s,
                t.max_error_mps * 3.6,
                t.saturated
            ));
        }
        out
    }
}

/// The document printed by `hevopt run … --json` (keys only ever added).
#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    /// [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// Vehicle name.
    pub vehicle: String,
    /// Cycle name.
    pub cycle: String,
    /// Strategy name.
    pub strategy: String,
    /// Fuel \[g\].
    pub fuel_g: f64,
    /// Fuel \[L/100 km\].
    pub fuel_l_per_100km: f64,
    /// Fuel economy \[mpg\]; null without fuel.
    pub fuel_mpg: Option<f64>,
    /// SOC at the start; null without a battery.
    pub soc_initial: Option<f64>,
    /// SOC at the end.
    pub soc_final: Option<f64>,
    /// SOC change.
    pub delta_soc: Option<f64>,
    /// SOC-corrected fuel \[g\].
    pub corrected_fuel_g: f64,
    /// SOC-corrected fuel \[L/100 km\].
    pub corrected_fuel_l_per_100km: f64,
    /// SAE J1711 |NEC|/E_fuel.
    pub nec_ratio: f64,
    /// Final SOC within the tolerance of the target, J1711 met and the window kept.
    pub charge_sustaining: bool,
    /// Distance \[m\].
    pub distance_m: f64,
    /// Wall time of planning and replay \[s\].
    pub runtime_s: f64,
    /// Model evaluations.
    pub evaluations: u64,
    /// Equivalence factor (ECMS, A-ECMS).
    pub equivalence_factor: Option<f64>,
    /// λ(0) \[g\] (PMP).
    pub costate0: Option<f64>,
    /// Search iterations.
    pub iterations: Option<usize>,
    /// Engine running \[s\].
    pub engine_on_s: f64,
    /// Engine starts.
    pub engine_starts: usize,
    /// Energy balance \[J\].
    pub energy_j: crate::sim::EnergyBalance,
    /// The convex program (convex strategy only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub convex: Option<crate::strategy::convex::ConvexFacts>,
}

impl RunReport {
    /// The report of a run, judged charge-sustaining within `tolerance`.
    pub fn new(r: &crate::strategy::RunResult, has_battery: bool, tolerance: f64) -> Self {
        let t = &r.replay.totals;
        Self {
            schema_version: SCHEMA_VERSION,
            vehicle: r.vehicle.clone(),
            cycle: r.cycle.clone(),
            strategy: r.strategy.clone(),
            fuel_g: t.fuel_g,
            fuel_l_per_100km: t.fuel_l_per_100km,
            fuel_mpg: t.fuel_mpg,
            soc_initial: has_battery.then_some(t.soc_initial),
            soc_final: has_battery.then_some(t.soc_final),
            delta_soc: has_battery.then_some(t.delta_soc),
            corrected_fuel_g: t.corrected_fuel_g,
            corrected_fuel_l_per_100km: t.corrected_fuel_l_per_100km,
            nec_ratio: t.nec_ratio,
            charge_sustaining: crate::strategy::check_charge_sustaining(r, tolerance).is_ok(),
            distance_m: t.distance_m,
            runtime_s: r.runtime_s,
            evaluations: r.plan.evaluations,
            equivalence_factor: r.plan.equivalence_factor,
            costate0: r.plan.costate0,
            iterations: r.plan.iterations,
            engine_on_s: t.engine_on_s,
            engine_starts: t.engine_starts,
            energy_j: t.energy,
            convex: r.plan.convex.clone(),
        }
    }

    /// Pretty JSON with a trailing newline.
    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).unwrap_or_default();
        s.push('\n');
        s
    }

    /// A readable summary.
    pub fn to_text(&self) -> String {
        let mut out = format!(
            "{} on {} with {}\n  fuel {:.1} g, {:.2} L/100 km{}\n",
            self.vehicle,
            self.cycle,
            self.strategy,
            self.fuel_g,
            self.fuel_l_per_100km,
            self.fuel_mpg
                .map(|m| format!(", {m:.1} mpg"))
                .unwrap_or_default()
        );
        if let (Some(a), Some(b)) = (self.soc_initial, self.soc_final) {
            out.push_str(&format!(
                "  SOC {a:.4} → {b:.4} (Δ {:+.4}); SOC-corrected {:.1} g, {:.2} L/100 km; |NEC|/E_fuel {:.4}; {}\n",
                b - a,
                self.corrected_fuel_g,
                self.corrected_fuel_l_per_100km,
                self.nec_ratio,
                if self.charge_sustaining { "charge-sustaining" } else { "NOT charge-sustaining" }
            ));
        }
        if let Some(s) = self.equivalence_factor {
            out.push_str(&format!("  equivalence factor s = {s:.4}"));
            if let Some(i) = self.iterations {
                out.push_str(&format!(" ({i} iterations)"));
            }
            out.push('\n');
        }
        if let Some(l) = self.costate0 {
            out.push_str(&format!(
                "  λ(0) = {l:.1} g ({} iterations)\n",
                self.iterations.unwrap_or(0)
            ));
        }
        if let Some(c) = &self.convex {
            out.push_str(&format!(
                "  convex program ({} modes): {}, {} iterations, {:.3} s; optimum on the fits {:.1} g; per-step fits R² ≥ {:.4}, max error {:.4} g/s; battery cone {} (largest slack {:.3} W at step {})\n",
                c.mode_plan_strategy,
                c.solver_status,
                c.solver_iterations,
                c.solve_time_s,
                c.objective_fuel_g,
                c.fit_r2_min,
                c.fit_max_error_g_per_s,
                if c.relaxation_tight { "tight" } else { "NOT tight" },
                c.cone_slack_max_w,
                c.cone_slack_step
            ));
        }
        out.push_str(&format!(
            "  engine on {:.0} s, {} starts; {} evaluations; {:.3} s\n",
            self.engine_on_s, self.engine_starts, self.evaluations, self.runtime_s
        ));
        out
    }
}

/// One trajectory CSV (one row per step; empty cells where a machine is absent or off).
pub fn trajectory_csv(
    demands: &[crate::powertrain::StepDemand],
    replay: &crate::sim::Replay,
) -> String {
    use crate::components::engine::RPM_PER_RADPS as RPM;
    let mut out = String::from(
        "time_s,dt_s,speed_mps,accel_mps2,wheel_torque_nm,control,gear,engine_on,engine_speed_rpm,engine_torque_nm,\
         fuel_g_per_s,motor_speed_rpm,motor_torque_nm,motor_bus_w,generator_speed_rpm,generator_torque_nm,generator_bus_w,\
         battery_power_w,battery_current_a,battery_voltage_v,soc,friction_brake_nm\n",
    );
    let opt = |x: Option<f64>| x.map(|v| format!("{v}")).unwrap_or_default();
    for (d, s) in demands.iter().zip(&replay.steps) {
        let e = &s.evaluation;
        out.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            d.time_s,
            d.dt_s,
            d.speed_mps,
            d.accel_mps2,
            d.wheel_torque_nm,
            s.control,
            e.gear.map(|g| g.to_string()).unwrap_or_default(),
            u8::from(e.engine.is_some()),
            opt(e.engine.map(|p| p.speed_radps * RPM)),
            opt(e.engine.map(|p| p.torque_nm)),
            e.fuel_g_per_s,
            opt(e.motor.map(|p| p.speed_radps * RPM)),
            opt(e.motor.map(|p| p.torque_nm)),
            opt(e.motor.map(|p| p.bus_power_w)),
            opt(e.generator.map(|p| p.speed_radps * RPM)),
            opt(e.generator.map(|p| p.torque_nm)),
            opt(e.generator.map(|p| p.bus_power_w)),
            e.battery_power_w,
            s.battery_current_a,
            s.battery_voltage_v,
            s.soc,
            e.friction_brake_nm
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_step_cycle() -> DriveCycle {
        DriveCycle::new(
            "two",
            vec![0.0, 1.0, 2.0],
            vec![0.0, 2.0, 0.0],
            vec![],
            None,
        )
        .unwrap()
    }

    #[test]
    fn markdown_listing_exact() {
        let md = CycleListing::new(&[two_step_cycle()]).to_markdown();
        let expected = "| cycle | duration s | distance km | max km/h | mean km/h | moving km/h | idle % | stops | max accel m/s² | max decel m/s² |\n\
                        |---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n\
                        | two | 2 | 0.002 | 7.2 | 3.6 | 3.6 | 0.0 | 1 | 2.00 | 2.00 |\n";
        assert_eq!(md, expected);
    }

    #[test]
    fn json_has_the_stable_keys_and_nulls_for_unused_parameters() {
        let v = Vehicle::preset("compact").unwrap();
        let doc: serde_json::Value =
            serde_json::from_str(&CycleReport::new(&two_step_cycle(), &v).to_json()).unwrap();
        assert_eq!(doc["schema_version"], 1);
        for key in [
            "name",
            "duration_s",
            "distance_m",
            "max_speed_mps",
            "mean_speed_mps",
        ] {
            assert!(doc["cycle"].get(key).is_some(), "cycle.{key}");
        }
        assert_eq!(doc["vehicle"]["name"], "compact");
        for key in [
            "mass_kg",
            "equivalent_mass_kg",
            "drag_coefficient",
            "frontal_area_m2",
            "rolling_c0",
            "rolling_c1_s_per_m",
            "air_density_kg_m3",
            "gravity_mps2",
        ] {
            assert!(doc["vehicle"][key].is_number(), "vehicle.{key}");
        }
        assert!(doc["vehicle"]["coastdown_a_n"].is_null());
        for key in [
            "traction_positive",
            "braking",
            "regen_potential",
            "kinetic_pos",
            "kinetic_neg",
            "aero_pos",
            "aero_neg",
            "rolling_pos",
            "rolling_neg",
            "grade_pos",
            "grade_neg",
        ] {
            assert!(doc["energy_j"][key].is_number(), "energy_j.{key}");
        }
    }
}
