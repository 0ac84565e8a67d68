//! Planetary gear set (seed §2.4.4, (2.20)–(2.23)).
//!
//! With ρ = N_s/N_r, the kinematics are (1 + ρ)·ω_c = ρ·ω_s + ω_r (2.21) and
//! the steady-state, lossless torques are T_c = (1 + ρ)·T_r (2.23a) and
//! T_s = ρ·T_r (2.23b), with the seed's sign convention: the carrier torque
//! balances the sun and ring torques, T_c = T_s + T_r. Any two speeds give the
//! third; any one torque gives the other two.
//!
//! With lossy meshes (efficiency η₀ of the sun–planet–ring train seen from
//! the carrier, Willis), the torques depend on which of sun and ring drives
//! in the carrier's frame: see [`Planetary::carrier_torque_shares`].

use serde::Serialize;

use crate::param::ParamError;

/// A call of [`Planetary::speeds`] or [`Planetary::torques`] with the wrong
/// number of known shafts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ShaftsGiven {
    /// The speeds need exactly two known shafts (2.21).
    #[error("planetary speeds: give exactly two of sun, carrier, ring")]
    NotTwoSpeeds,
    /// The torques need exactly one known shaft (2.23a)–(2.23b).
    #[error("planetary torques: give exactly one of sun, carrier, ring")]
    NotOneTorque,
}

/// A planetary gear set.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Planetary {
    /// N_s.
    pub sun_teeth: u32,
    /// N_r.
    pub ring_teeth: u32,
}

/// The three shafts' speeds \[rad/s\] or torques \[N·m\].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Shafts {
    /// Sun.
    pub sun: f64,
    /// Carrier.
    pub carrier: f64,
    /// Ring.
    pub ring: f64,
}

impl Planetary {
    /// A gear set; the ring has more teeth than the sun.
    pub fn new(sun_teeth: u32, ring_teeth: u32) -> Result<Self, ParamError> {
        if sun_teeth == 0 {
            return Err(ParamError::new(
                "sun_teeth",
                "must be at least 1",
                sun_teeth,
            ));
        }
        if ring_teeth <= sun_teeth {
            return Err(ParamError::new(
                "ring_teeth",
                format!("must be more than sun_teeth = {sun_teeth}"),
                ring_teeth,
            ));
        }
        Ok(Self {
            sun_teeth,
            ring_teeth,
        })
    }

    /// ρ = N_s/N_r.
    pub fn rho(&self) -> f64 {
        f64::from(self.sun_teeth) / f64::from(self.ring_teeth)
    }

    /// The shares (ring, sun) of a carrier torque T_c that the ring and the
    /// sun carry, with mesh efficiency `eta0` of the sun–planet–ring train in
    /// the carrier's frame, at carrier and ring speeds ω_c, ω_r \[rad/s\]. In
    /// that frame power flows through the meshes from the sun when the ring
    /// turns faster than the carrier (T_r = η₀·T_s/ρ), else from the ring
    /// (T_r = T_s/(η₀·ρ)); with T_s + T_r = T_c (2.23):
    /// (η₀, ρ)/(ρ + η₀) or (1, η₀·ρ)/(1 + η₀·ρ). η₀ = 1 gives (1, ρ)/(1 + ρ).
    /// The mesh loss is T_c·ω_c − T_r·ω_r − T_s·ω_s ≥ 0.
    pub fn carrier_torque_shares(
        &self,
        eta0: f64,
        carrier_speed: f64,
        ring_speed: f64,
    ) -> (f64, f64) {
        let r = self.rho();
        if ring_speed > carrier_speed {
            (eta0 / (r + eta0), r / (r + eta0))
        } else {
            (1.0 / (1.0 + eta0 * r), eta0 * r / (1.0 + eta0 * r))
        }
    }

    /// The missing speed from exactly two known ones (2.21).
    pub fn speeds(
        &self,
        sun: Option<f64>,
        carrier: Option<f64>,
        ring: Option<f64>,
    ) -> Result<Shafts, ShaftsGiven> {
        let r = self.rho();
        match (sun, carrier, ring) {
            (Some(s), Some(c), None) => Ok(Shafts {
                sun: s,
                carrier: c,
                ring: (1.0 + r) * c - r * s,
            }),
            (Some(s), None, Some(g)) => Ok(Shafts {
                sun: s,
                carrier: (r * s + g) / (1.0 + r),
                ring: g,
            }),
            (None, Some(c), Some(g)) => Ok(Shafts {
                sun: ((1.0 + r) * c - g) / r,
                carrier: c,
                ring: g,
            }),
            _ => Err(ShaftsGiven::NotTwoSpeeds),
        }
    }

