//! Batteries (seed §2.4.7, (2.32)–(2.40)).
//!
//! State of charge SOC = Q/Q_nom (2.32), with the dynamics of (2.33):
//! dSOC/dt = −I/(η_d·Q_nom) when discharging (I > 0) and −η_c·I/Q_nom when
//! charging (I < 0); η_c is the coulombic (charge) efficiency, η_d (default 1)
//! an optional discharge counterpart.
//!
//! Circuit models: the zero-RC (R_int) model, P = V_oc·I − R_0·I² (2.36), whose
//! current is I = (V_oc − √(V_oc² − 4·R_0·P))/(2·R_0) (2.37) — a negative
//! discriminant means the power is not deliverable, which is reported; and the
//! n-RC model V_L = V_oc − R_0·I − Σ V_i, C_i·dV_i/dt = I − V_i/R_i
//! (2.34)–(2.35), for the plant. V_oc(SOC) and R_0(SOC) are tables (separate
//! charge and discharge resistance allowed), all per cell; the pack has N_s
//! cells in series and N_p strings in parallel: V_oc = N_s·V_oc,cell (2.38),
//! R_i = (N_s/N_p)·R_i,cell (2.39), C_i = (N_p/N_s)·C_i,cell (2.40),
//! Q_nom = N_p·Q_cell.

use serde::Serialize;

use super::map::{Map1, MapError};

/// Resistances below this \[Ω\] are an ideal source: I = P/V (the dropped
/// term, 4RP/V², is < 1e-8 of the current at this R for any P a vehicle
/// battery sees).
pub const R_IDEAL_OHM: f64 = 1e-9;

/// Relative slack of the current limits and the voltage window, for the
/// round-off of a request that sits exactly on a limit.
pub const LIMIT_SLACK: f64 = 1e-12;

/// The zero-RC current \[A\] (2.37) at open-circuit voltage `v` \[V\],
/// resistance `r` \[Ω\] and terminal power `p` \[W\] (positive = discharge):
/// the smaller root of P = V·I − R·I² (2.36), I = (V − √(V² − 4RP))·h with
/// `h` = 1/(2R) given (DP's stage kernel keeps it per grid point); NaN where
/// V² < 4RP (no real root); P/V below [`R_IDEAL_OHM`]. Its absolute round-off,
/// ≈ ulp(V)/(2R) ≈ 1e-13 A at 0.1 Ω, is far below anything a SOC grid resolves.
#[inline(always)]
pub fn zero_rc_current(v: f64, r: f64, h: f64, p: f64) -> f64 {
    if r >= R_IDEAL_OHM {
        (v - (v * v - 4.0 * r * p).sqrt()) * h
    } else {
        p / v
    }
}

/// The constants of the zero-RC step that every strategy, DP's stage kernel,
/// the convex program's data and the `.npz` share: with V_oc and R_0 at the
/// step's SOC, the current is [`zero_rc_current`], it is feasible when
/// [`ZeroRcLimits::allows`] it, and the next SOC is [`Self::next_soc`] ((2.33) over
/// the step, the current held).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ZeroRcStep {
    /// Q_nom \[Ah\].
    pub capacity_ah: f64,
    /// η_c ∈ (0, 1].
    pub coulombic_efficiency_charge: f64,
    /// η_d ∈ (0, 1].
    pub coulombic_efficiency_discharge: f64,
    /// Largest discharge current \[A\] (∞: none).
    pub current_max_discharge_a: f64,
    /// Largest charge current, a magnitude \[A\] (∞: none).
    pub current_max_charge_a: f64,
    /// Terminal-voltage window \[V\] (0 and ∞: none).
    pub voltage_min_v: f64,
    /// Terminal-voltage window \[V\].
    pub voltage_max_v: f64,
}

