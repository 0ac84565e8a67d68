//! Electric machines (seed §2.4.6, (2.30)–(2.31)).
//!
//! The machine is a map from shaft speed ω \[rad/s\] and torque T \[N·m\]
//! (motoring T·ω > 0, generating T·ω < 0) to electric power at its terminals.
//! With the efficiency η(ω, T) of (2.31), P_elec = T·ω/η when motoring and
//! P_elec = T·ω·η when generating. hevopt stores the map as electric power
//! P_elec(ω, T) (bilinear in the grid), which is smooth through T = 0 where
//! the efficiency is not defined. A constant power-electronics efficiency η_pe
//! sits between machine and DC bus: P_bus = P_elec/η_pe (motoring),
//! P_elec·η_pe (generating).
//!
//! The torque limit is constant torque up to the base speed, then constant
//! power: T_max(ω) = min(T_peak, P_max/ω), up to the top speed; generating is
//! limited symmetrically.
//!
//! Where no measured map is at hand, [`LossModel`] generates one from the
//! classic loss split P_loss = k_cu·T² + k_fe·ω + k_w·ω³ + P_0 (copper, iron,
//! windage and constant losses), so P_elec = T·ω + P_loss.

use crate::param::ParamError;
use serde::Serialize;

use super::engine::RPM_PER_RADPS;
use super::map::{Axis, Map1, Map2, MapError};

/// Why a machine cannot deliver a request.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error, Serialize)]
pub enum MotorLimit {
    /// Faster than the top speed (or negative).
    #[error("machine speed {speed_rpm:.0} rpm is outside 0–{max_rpm:.0} rpm")]
    Speed {
        /// Requested speed \[rpm\].
        speed_rpm: f64,
        /// Top speed \[rpm\].
        max_rpm: f64,
    },
    /// More torque than the limit at this speed.
    #[error(
        "machine torque {torque_nm:.1} N·m exceeds its limit ±{max_nm:.1} N·m at {speed_rpm:.0} rpm"
    )]
    Torque {
        /// Requested torque.
        torque_nm: f64,
        /// Limit at this speed.
        max_nm: f64,
        /// Speed \[rpm\].
        speed_rpm: f64,
    },
}

/// Every efficiency in (0, 1], or the first that is not.
fn efficiencies_in_range<'a>(mut values: impl Iterator<Item = &'a f64>) -> Result<(), String> {
    match values.find(|&&e| !(e > 0.0 && e <= 1.0)) {
        Some(bad) => Err(format!("efficiencies must be in (0, 1], found {bad}")),
        None => Ok(()),
    }
}

/// Loss coefficients of the parametric model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LossModel {
    /// k_cu \[W/(N·m)²\].
    pub copper_w_per_nm2: f64,
    /// k_fe \[W/(rad/s)\].
    pub iron_w_per_radps: f64,
    /// k_w \[W/(rad/s)³\].
    pub windage_w_per_radps3: f64,
    /// P_0 \[W\].
    pub constant_w: f64,
}

impl LossModel {
    /// Coefficients from loss fractions of the rated power P_max at the rated
    /// point: copper loss `copper` · P_max at T_peak, iron `iron` · P_max at the
    /// base speed, windage `windage` · P_max at the top speed, constant
    /// `constant` · P_max.
    pub fn from_fractions(
        peak_torque_nm: f64,
        max_power_w: f64,
        max_speed_radps: f64,
        [copper, iron, windage, constant]: [f64; 4],
    ) -> Self {
        let base = max_power_w / peak_torque_nm;
        Self {
            copper_w_per_nm2: copper * max_power_w / (peak_torque_nm * peak_torque_nm),
            iron_w_per_radps: iron * max_power_w / base,
            windage_w_per_radps3: windage * max_power_w / max_speed_radps.powi(3),
            constant_w: constant * max_power_w,
        }
    }