    /// The other two torques from exactly one known one (2.23a)–(2.23b).
    pub fn torques(
        &self,
        sun: Option<f64>,
        carrier: Option<f64>,
        ring: Option<f64>,
    ) -> Result<Shafts, ShaftsGiven> {
        let r = self.rho();
        let ring = match (sun, carrier, ring) {
            (Some(s), None, None) => s / r,
            (None, Some(c), None) => c / (1.0 + r),
            (None, None, Some(g)) => g,
            _ => return Err(ShaftsGiven::NotOneTorque),
        };
        Ok(Shafts {
            sun: r * ring,
            carrier: (1.0 + r) * ring,
            ring,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinematics_2_21_by_hand() {
        // 30/78 (ρ = 5/13): engine (carrier) 2000 rad/s·… use 260 and 130 for round numbers.
        let p = Planetary::new(30, 78).unwrap();
        assert!((p.rho() - 30.0 / 78.0).abs() < 1e-15);
        // ω_s = 260, ω_r = 130: ω_c = (5/13·260 + 130)/(18/13) = (100 + 130)·13/18 = 166.11…
        let s = p.speeds(Some(260.0), None, Some(130.0)).unwrap();
        assert!((s.carrier - 230.0 * 13.0 / 18.0).abs() < 1e-12);
        // Round trips through every pair.
        let t = p.speeds(Some(s.sun), Some(s.carrier), None).unwrap();
        assert!((t.ring - 130.0).abs() < 1e-12);
        let u = p.speeds(None, Some(s.carrier), Some(s.ring)).unwrap();
        assert!((u.sun - 260.0).abs() < 1e-12);
        // Ring locked: ω_s = (1 + 1/ρ)… i.e. the fixed ratio between carrier and sun.
        let locked = p.speeds(None, Some(100.0), Some(0.0)).unwrap();
        assert!((locked.sun - 100.0 * 18.0 / 5.0).abs() < 1e-12);
        assert!(p.speeds(Some(1.0), None, None).is_err());
    }

    #[test]
    fn torques_2_23_and_power_balance() {
        let p = Planetary::new(30, 78).unwrap();
        // Engine torque 142 N·m on the carrier: ring 142·13/18 = 102.56, sun 142·5/18 = 39.44.
        let t = p.torques(None, Some(142.0), None).unwrap();
        assert!((t.ring - 142.0 * 13.0 / 18.0).abs() < 1e-12);
        assert!((t.sun - 142.0 * 5.0 / 18.0).abs() < 1e-12);
        assert!((t.carrier - t.sun - t.ring).abs() < 1e-12);
        // Lossless: carrier power in = sun + ring power out, at any kinematically consistent speeds.
        let w = p.speeds(Some(-80.0), None, Some(300.0)).unwrap();
        let p_in = t.carrier * w.carrier;
        assert!((p_in - t.sun * w.sun - t.ring * w.ring).abs() < 1e-9);
        assert!(Planetary::new(78, 30).is_err());
    }

    #[test]
    fn lossy_meshes_take_power_whichever_way_it_flows() {
        let p = Planetary::new(30, 78).unwrap();
        let r = p.rho();
        // Lossless: (1, ρ)/(1 + ρ) either way.
        for (wc, wr) in [(150.0, 250.0), (250.0, 100.0)] {
            let (a, b) = p.carrier_torque_shares(1.0, wc, wr);
            assert!((a - 1.0 / (1.0 + r)).abs() < 1e-15 && (b - r / (1.0 + r)).abs() < 1e-15);
        }
        // Lossy: the shares still add to one (torque balance) and the loss is
        // (1 − η₀) of the mesh power in the carrier frame, |T_s·(ω_s − ω_c)|.
        let eta0 = 0.98 * 0.98;
        for (wc, wr) in [(150.0, 250.0), (250.0, 100.0), (300.0, 0.0)] {
            let (a, b) = p.carrier_torque_shares(eta0, wc, wr);
            assert!((a + b - 1.0).abs() < 1e-15);
            let ws = p.speeds(None, Some(wc), Some(wr)).unwrap().sun;
            let tc = 100.0;
            let loss = tc * wc - a * tc * wr - b * tc * ws;
            let (ts, tr) = (b * tc, a * tc);
            let mesh = (ts * (ws - wc)).abs().max((tr * (wr - wc)).abs());
            assert!(loss > 0.0, "{wc} {wr}: {loss}");
            assert!(
                (loss - (1.0 - eta0) * mesh).abs() < 1e-9 * mesh,
                "{loss} vs {mesh}"
            );
        }
    }
}