/// [`ZeroRcStep`]'s limits with their slack, as a step checks them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ZeroRcLimits {
    /// Largest current \[A\].
    pub current_max_a: f64,
    /// Most negative current \[A\].
    pub current_min_a: f64,
    /// Lowest terminal voltage \[V\].
    pub voltage_min_v: f64,
    /// Highest terminal voltage \[V\].
    pub voltage_max_v: f64,
}

impl ZeroRcLimits {
    /// Current `i` through `r` at open-circuit voltage `v` keeps the current
    /// limits and the terminal-voltage window; `false` for a NaN current. `&`,
    /// not `&&`: no branches, as in DP's vectorised kernel.
    #[inline(always)]
    pub fn allows(&self, v: f64, r: f64, i: f64) -> bool {
        let terminal = v - r * i;
        (i <= self.current_max_a)
            & (i >= self.current_min_a)
            & (terminal >= self.voltage_min_v)
            & (terminal <= self.voltage_max_v)
    }
}

impl ZeroRcStep {
    /// The limits with their [`LIMIT_SLACK`].
    pub fn limits(&self) -> ZeroRcLimits {
        ZeroRcLimits {
            current_max_a: self.current_max_discharge_a * (1.0 + LIMIT_SLACK),
            current_min_a: -self.current_max_charge_a * (1.0 + LIMIT_SLACK),
            voltage_min_v: self.voltage_min_v * (1.0 - LIMIT_SLACK),
            voltage_max_v: self.voltage_max_v * (1.0 + LIMIT_SLACK),
        }
    }

    /// Δt/(3600·Q_nom) \[1/A\]: the SOC one ampere moves over `dt_s`.
    #[inline(always)]
    pub fn soc_per_amp(&self, dt_s: f64) -> f64 {
        dt_s / (3600.0 * self.capacity_ah)
    }

    /// The coulombic factor of a current of the sign of `p` (2.33): η_c when
    /// charging (p < 0), 1/η_d otherwise.
    #[inline(always)]
    pub fn coulombic_factor(&self, p: f64) -> f64 {
        if p < 0.0 {
            self.coulombic_efficiency_charge
        } else {
            1.0 / self.coulombic_efficiency_discharge
        }
    }

    /// SOC after current `i` over a step with [`Self::soc_per_amp`] `c` and
    /// [`Self::coulombic_factor`] `eta`: x − η·I·c.
    #[inline(always)]
    pub fn next_soc(x: f64, i: f64, eta: f64, c: f64) -> f64 {
        x - eta * i * c
    }
}

/// One RC branch of a cell (2.35).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RcBranch {
    /// R_i,cell \[Ω\].
    pub resistance_ohm: f64,
    /// C_i,cell \[F\].
    pub capacitance_f: f64,
}

/// Why the battery cannot follow a request.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error, Serialize)]
pub enum BatteryLimit {
    /// V_oc² − 4·R·P < 0 in (2.37): more than V_oc²/(4R) asked.
    #[error("battery power {power_w:.0} W is not deliverable (at most {max_w:.0} W at this SOC)")]
    NotDeliverable {
        /// Requested \[W\].
        power_w: f64,
        /// V_oc²/(4R) \[W\].
        max_w: f64,
    },
    /// The current exceeds a limit.
    #[error("battery current {current_a:.1} A exceeds its limit {limit_a:.1} A")]
    Current {
        /// Current \[A\], positive = discharge.
        current_a: f64,
        /// The limit that is exceeded (signed like the current).
        limit_a: f64,
    },
    /// The terminal voltage leaves its window.
    #[error("battery terminal voltage {voltage_v:.1} V is outside {min_v:.1}–{max_v:.1} V")]
    Voltage {
        /// Terminal voltage \[V\].
        voltage_v: f64,
        /// Minimum \[V\].
        min_v: f64,
        /// Maximum \[V\].
        max_v: f64,
    },
    /// SOC outside the tables.
    #[error("SOC {soc:.4} is outside the battery tables [{min:.3}, {max:.3}]")]
    Soc {
        /// SOC.
        soc: f64,
        /// Lowest tabulated SOC.
        min: f64,
        /// Highest tabulated SOC.
        max: f64,
    },
}

