//! The road-load and wheel sections of a vehicle file.

use serde::Deserialize;
use toml::Spanned;

use super::Num;
use super::check::Checker;
use crate::components::wheel::{BrakeBlending, DrivenAxle, Wheels};
use crate::roadload::Resistance;
use crate::vehicle::VehicleError;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RoadLoadFile {
    pub(super) drag_coefficient: Option<Num>,
    pub(super) frontal_area_m2: Option<Num>,
    pub(super) rolling_c0: Option<Num>,
    pub(super) rolling_c1_s_per_m: Option<Num>,
    pub(super) coastdown_a_n: Option<Num>,
    pub(super) coastdown_b_n_per_mps: Option<Num>,
    pub(super) coastdown_c_n_per_mps2: Option<Num>,
    pub(super) target_a_lbf: Option<Num>,
    pub(super) target_b_lbf_per_mph: Option<Num>,
    pub(super) target_c_lbf_per_mph2: Option<Num>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct EnvironmentFile {
    pub(super) air_density_kg_m3: Option<Num>,
    pub(super) gravity_mps2: Option<Num>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct WheelsFile {
    pub(super) friction_coefficient: Option<Num>,
    pub(super) cg_to_front_axle_m: Option<Num>,
    pub(super) cg_to_rear_axle_m: Option<Num>,
    pub(super) cg_height_m: Option<Num>,
    pub(super) driven_axle: Option<DrivenAxle>,
    pub(super) brake_blending: Option<BlendingName>,
    pub(super) regen_min_speed_kmh: Option<Num>,
}

/// `wheels.brake_blending`: see [`BrakeBlending`].
#[derive(Deserialize, Clone, Copy, PartialEq)]
#[serde(rename_all = "snake_case")]
pub(super) enum BlendingName {
    Proportional,
    Series,
}

/// One complete set of road-load keys, never two.
pub(super) fn resistance(
    spanned: &Spanned<RoadLoadFile>,
    check: &Checker<'_>,
) -> Result<Resistance, VehicleError> {
    let r = spanned.get_ref();
    let physical = [
        &r.drag_coefficient,
        &r.frontal_area_m2,
        &r.rolling_c0,
        &r.rolling_c1_s_per_m,
    ];
    let si = [
        &r.coastdown_a_n,
        &r.coastdown_b_n_per_mps,
        &r.coastdown_c_n_per_mps2,
    ];
    let epa = [
        &r.target_a_lbf,
        &r.target_b_lbf_per_mph,
        &r.target_c_lbf_per_mph2,
    ];
    let given = |set: &[&Option<Num>]| set.iter().any(|x| x.is_some());
    let sets = [given(&physical), given(&si), given(&epa)];
    const CHOICES: &str = "give one set: drag_coefficient, frontal_area_m2, rolling_c0 \
        [, rolling_c1_s_per_m]; or coastdown_a_n, coastdown_b_n_per_mps, coastdown_c_n_per_mps2; \
        or target_a_lbf, target_b_lbf_per_mph, target_c_lbf_per_mph2";
    if sets.iter().filter(|&&s| s).count() != 1 {
        let what = if sets.iter().any(|&s| s) { "two" } else { "no" };
        return Err(check.at(
            spanned,
            "road_load",
            format!("{what} road-load sets given: {CHOICES}"),
        ));
    }
    let need = |x: &Option<Num>, key: &str| -> Result<Num, VehicleError> {
        x.clone().ok_or_else(|| {
            check.at(
                spanned,
                &format!("road_load.{key}"),
                format!("missing: {CHOICES}"),
            )
        })
    };
    if sets[0] {
        let cd = need(&r.drag_coefficient, "drag_coefficient")?;
        let af = need(&r.frontal_area_m2, "frontal_area_m2")?;
        let c0 = need(&r.rolling_c0, "rolling_c0")?;
        return Ok(Resistance::Physical {
            drag_coefficient: check.positive(&cd, "road_load.drag_coefficient", 2.0)?,
            frontal_area_m2: check.positive(&af, "road_load.frontal_area_m2", 20.0)?,
            rolling_c0: check.non_negative(&c0, "road_load.rolling_c0", 0.1)?,
            rolling_c1_s_per_m: match &r.rolling_c1_s_per_m {
                Some(x) => check.non_negative(x, "road_load.rolling_c1_s_per_m", 0.01)?,
                None => 0.0,
            },
        });
    }
    let (keys, set) = if sets[1] {
        (
            [
                "coastdown_a_n",
                "coastdown_b_n_per_mps",
                "coastdown_c_n_per_mps2",
            ],
            si,
        )
    } else {
        (
            [
                "target_a_lbf",
                "target_b_lbf_per_mph",
                "target_c_lbf_per_mph2",
            ],
            epa,
        )
    };
    let mut v = [0.0; 3];
    for i in 0..3 {
        let x = need(set[i], keys[i])?;
        let key = format!("road_load.{}", keys[i]);
        // B may be negative in EPA data (a fit of A + Bv + Cv² over 15–115 km/h).
        v[i] = if i == 1 {
            check.range(&x, &key, -1e4, true, 1e4)?
        } else {
            check.non_negative(&x, &key, 1e5)?
        };
    }
    Ok(if sets[1] {
        Resistance::Coastdown {
            a_n: v[0],
            b_n_per_mps: v[1],
            c_n_per_mps2: v[2],
        }
    } else {
        Resistance::from_epa_target(v)
    })
}

/// Wheels: defaults are those of a front-driven mid-size car (see vehicles/README.md).
pub(super) fn wheels(
    w: Option<&WheelsFile>,
    radius_m: f64,
    check: &Checker<'_>,
) -> Result<Wheels, VehicleError> {
    let get =
        |x: Option<&Num>, key: &str, default: f64, lo: f64, hi: f64| -> Result<f64, VehicleError> {
            match x {
                Some(x) => check.range(x, &format!("wheels.{key}"), lo, false, hi),
                None => Ok(default),
            }
        };
    let w_ref = w;
    let f = |sel: fn(&WheelsFile) -> Option<&Num>| w_ref.and_then(sel);
    let min_speed = f(|w| w.regen_min_speed_kmh.as_ref());
    let brake_blending = match w.and_then(|w| w.brake_blending) {
        None | Some(BlendingName::Proportional) => {
            if let Some(x) = min_speed {
                return Err(check.at(
                    x,
                    "wheels.regen_min_speed_kmh",
                    "applies to `brake_blending = \"series\"` only",
                ));
            }
            BrakeBlending::Proportional
        }
        Some(BlendingName::Series) => BrakeBlending::Series {
            min_speed_mps: match min_speed {
                Some(x) => check.range(x, "wheels.regen_min_speed_kmh", 0.0, true, 50.0)? / 3.6,
                None => 0.0,
            },
        },
    };
    Ok(Wheels {
        radius_m,
        friction_coefficient: get(
            f(|w| w.friction_coefficient.as_ref()),
            "friction_coefficient",
            0.85,
            0.0,
            1.5,
        )?,
        cg_to_front_axle_m: get(
            f(|w| w.cg_to_front_axle_m.as_ref()),
            "cg_to_front_axle_m",
            1.08,
            0.0,
            10.0,
        )?,
        cg_to_rear_axle_m: get(
            f(|w| w.cg_to_rear_axle_m.as_ref()),
            "cg_to_rear_axle_m",
            1.62,
            0.0,
            10.0,
        )?,
        cg_height_m: get(f(|w| w.cg_height_m.as_ref()), "cg_height_m", 0.55, 0.0, 5.0)?,
        driven_axle: w.and_then(|w| w.driven_axle).unwrap_or(DrivenAxle::Front),
        brake_blending,
    })
}