    /// P_loss(ω, T) \[W\].
    pub fn loss_w(&self, w: f64, t: f64) -> f64 {
        let w = w.abs();
        self.copper_w_per_nm2 * t * t
            + self.iron_w_per_radps * w
            + self.windage_w_per_radps3 * w * w * w
            + self.constant_w
    }
}

/// An electric machine with its power electronics; pure and `Send + Sync`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ElectricMachine {
    /// Name.
    pub name: String,
    /// T_peak \[N·m\].
    pub peak_torque_nm: f64,
    /// P_max \[W\].
    pub max_power_w: f64,
    /// Top speed \[rad/s\].
    pub max_speed_radps: f64,
    /// η_pe ∈ (0, 1].
    pub electronics_efficiency: f64,
    /// Rotor inertia \[kg·m²\].
    pub inertia_kg_m2: f64,
    /// P_elec(ω, T) at the machine terminals \[W\], over 0…ω_max × −T_peak…T_peak.
    power_map: Map2,
}

impl ElectricMachine {
    /// A machine from its limits and an electric-power map (terminal power,
    /// before the power electronics) covering 0…top speed × ±peak torque.
    pub fn new(
        name: &str,
        peak_torque_nm: f64,
        max_power_w: f64,
        max_speed_radps: f64,
        electronics_efficiency: f64,
        inertia_kg_m2: f64,
        power_map: Map2,
    ) -> Result<Self, MapError> {
        let err = |problem: String| MapError {
            map: format!("machine `{name}`"),
            problem,
        };
        for (key, v) in [
            ("peak torque", peak_torque_nm),
            ("max power", max_power_w),
            ("top speed", max_speed_radps),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(err(format!("{key} must be positive, found {v}")));
            }
        }
        if !(electronics_efficiency > 0.0 && electronics_efficiency <= 1.0) {
            return Err(err(format!(
                "power-electronics efficiency must be in (0, 1], found {electronics_efficiency}"
            )));
        }
        let (x, y) = (power_map.x_axis(), power_map.y_axis());
        if x.min() > 0.0
            || !x.contains(max_speed_radps)
            || !y.contains(-peak_torque_nm)
            || !y.contains(peak_torque_nm)
        {
            return Err(err(format!(
                "the power map must cover 0–{:.0} rpm and ±{peak_torque_nm} N·m",
                max_speed_radps * RPM_PER_RADPS
            )));
        }
        // Efficiency ≤ 1 in both directions: P_elec ≥ T·ω everywhere on the grid.
        for (i, &w) in x.values().iter().enumerate() {
            for (j, &t) in y.values().iter().enumerate() {
                if power_map.values()[[i, j]] < t * w - 1e-6 * (t * w).abs().max(1.0) {
                    return Err(err(format!(
                        "at {:.0} rpm, {t:.1} N·m the electric power is below the mechanical (efficiency > 1)",
                        w * RPM_PER_RADPS
                    )));
                }
            }
        }
        Ok(Self {
            name: name.to_string(),
            peak_torque_nm,
            max_power_w,
            max_speed_radps,
            electronics_efficiency,
            inertia_kg_m2,
            power_map,
        })
    }

    /// A machine whose map comes from the loss model, on a 41 × 81 grid.
    pub fn from_loss_model(
        name: &str,
        peak_torque_nm: f64,
        max_power_w: f64,
        max_speed_radps: f64,
        electronics_efficiency: f64,
        inertia_kg_m2: f64,
        losses: LossModel,
    ) -> Result<Self, MapError> {
        Self::on_grid(
            name,
            (peak_torque_nm, max_power_w, max_speed_radps),
            electronics_efficiency,
            inertia_kg_m2,
            |w, t| t * w + losses.loss_w(w, t),
        )
    }

    /// A machine whose terminal power `electric_power_w(ω, T)` is tabulated on
    /// a 41 × 81 grid over 0…top speed × ±peak torque.
    fn on_grid(
        name: &str,
        (peak_torque_nm, max_power_w, max_speed_radps): (f64, f64, f64),
        electronics_efficiency: f64,
        inertia_kg_m2: f64,
        electric_power_w: impl Fn(f64, f64) -> f64,
    ) -> Result<Self, MapError> {
        let e = |p: ParamError| MapError {
            map: name.into(),
            problem: p.to_string(),
        };
        let speeds = Axis::linspace(0.0, max_speed_radps, 41).map_err(e)?;
        let torques = Axis::linspace(-peak_torque_nm, peak_torque_nm, 81).map_err(e)?;
        let map = Map2::from_fn(
            name,
            ("speed", speeds),
            ("torque", torques),
            electric_power_w,
        )?;
        Self::new(
            name,
            peak_torque_nm,
            max_power_w,
            max_speed_radps,
            electronics_efficiency,
            inertia_kg_m2,
            map,
        )
    }

    /// A machine whose efficiency depends on its output alone, η(|T·ω|/P_max)
    /// interpolated in `curve` (power fractions 0…1, efficiencies), on a
    /// 41 × 81 grid — the form of FASTSim's machine curves, which include the
    /// power electronics (then `electronics_efficiency` = 1). Losses vanish
    /// with the output: such a machine has no drag in neutral.
    pub fn from_power_curve(
        name: &str,
        peak_torque_nm: f64,
        max_power_w: f64,
        max_speed_radps: f64,
        electronics_efficiency: f64,
        inertia_kg_m2: f64,
        curve: &Map1,
    ) -> Result<Self, MapError> {
        let err = |problem: String| MapError {
            map: format!("machine `{name}` efficiency by power"),
            problem,
        };
        let (lo, hi) = (curve.axis().min(), curve.axis().max());
        if lo != 0.0 || hi < 1.0 {
            return Err(err(format!(
                "power fractions must run from 0 to at least 1, found {lo}…{hi}"
            )));
        }
        efficiencies_in_range(curve.values().iter()).map_err(err)?;
        Self::on_grid(
            name,
            (peak_torque_nm, max_power_w, max_speed_radps),
            electronics_efficiency,
            inertia_kg_m2,
            |w, t| {
                let p = t * w;
                let eta = curve.eval_clamped((p.abs() / max_power_w).min(hi));
                if p >= 0.0 { p / eta } else { p * eta }
            },
        )
    }

    /// A machine from a measured efficiency map η(ω, T) (2.31), converted to
    /// electric power on its grid (0 where T·ω = 0, where η is not defined).
    pub fn from_efficiency_map(
        name: &str,
        peak_torque_nm: f64,
        max_power_w: f64,
        max_speed_radps: f64,
        electronics_efficiency: f64,
        inertia_kg_m2: f64,
        efficiency: &Map2,
    ) -> Result<Self, MapError> {
        efficiencies_in_range(efficiency.values().iter()).map_err(|problem| MapError {
            map: name.into(),
            problem,
        })?;
        let map = Map2::from_fn(
            name,
            ("speed", efficiency.x_axis().clone()),
            ("torque", efficiency.y_axis().clone()),
            |w, t| {
                let eta = efficiency.eval(w, t).unwrap_or(1.0);
                let p = t * w;
                if p >= 0.0 { p / eta } else { p * eta }
            },
        )?;
        Self::new(
            name,
            peak_torque_nm,
            max_power_w,
            max_speed_radps,
            electronics_efficiency,
            inertia_kg_m2,
            map,
        )
    }

    /// T_max(ω) = min(T_peak, P_max/ω) \[N·m\].
    pub fn max_torque(&self, w: f64) -> Result<f64, MotorLimit> {
        let a = w.abs();
        if !(a.is_finite() && a <= self.max_speed_radps * (1.0 + 1e-12)) {
            return Err(MotorLimit::Speed {
                speed_rpm: w * RPM_PER_RADPS,
                max_rpm: self.max_speed_radps * RPM_PER_RADPS,
            });
        }
        Ok(if a > 0.0 {
            self.peak_torque_nm.min(self.max_power_w / a)
        } else {
            self.peak_torque_nm
        })
    }

    /// Electric power at the machine terminals P_elec(ω, T) \[W\] (2.31).
    pub fn terminal_power_w(&self, w: f64, t: f64) -> Result<f64, MotorLimit> {
        let t_max = self.max_torque(w)?;
        if t.abs() > t_max * (1.0 + 1e-12) {
            return Err(MotorLimit::Torque {
                torque_nm: t,
                max_nm: t_max,
                speed_rpm: w * RPM_PER_RADPS,
            });
        }
        if t == 0.0 && w == 0.0 {
            return Ok(0.0); // at rest with no torque the machine is switched off
        }
        // The map is defined for ω ≥ 0; a reversed machine mirrors it (T·ω unchanged).
        let (w, t) = if w < 0.0 { (-w, -t) } else { (w, t) };
        Ok(self
            .power_map
            .eval(w.min(self.power_map.x_axis().max()), t)
            .unwrap_or(f64::INFINITY))
    }

    /// DC-bus power P_bus \[W\]: P_elec through the power electronics.
    #[inline]
    pub fn bus_power_w(&self, w: f64, t: f64) -> Result<f64, MotorLimit> {
        let p = self.terminal_power_w(w, t)?;
        Ok(if p >= 0.0 {
            p / self.electronics_efficiency
        } else {
            p * self.electronics_efficiency
        })
    }

    /// η(ω, T) of (2.31), machine alone: T·ω/P_elec motoring, P_elec/(T·ω) generating.
    pub fn efficiency(&self, w: f64, t: f64) -> Option<f64> {
        let p_mech = t * w;
        let p_elec = self.terminal_power_w(w, t).ok()?;
        if p_mech > 0.0 && p_elec > 0.0 {
            Some(p_mech / p_elec)
        } else if p_mech < 0.0 && p_elec < 0.0 {
            Some(p_elec / p_mech)
        } else {
            None
        }
    }

    /// Highest efficiency over the map grid inside the limits, with (ω, T).
    pub fn peak_efficiency(&self) -> (f64, f64, f64) {
        let mut best = (0.0, 0.0, 0.0);
        for &w in self.power_map.x_axis().values() {
            for &t in self.power_map.y_axis().values() {
                if let Some(e) = self.efficiency(w, t)
                    && e > best.0
                {
                    best = (e, w, t);
                }
            }
        }
        best
    }

    /// The electric-power map.
    pub fn power_map(&self) -> &Map2 {
        &self.power_map
    }

    /// The torque-limit curve sampled at `n` speeds (for reports and plots).
    pub fn torque_curve(&self, n: usize) -> Map1 {
        let speeds: Vec<f64> = (0..n.max(2))
            .map(|i| self.max_speed_radps * i as f64 / (n.max(2) - 1) as f64)
            .collect();
        let torques = speeds
            .iter()
            .map(|&w| self.max_torque(w).unwrap_or(0.0))
            .collect();
        Map1::new(&self.name, "speed", speeds, torques).expect("increasing speeds")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn test_machine() -> ElectricMachine {
        let (t, p, w) = (163.0, 53_000.0, 17_000.0 / RPM_PER_RADPS);
        let losses = LossModel::from_fractions(t, p, w, [0.03, 0.01, 0.005, 0.001]);
        ElectricMachine::from_loss_model("mg2", t, p, w, 0.97, 0.03, losses).unwrap()
    }

    #[test]
    fn torque_limit_constant_torque_then_constant_power() {
        let m = test_machine();
        let base = 53_000.0 / 163.0;
        assert_eq!(m.max_torque(0.0).unwrap(), 163.0);
        assert_eq!(m.max_torque(0.5 * base).unwrap(), 163.0);
        assert!((m.max_torque(2.0 * base).unwrap() - 81.5).abs() < 1e-9);
        assert!(matches!(
            m.max_torque(2000.0),
            Err(MotorLimit::Speed { .. })
        ));
        assert!(matches!(
            m.bus_power_w(100.0, 170.0),
            Err(MotorLimit::Torque { .. })
        ));
    }

    #[test]
    fn power_2_31_and_electronics() {
        let m = test_machine();
        let (w, t) = (500.0, 60.0);
        let losses = LossModel::from_fractions(
            163.0,
            53_000.0,
            17_000.0 / RPM_PER_RADPS,
            [0.03, 0.01, 0.005, 0.001],
        );
        let exact = t * w + losses.loss_w(w, t);
        // Bilinear interpolation of a function quadratic in T and cubic in ω:
        // grid error well under 0.5 % here.
        let p = m.terminal_power_w(w, t).unwrap();
        assert!((p - exact).abs() / exact < 5e-3, "{p} vs {exact}");
        let eta = m.efficiency(w, t).unwrap();
        assert!((p - t * w / eta).abs() < 1e-6);
        assert!((m.bus_power_w(w, t).unwrap() - p / 0.97).abs() < 1e-9);
        // Generating: less electric power than mechanical, loss positive.
        let g = m.terminal_power_w(w, -t).unwrap();
        assert!(g < 0.0 && g > -t * w);
        assert!((m.bus_power_w(w, -t).unwrap() - g * 0.97).abs() < 1e-9);
        assert_eq!(m.bus_power_w(0.0, 0.0).unwrap(), 0.0);
        let (peak, _, _) = m.peak_efficiency();
        assert!(peak > 0.9 && peak < 0.99, "{peak}");
    }

    #[test]
    fn efficiency_map_input_and_rejection_of_efficiency_above_one() {
        let speeds = vec![0.0, 500.0, 1000.0];
        let torques = vec![-100.0, 0.0, 100.0];
        let eta = Map2::new(
            "eta",
            ("speed", speeds.clone()),
            ("torque", torques.clone()),
            vec![vec![0.9; 3]; 3],
        )
        .unwrap();
        let m = ElectricMachine::from_efficiency_map("m", 100.0, 50_000.0, 1000.0, 1.0, 0.0, &eta)
            .unwrap();
        assert!((m.terminal_power_w(500.0, 100.0).unwrap() - 50_000.0 / 0.9).abs() < 1e-6);
        assert!((m.terminal_power_w(500.0, -100.0).unwrap() + 50_000.0 * 0.9).abs() < 1e-6);
        let bad = Map2::new(
            "p",
            ("speed", speeds),
            ("torque", torques),
            vec![vec![0.0; 3], vec![0.0; 3], vec![-1e6, 0.0, 0.0]],
        )
        .unwrap();
        assert!(ElectricMachine::new("m", 100.0, 5e4, 1000.0, 1.0, 0.0, bad).is_err());
    }

    #[test]
    fn a_power_curve_machine_has_the_curves_efficiency_and_no_no_load_loss() {
        let (t, p, w) = (163.0, 53_000.0, 17_000.0 / RPM_PER_RADPS);
        let curve = Map1::new("eta", "power", vec![0.0, 0.5, 1.0], vec![0.8, 0.95, 0.9]).unwrap();
        let m = ElectricMachine::from_power_curve("mg", t, p, w, 1.0, 0.0, &curve).unwrap();
        // On a grid node: 5 % of the top speed (node 2 of 40), full torque: 27 % of P_max.
        let (wn, tn) = (0.05 * w, t);
        let frac = wn * tn / p;
        let eta = 0.8 + (0.95 - 0.8) * frac / 0.5;
        assert!((m.efficiency(wn, tn).unwrap() - eta).abs() < 1e-9);
        assert!((m.efficiency(wn, -tn).unwrap() - eta).abs() < 1e-9);
        // No torque, no loss: no drag when it turns in neutral.
        assert_eq!(m.terminal_power_w(0.5 * w, 0.0).unwrap(), 0.0);
        let bad = Map1::new("eta", "power", vec![0.0, 1.0], vec![0.9, 1.2]).unwrap();
        assert!(ElectricMachine::from_power_curve("mg", t, p, w, 1.0, 0.0, &bad).is_err());
    }
}