/// The result of one battery step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BatteryStep {
    /// Current \[A\], positive = discharge.
    pub current_a: f64,
    /// Terminal voltage (average over the step) \[V\].
    pub voltage_v: f64,
    /// V_oc at the start of the step \[V\].
    pub open_circuit_v: f64,
    /// SOC at the end of the step.
    pub soc_next: f64,
    /// Heat in R_0 and the RC resistors over the step \[J\].
    pub loss_j: f64,
}

/// A battery pack.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Battery {
    /// Name.
    pub name: String,
    /// Chemistry, free text (reports only).
    pub chemistry: String,
    /// N_s.
    pub cells_in_series: u32,
    /// N_p.
    pub strings_in_parallel: u32,
    /// Q_cell \[Ah\].
    pub cell_capacity_ah: f64,
    voc_cell: Map1,
    r0_discharge_cell: Map1,
    r0_charge_cell: Map1,
    /// RC branches of one cell.
    pub rc_branches: Vec<RcBranch>,
    /// η_c ∈ (0, 1].
    pub coulombic_efficiency_charge: f64,
    /// η_d ∈ (0, 1].
    pub coulombic_efficiency_discharge: f64,
    /// Largest discharge current of the pack \[A\] (> 0).
    pub current_max_discharge_a: f64,
    /// Largest charge current of the pack \[A\] (> 0, a magnitude).
    pub current_max_charge_a: f64,
    /// Lowest and highest cell terminal voltage \[V\].
    pub cell_voltage_window_v: (f64, f64),
}

/// The parts of a pack, before validation.
#[derive(Debug, Clone)]
pub struct BatterySpec {
    /// Name.
    pub name: String,
    /// Chemistry, free text.
    pub chemistry: String,
    /// N_s.
    pub cells_in_series: u32,
    /// N_p.
    pub strings_in_parallel: u32,
    /// Q_cell \[Ah\].
    pub cell_capacity_ah: f64,
    /// V_oc,cell(SOC).
    pub voc_cell: Map1,
    /// R_0,cell(SOC) discharging.
    pub r0_discharge_cell: Map1,
    /// R_0,cell(SOC) charging.
    pub r0_charge_cell: Map1,
    /// RC branches of one cell.
    pub rc_branches: Vec<RcBranch>,
    /// η_c.
    pub coulombic_efficiency_charge: f64,
    /// η_d.
    pub coulombic_efficiency_discharge: f64,
    /// Pack discharge current limit \[A\].
    pub current_max_discharge_a: f64,
    /// Pack charge current limit \[A\].
    pub current_max_charge_a: f64,
    /// Cell voltage window \[V\].
    pub cell_voltage_window_v: (f64, f64),
}

impl Battery {
    /// Validates a pack.
    pub fn new(s: BatterySpec) -> Result<Self, MapError> {
        let err = |problem: String| MapError {
            map: format!("battery `{}`", s.name),
            problem,
        };
        if s.cells_in_series == 0 || s.strings_in_parallel == 0 {
            return Err(err("cell counts must be at least 1".into()));
        }
        if !(s.cell_capacity_ah.is_finite() && s.cell_capacity_ah > 0.0) {
            return Err(err(format!(
                "cell capacity must be positive, found {} Ah",
                s.cell_capacity_ah
            )));
        }
        for (what, m) in [
            ("open-circuit voltage", &s.voc_cell),
            ("R0 discharge", &s.r0_discharge_cell),
            ("R0 charge", &s.r0_charge_cell),
        ] {
            if m.values().iter().any(|&v| v <= 0.0) {
                return Err(err(format!("{what} table must be positive")));
            }
            if m.axis().min() < 0.0 || m.axis().max() > 1.0 {
                return Err(err(format!(
                    "{what} table: SOC axis must lie within [0, 1]"
                )));
            }
        }
        for (what, e) in [
            ("charge", s.coulombic_efficiency_charge),
            ("discharge", s.coulombic_efficiency_discharge),
        ] {
            if !(e > 0.0 && e <= 1.0) {
                return Err(err(format!(
                    "coulombic {what} efficiency must be in (0, 1], found {e}"
                )));
            }
        }
        if !(s.current_max_discharge_a > 0.0 && s.current_max_charge_a > 0.0) {
            return Err(err("current limits must be positive magnitudes".into()));
        }
        let (lo, hi) = s.cell_voltage_window_v;
        if !(lo > 0.0 && hi > lo) {
            return Err(err(format!(
                "cell voltage window ({lo}, {hi}) V must be increasing and positive"
            )));
        }
        if s.rc_branches
            .iter()
            .any(|b| !(b.resistance_ohm > 0.0 && b.capacitance_f > 0.0))
        {
            return Err(err(
                "RC branches need positive resistance and capacitance".into()
            ));
        }
        Ok(Self {
            name: s.name,
            chemistry: s.chemistry,
            cells_in_series: s.cells_in_series,
            strings_in_parallel: s.strings_in_parallel,
            cell_capacity_ah: s.cell_capacity_ah,
            voc_cell: s.voc_cell,
            r0_discharge_cell: s.r0_discharge_cell,
            r0_charge_cell: s.r0_charge_cell,
            rc_branches: s.rc_branches,
            coulombic_efficiency_charge: s.coulombic_efficiency_charge,
            coulombic_efficiency_discharge: s.coulombic_efficiency_discharge,
            current_max_discharge_a: s.current_max_discharge_a,
            current_max_charge_a: s.current_max_charge_a,
            cell_voltage_window_v: s.cell_voltage_window_v,
        })
    }

    fn ns(&self) -> f64 {
        f64::from(self.cells_in_series)
    }

    fn series_over_parallel(&self) -> f64 {
        self.ns() / f64::from(self.strings_in_parallel)
    }

    /// Q_nom = N_p·Q_cell \[Ah\].
    pub fn capacity_ah(&self) -> f64 {
        f64::from(self.strings_in_parallel) * self.cell_capacity_ah
    }

    /// Q_nom \[C\].
    pub fn capacity_c(&self) -> f64 {
        3600.0 * self.capacity_ah()
    }

    /// SOC range of the tables.
    pub fn soc_range(&self) -> (f64, f64) {
        let a = self.voc_cell.axis();
        let b = self.r0_discharge_cell.axis();
        let c = self.r0_charge_cell.axis();
        (
            a.min().max(b.min()).max(c.min()),
            a.max().min(b.max()).min(c.max()),
        )
    }

    /// The SOCs of every table's points within [`Self::soc_range`], sorted:
    /// between two of them V_oc and both R_0 are linear, so a table on these
    /// points (DP's, the `.npz`'s) is the pack's own.
    pub fn table_breakpoints(&self) -> Vec<f64> {
        let (lo, hi) = self.soc_range();
        let mut points: Vec<f64> = [
            &self.voc_cell,
            &self.r0_discharge_cell,
            &self.r0_charge_cell,
        ]
        .iter()
        .flat_map(|m| m.axis().values().iter().copied())
        .filter(|&x| x >= lo && x <= hi)
        .collect();
        points.sort_by(f64::total_cmp);
        points.dedup();
        points
    }

    fn table(&self, m: &Map1, soc: f64) -> Result<f64, BatteryLimit> {
        m.eval(soc).map_err(|e| BatteryLimit::Soc {
            soc,
            min: e.min,
            max: e.max,
        })
    }

    /// Pack V_oc(SOC) \[V\] (2.38).
    pub fn open_circuit_v(&self, soc: f64) -> Result<f64, BatteryLimit> {
        Ok(self.ns() * self.table(&self.voc_cell, soc)?)
    }

    /// Pack R_0(SOC) \[Ω\] (2.39), for discharge (`discharging`) or charge.
    pub fn r0_ohm(&self, soc: f64, discharging: bool) -> Result<f64, BatteryLimit> {
        let m = if discharging {
            &self.r0_discharge_cell
        } else {
            &self.r0_charge_cell
        };
        Ok(self.series_over_parallel() * self.table(m, soc)?)
    }

    /// Pack R_i \[Ω\] and C_i \[F\] of each RC branch (2.39)–(2.40).
    pub fn rc_pack(&self) -> Vec<(f64, f64)> {
        let k = self.series_over_parallel();
        self.rc_branches
            .iter()
            .map(|b| (k * b.resistance_ohm, b.capacitance_f / k))
            .collect()
    }

    /// Nominal energy Q_nom·V_oc(0.5) \[Wh\].
    pub fn nominal_energy_wh(&self) -> f64 {
        let (lo, hi) = self.soc_range();
        self.capacity_ah() * self.open_circuit_v(0.5f64.clamp(lo, hi)).unwrap_or(0.0)
    }

    /// Pack terminal-voltage window \[V\].
    pub fn voltage_window_v(&self) -> (f64, f64) {
        (
            self.ns() * self.cell_voltage_window_v.0,
            self.ns() * self.cell_voltage_window_v.1,
        )
    }

    /// The pack's zero-RC step constants (shared with DP and the `.npz`).
    pub fn zero_rc(&self) -> ZeroRcStep {
        let (voltage_min_v, voltage_max_v) = self.voltage_window_v();
        ZeroRcStep {
            capacity_ah: self.capacity_ah(),
            coulombic_efficiency_charge: self.coulombic_efficiency_charge,
            coulombic_efficiency_discharge: self.coulombic_efficiency_discharge,
            current_max_discharge_a: self.current_max_discharge_a,
            current_max_charge_a: self.current_max_charge_a,
            voltage_min_v,
            voltage_max_v,
        }
    }

    /// dSOC/dt \[1/s\] for current I (2.33).
    pub fn soc_rate(&self, current_a: f64) -> f64 {
        let step = self.zero_rc();
        -step.coulombic_factor(current_a) * current_a * step.soc_per_amp(1.0)
    }

    /// Current for terminal power P with effective source voltage `v` and
    /// resistance `r` (2.37), checked against the current and voltage limits.
    fn current_for(&self, v: f64, r: f64, power_w: f64) -> Result<f64, BatteryLimit> {
        match self.current_unchecked(v, r, power_w)? {
            (_, Some(limit)) => Err(limit),
            (i, None) => Ok(i),
        }
    }

    /// (2.37) alone: the current, and the current or voltage limit it breaks,
    /// if any. Only a negative discriminant (no real current) is an error.
    fn current_unchecked(
        &self,
        v: f64,
        r: f64,
        power_w: f64,
    ) -> Result<(f64, Option<BatteryLimit>), BatteryLimit> {
        let i = zero_rc_current(v, r, 0.5 / r, power_w);
        if i.is_nan() {
            return Err(BatteryLimit::NotDeliverable {
                power_w,
                max_w: v * v / (4.0 * r),
            });
        }
        let limits = self.zero_rc().limits();
        let terminal = v - r * i;
        let violation = if limits.allows(v, r, i) {
            None
        } else if i > limits.current_max_a {
            Some(BatteryLimit::Current {
                current_a: i,
                limit_a: self.current_max_discharge_a,
            })
        } else if i < limits.current_min_a {
            Some(BatteryLimit::Current {
                current_a: i,
                limit_a: -self.current_max_charge_a,
            })
        } else {
            let (min_v, max_v) = self.voltage_window_v();
            Some(BatteryLimit::Voltage {
                voltage_v: terminal,
                min_v,
                max_v,
            })
        };
        Ok((i, violation))
    }

    /// Zero-RC model: the current (2.37) for terminal power `power_w` at `soc`
    /// (positive = discharge).
    pub fn current_a(&self, soc: f64, power_w: f64) -> Result<f64, BatteryLimit> {
        let v = self.open_circuit_v(soc)?;
        let r = self.r0_ohm(soc, power_w > 0.0)?;
        self.current_for(v, r, power_w)
    }

    /// Zero-RC model step: SOC after `dt_s` at constant terminal power (current
    /// and V_oc, R_0 taken at the start of the step).
    pub fn step_rint(
        &self,
        soc: f64,
        power_w: f64,
        dt_s: f64,
    ) -> Result<BatteryStep, BatteryLimit> {
        let v = self.open_circuit_v(soc)?;
        let r = self.r0_ohm(soc, power_w > 0.0)?;
        let i = self.current_for(v, r, power_w)?;
        let step = self.zero_rc();
        let eta = step.coulombic_factor(power_w);
        Ok(BatteryStep {
            current_a: i,
            voltage_v: v - r * i,
            open_circuit_v: v,
            soc_next: ZeroRcStep::next_soc(soc, i, eta, step.soc_per_amp(dt_s)),
            loss_j: r * i * i * dt_s,
        })
    }

    /// Power limits \[W\] at `soc` for the zero-RC model: (largest discharge,
    /// most negative charge) that satisfy (2.37) and the current and voltage limits.
    pub fn power_limits_w(&self, soc: f64) -> Result<(f64, f64), BatteryLimit> {
        let v = self.open_circuit_v(soc)?;
        let (lo, hi) = self.voltage_window_v();
        let rd = self.r0_ohm(soc, true)?;
        let rc = self.r0_ohm(soc, false)?;
        // Discharge: P(I) = (V − R I) I rises up to I = V/(2R); cap by the limits.
        let i_dis = (v / (2.0 * rd))
            .min(self.current_max_discharge_a)
            .min(((v - lo) / rd).max(0.0));
        // Charge: the most negative current allowed by the current and voltage limits.
        let i_chg = self.current_max_charge_a.min(((hi - v) / rc).max(0.0));
        Ok(((v - rd * i_dis) * i_dis, -(v + rc * i_chg) * i_chg))
    }
}

/// State of the n-RC plant model.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RcState {
    /// SOC.
    pub soc: f64,
    /// Pack voltage across each RC branch \[V\].
    pub branch_v: Vec<f64>,
}

impl Battery {
    /// A rested pack (no branch voltage) at `soc`.
    pub fn rested(&self, soc: f64) -> RcState {
        RcState {
            soc,
            branch_v: vec![0.0; self.rc_branches.len()],
        }
    }

    /// n-RC step (2.34)–(2.35) at constant terminal power over `dt_s`, current
    /// held constant over the step. The branch voltages evolve exactly,
    /// V_i(t) = V_i0·e^{−t/τ_i} + R_i·I·(1 − e^{−t/τ_i}); the current solves
    /// P = (V_oc − R_0·I − V̄_rc(I))·I with V̄_rc the step average of Σ V_i,
    /// which is affine in I, so the terminal energy is exactly P·Δt.
    pub fn step_rc(
        &self,
        state: &RcState,
        power_w: f64,
        dt_s: f64,
    ) -> Result<(RcState, BatteryStep), BatteryLimit> {
        match self.step_rc_reporting(state, power_w, dt_s)? {
            (_, _, Some(limit)) => Err(limit),
            (next, step, None) => Ok((next, step)),
        }
    }

    /// As [`Battery::step_rc`], but a broken current or voltage limit is
    /// returned beside the step instead of failing it (the plant replay
    /// reports such violations); only power that is not deliverable at all fails.
    #[allow(clippy::type_complexity)]
    pub fn step_rc_reporting(
        &self,
        state: &RcState,
        power_w: f64,
        dt_s: f64,
    ) -> Result<(RcState, BatteryStep, Option<BatteryLimit>), BatteryLimit> {
        let v_oc = self.open_circuit_v(state.soc)?;
        let r0 = self.r0_ohm(state.soc, power_w > 0.0)?;
        // Average of V_i over the step: A_i + B_i·I.
        let (mut a, mut b) = (0.0, 0.0);
        let pack = self.rc_pack();
        let mut phis = Vec::with_capacity(pack.len());
        for (&(r, c), &v0) in pack.iter().zip(&state.branch_v) {
            let tau = r * c;
            let x = dt_s / tau;
            let decay = (-x).exp();
            let phi = if x > 1e-9 {
                (1.0 - decay) / x
            } else {
                1.0 - 0.5 * x
            };
            a += v0 * phi;
            b += r * (1.0 - phi);
            phis.push((decay, phi));
        }
        let (i, violation) = self.current_unchecked(v_oc - a, r0 + b, power_w)?;
        let mut next = Vec::with_capacity(pack.len());
        let mut rc_loss = 0.0;
        for ((&(r, c), &v0), &(decay, phi)) in pack.iter().zip(&state.branch_v).zip(&phis) {
            let v1 = v0 * decay + r * i * (1.0 - decay);
            // Energy into the branch is I·∫V dt (V exact, its mean is R·I + (V0 − R·I)·φ);
            // what is not stored in C, ½C(V1² − V0²), is heat in R_i.
            let mean_v = r * i + (v0 - r * i) * phi;
            rc_loss += i * mean_v * dt_s - 0.5 * c * (v1 * v1 - v0 * v0);
            next.push(v1);
        }
        let avg_rc = a + b * i;
        let step = BatteryStep {
            current_a: i,
            voltage_v: v_oc - r0 * i - avg_rc,
            open_circuit_v: v_oc,
            soc_next: state.soc + self.soc_rate(i) * dt_s,
            loss_j: r0 * i * i * dt_s + rc_loss,
        };
        Ok((
            RcState {
                soc: step.soc_next,
                branch_v: next,
            },
            step,
            violation,
        ))
    }

    /// Energy stored in the RC capacitors \[J\].
    pub fn rc_energy_j(&self, state: &RcState) -> f64 {
        self.rc_pack()
            .iter()
            .zip(&state.branch_v)
            .map(|(&(_, c), &v)| 0.5 * c * v * v)
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn test_pack() -> Battery {
        let soc = vec![0.0, 0.5, 1.0];
        Battery::new(BatterySpec {
            name: "test".into(),
            chemistry: "Li-ion".into(),
            cells_in_series: 100,
            strings_in_parallel: 2,
            cell_capacity_ah: 5.0,
            voc_cell: Map1::new("voc", "soc", soc.clone(), vec![3.4, 3.7, 4.1]).unwrap(),
            r0_discharge_cell: Map1::new("r0d", "soc", soc.clone(), vec![0.004, 0.002, 0.002])
                .unwrap(),
            r0_charge_cell: Map1::new("r0c", "soc", soc, vec![0.003, 0.003, 0.004]).unwrap(),
            rc_branches: vec![RcBranch {
                resistance_ohm: 0.001,
                capacitance_f: 20_000.0,
            }],
            coulombic_efficiency_charge: 0.98,
            coulombic_efficiency_discharge: 1.0,
            current_max_discharge_a: 200.0,
            current_max_charge_a: 150.0,
            cell_voltage_window_v: (2.8, 4.2),
        })
        .unwrap()
    }

    #[test]
    fn pack_scaling_2_38_to_2_40() {
        let b = test_pack();
        assert!((b.open_circuit_v(0.5).unwrap() - 370.0).abs() < 1e-9);
        assert!((b.r0_ohm(0.5, true).unwrap() - 0.1).abs() < 1e-12); // 100/2 · 2 mΩ
        assert!((b.r0_ohm(0.5, false).unwrap() - 0.15).abs() < 1e-12);
        let (r, c) = b.rc_pack()[0];
        assert!((r - 0.05).abs() < 1e-12 && (c - 400.0).abs() < 1e-9); // 50·1 mΩ, 20 kF/50
        assert_eq!(b.capacity_ah(), 10.0);
    }

    #[test]
    fn current_2_37_reproduces_power_2_36() {
        let b = test_pack();
        for p in [-40_000.0, -1.0, 0.0, 1.0, 25_000.0, 60_000.0] {
            let i = b.current_a(0.5, p).unwrap();
            let (v, r) = (370.0, if p > 0.0 { 0.1 } else { 0.15 });
            assert!(
                (v * i - r * i * i - p).abs() < 1e-6 * p.abs().max(1.0),
                "P = {p}"
            );
        }
        // V²/(4R) = 370²/0.4 = 342 250 W: beyond is not deliverable, never NaN.
        assert!(matches!(
            b.current_a(0.5, 350_000.0),
            Err(BatteryLimit::NotDeliverable { .. })
        ));
        // 200 A limit: (370 − 0.1·200)·200 = 70 kW; 80 kW needs more current.
        assert!(matches!(
            b.current_a(0.5, 80_000.0),
            Err(BatteryLimit::Current { .. })
        ));
        assert!(matches!(
            b.current_a(1.2, 1.0),
            Err(BatteryLimit::Soc { .. })
        ));
        let (p_dis, p_chg) = b.power_limits_w(0.5).unwrap();
        assert!((p_dis - 70_000.0).abs() < 1e-6);
        // Charge: 150 A (V_max 420 V allows (420 − 370)/0.15 = 333 A): −(370 + 0.15·150)·150.
        assert!((p_chg + (370.0 + 22.5) * 150.0).abs() < 1e-6);
    }

    #[test]
    fn soc_dynamics_2_33() {
        let b = test_pack();
        // 36 A for 100 s from a 10 Ah pack: ΔSOC = −3600/36000 = −0.1.
        assert!((b.soc_rate(36.0) * 100.0 + 0.1).abs() < 1e-15);
        // Charging at the same current stores only η_c of the charge.
        assert!((b.soc_rate(-36.0) * 100.0 - 0.098).abs() < 1e-15);
        let s = b.step_rint(0.5, 10_000.0, 1.0).unwrap();
        assert!((s.soc_next - (0.5 - s.current_a / 36_000.0)).abs() < 1e-15);
        assert!((s.voltage_v * s.current_a - 10_000.0).abs() < 1e-6);
    }

    #[test]
    fn rc_step_exact_branch_and_energy() {
        let b = test_pack();
        let mut state = b.rested(0.6);
        let dt = 1.0;
        let (next, step) = b.step_rc(&state, 20_000.0, dt).unwrap();
        // Terminal energy is exactly P·Δt with the step-average voltage.
        assert!((step.voltage_v * step.current_a * dt - 20_000.0).abs() < 1e-6);
        // Branch voltage after 1 s from rest: R I (1 − e^{−1/τ}), τ = 0.05·400 = 20 s.
        let expected = 0.05 * step.current_a * (1.0 - (-1.0f64 / 20.0).exp());
        assert!((next.branch_v[0] - expected).abs() < 1e-12);
        // Energy balance over many steps: chemical = terminal + heat + stored in C.
        let (mut chem, mut term, mut heat) = (0.0, 0.0, 0.0);
        for k in 0..200 {
            let p = if k % 50 < 25 { 30_000.0 } else { -20_000.0 };
            let (n, s) = b.step_rc(&state, p, dt).unwrap();
            chem += s.open_circuit_v * s.current_a * dt;
            term += p * dt;
            heat += s.loss_j;
            state = n;
        }
        let stored: f64 = b
            .rc_pack()
            .iter()
            .zip(&state.branch_v)
            .map(|(&(_, c), &v)| 0.5 * c * v * v)
            .sum();
        assert!(
            (chem - term - heat - stored).abs() < 1e-6 * chem.abs().max(term.abs()),
            "{chem} {term} {heat} {stored}"
        );
        assert!(heat > 0.0);
    }
}
