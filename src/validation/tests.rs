//! Tests of the validation against EPA's measurements.

use super::*;
use crate::cycle::DriveCycle;

#[test]
fn the_measured_rows_parse() {
    let m = measurements().unwrap();
    // The presets' own: prius and p2 FTP-75, HWFET, US06; mazda3 FTP-75,
    // HWFET. Siblings: two Ioniqs, three Niros and the Prius Eco, three tests each.
    let own = m.iter().filter(|m| m.role == Role::Preset).count();
    assert_eq!((own, m.len()), (8, 26));
    let ftp = m
        .iter()
        .find(|m| m.preset == "prius" && m.role == Role::Preset && m.procedure == Procedure::Ftp75)
        .unwrap();
    assert_eq!(ftp.mpg, 78.0);
    assert_eq!(ftp.bags_mpg.len(), 4);
    assert_eq!(ftp.test_vehicle_id, "16-ZV1H");
    assert_eq!((ftp.tests, ftp.test_weight_lb), (1, 3375.0));
    assert_eq!(ftp.target_coefficients, [18.272, 0.29545, 0.013793]);
}

/// EPA ran the Prius Eco's FTP-75 three times (84.1, 84.1, 82.5 mpg; bag 1
/// 59.63…, 61.19…, 60.12…): one measurement, their means.
#[test]
fn repeated_tests_of_a_vehicle_are_averaged() {
    let m = measurements().unwrap();
    let eco = |p: Procedure| {
        m.iter()
            .find(|m| m.test_vehicle_id == "16-ZV2H" && m.procedure == p)
            .unwrap()
    };
    let ftp = eco(Procedure::Ftp75);
    assert_eq!((ftp.role, ftp.tests), (Role::Sibling, 3));
    assert!((ftp.mpg - (84.1 + 84.1 + 82.5) / 3.0).abs() < 1e-12);
    assert_eq!(ftp.test_number.split(' ').count(), 3);
    assert_eq!(ftp.test_weight_lb, 3250.0);
    assert_eq!(eco(Procedure::Us06).tests, 5);
    // Each bag the mean of the tests' bags, from the embedded rows.
    let mut reader = csv::Reader::from_reader(MEASURED_CSV.as_bytes());
    let headers = reader.headers().unwrap().clone();
    let at = |name: &str| headers.iter().position(|h| h == name).unwrap();
    let (id, code, bag1) = (
        at("Test Vehicle ID"),
        at("Test Procedure Cd"),
        at("FE Bag 1"),
    );
    let bag1s: Vec<f64> = reader
        .records()
        .map(|r| r.unwrap())
        .filter(|r| &r[id] == "16-ZV2H" && &r[code] == "21")
        .map(|r| r[bag1].parse().unwrap())
        .collect();
    assert_eq!(bag1s.len(), 3);
    let mean = bag1s.iter().sum::<f64>() / 3.0;
    assert!((ftp.bags_mpg[0] - mean).abs() < 1e-12);
}

/// A preset's own test vehicle is the one the preset carries (its test weight
/// and target coefficients), so the dynamometer leaves it as it is; a
/// sibling gets its own.
#[test]
fn a_sibling_runs_on_its_own_dynamometer_settings() {
    use crate::roadload::{LB_KG, Resistance};
    for m in measurements().unwrap() {
        let preset = Vehicle::preset(&m.preset).unwrap();
        let on = m.on_its_dynamometer(preset.clone());
        let (mass, resistance) = (
            m.test_weight_lb * LB_KG,
            Resistance::from_epa_target(m.target_coefficients),
        );
        match m.role {
            Role::Preset => {
                assert_eq!(on, preset);
                // The preset's mass is its test weight to 0.5 kg, its road load the row's.
                assert!(
                    (preset.road_load.mass_kg - mass).abs() < 0.5,
                    "{}",
                    m.preset
                );
                assert_eq!(preset.road_load.resistance, resistance, "{}", m.preset);
            }
            Role::Sibling => {
                assert_eq!(on.road_load.mass_kg, mass);
                assert_eq!(on.road_load.resistance, resistance);
                // The engine's speed per vehicle speed follows the two N/V.
                let scale = m.n_v_ratio / m.preset_n_v_ratio;
                let ratio = |v: &Vehicle| {
                    (v.final_drive.as_ref().map(|f| f.ratio))
                        .or(v.power_split.as_ref().map(|p| p.ring_to_wheels.ratio))
                        .unwrap()
                };
                assert!((ratio(&on) / ratio(&preset) - scale).abs() < 1e-12);
                if m.test_vehicle_id.starts_with("DE-") {
                    assert!((scale - 33.3 / 32.6).abs() < 1e-12, "the Niro's N/V");
                }
                assert_eq!(on.engine, preset.engine);
                assert_eq!(on.battery, preset.battery);
            }
        }
    }
}

#[test]
fn ftp75_bags_by_hand() {
    let udds = DriveCycle::builtin("udds").unwrap();
    let four = ftp75(&udds, true).unwrap();
    assert_eq!(
        four.bags,
        vec![(0, 505), (505, 1369), (1369, 1874), (1874, 2738)]
    );
    assert_eq!(four.cycle.steps(), 2738);
    assert_eq!(four.cycle.time_s()[1369 + 505], 1874.0);
    // The hot part repeats the cold one sample for sample.
    for k in 0..=1369 {
        assert_eq!(four.cycle.speed_mps()[1369 + k], udds.speed_mps()[k]);
    }
    let three = ftp75(&udds, false).unwrap();
    assert_eq!(three.bags.len(), 3);
    assert_eq!(three.cycle.steps(), 1369 + 505);
    // Bag distances: 3.59 mi (EPA) and the rest of the UDDS's 7.45 mi, 3.86 mi; bag 3 = bag 1.
    let d = |c: &DriveCycle, (a, b): (usize, usize)| {
        let (t, v) = (c.time_s(), c.speed_mps());
        (a..b)
            .map(|k| 0.5 * (v[k] + v[k + 1]) * (t[k + 1] - t[k]))
            .sum::<f64>()
    };
    let mi = 1609.344;
    assert!((d(&three.cycle, three.bags[0]) / mi - 3.59).abs() < 0.01);
    assert!((d(&three.cycle, three.bags[1]) / mi - 3.86).abs() < 0.01);
    assert!((d(&three.cycle, three.bags[2]) - d(&three.cycle, three.bags[0])).abs() < 1e-9);
}

#[test]
fn composite_weighting_by_hand() {
    // EPA's bag values of the Prius (16-ZV1H): 50.707, 126.291, 62.722, 114.352 mpg
    // over 3.59, 3.86, 3.59, 3.86 mi. By hand: FE₁₂ = 7.45 / (3.59/50.707 + 3.86/126.291)
    // = 73.55; FE₃₄ = 7.45 / (3.59/62.722 + 3.86/114.352) = 81.89;
    // 1 / (0.43/73.55 + 0.57/81.89) = 78.06, EPA's 78.0.
    let fe = [50.707, 126.291, 62.722, 114.352];
    let miles = [3.59, 3.86, 3.59, 3.86];
    let bags: Vec<Bag> = fe
        .iter()
        .zip(miles)
        .map(|(&e, d)| Bag {
            fuel_g: d / e,
            distance_m: d,
            mpg: e,
        })
        .collect();
    let fe12 = 7.45 / (3.59 / 50.707 + 3.86 / 126.291);
    let fe34 = 7.45 / (3.59 / 62.722 + 3.86 / 114.352);
    let by_hand = 1.0 / (0.43 / fe12 + 0.57 / fe34);
    assert!((ftp_composite(&bags).unwrap() - by_hand).abs() < 1e-9);
    assert!((by_hand - 78.0).abs() < 0.1, "{by_hand}");
    // Three bags: bag 2 stands for the hot stabilised phase.
    let fe32 = 7.45 / (3.59 / 62.722 + 3.86 / 126.291);
    let three = 1.0 / (0.43 / fe12 + 0.57 / fe32);
    assert!((ftp_composite(&bags[..3]).unwrap() - three).abs() < 1e-9);
    assert!(ftp_composite(&bags[..2]).is_none());
    // mpg by hand: 1 L over 100 km is 235.215 mpg.
    assert!((mpg(745.0, 100_000.0, 745.0) - 235.214_583).abs() < 1e-5);
    assert_eq!(mpg(0.0, 1000.0, 745.0), 0.0);
}

#[test]
fn the_warm_up_rules_force_the_engine_where_the_final_run_needs_it_and_no_longer() {
    // Prius, FTP-75, ECMS: the engine is required exactly where the rules
    // need it along the final run's own temperature (below
    // `engine_on_below_c`, after the catalyst heating, whose engine gives no
    // power: the car drives on its battery), up to one step per forced
    // interval (an end between two neighbouring plans is taken long). Forcing
    // whatever the previous plan needed instead would keep it on about twice
    // as long.
    let vehicle = Vehicle::preset("prius").unwrap();
    let thermal = vehicle.engine_thermal.unwrap();
    let udds = DriveCycle::builtin("udds").unwrap();
    let test = ftp75(&udds, true).unwrap();
    let mut problem = Problem::new(vehicle, test.cycle, ProblemOptions::default()).unwrap();
    let base = problem.table.clone();
    let soaks = [Soak {
        before_step: test.bags[2].0,
        duration_s: FTP_SOAK_S,
    }];
    let heating = warmup::catalyst_heating(&thermal, &problem.demands, &[0]);
    let ecms = strategy::preset::load("ecms").unwrap();
    let agreed = match plan_until_the_rules_agree(
        &mut problem,
        &base,
        ecms.as_ref(),
        &thermal,
        (&soaks, &heating),
    ) {
        Ok(a) => a,
        Err(_) => panic!("the warm-up rules and the plan did not agree"),
    };
    let needed = &agreed.plan.needed;
    assert!(needed.iter().zip(&agreed.forced).all(|(n, f)| !n || *f));
    let count = |v: &[bool]| v.iter().filter(|&&b| b).count();
    let intervals =
        agreed.forced.windows(2).filter(|w| w[1] && !w[0]).count() + usize::from(agreed.forced[0]);
    assert!(
        count(&agreed.forced) <= count(needed) + intervals,
        "forced {} steps, the rules need {} ({intervals} intervals)",
        count(&agreed.forced),
        count(needed)
    );
    // Cold: after the heating the rules need the engine until 40 °C.
    let heating_s = thermal.catalyst_heating_s as usize;
    assert_eq!(count(&heating), heating_s);
    assert!(count(needed) > 0 && !needed[..heating_s].iter().any(|&n| n));
    // The forced steps are engine-on in the run, the heating's engine-off;
    // the heating burns its rate, all of it while the engine gives no power.
    let rate = thermal.catalyst_heating_fuel_g_per_s.unwrap();
    let warm = &agreed.plan.warm;
    for (k, s) in agreed.plan.result.replay.steps.iter().enumerate() {
        if agreed.forced[k] {
            assert!(s.evaluation.engine.is_some(), "step {k}");
        }
        if heating[k] {
            assert!(s.evaluation.engine.is_none(), "step {k}");
            let dt = problem.demands[k].dt_s;
            assert!((warm.extra_fuel_g[k] - rate * dt).abs() < 1e-12, "step {k}");
        }
    }
    // Its heat warms the engine: f_b·ṁ·H_l over the heating, less the little UA loses.
    let lhv = problem.vehicle.engine.as_ref().unwrap().fuel.lhv_j_per_g;
    let rise = warm.temperature_c[heating_s] - 25.0;
    let by_hand = thermal.waste_heat_to_engine * rate * lhv * heating_s as f64
        / thermal.heat_capacity_j_per_k;
    assert!(
        rise > 0.97 * by_hand && rise <= by_hand,
        "{rise} vs {by_hand}"
    );
    assert!(agreed.plans <= WARM_UP_PLANS);
}

#[test]
fn a_stop_set_before_the_start_runs_no_test() {
    let stop = AtomicBool::new(true);
    let result = validate_until(&[], &["ecms"], &stop);
    assert!(
        matches!(result, Err(ValidationError::Stopped)),
        "{result:?}"
    );
    // An unknown preset is still refused first.
    let result = validate_until(&["suv".to_string()], &["ecms"], &stop);
    assert!(matches!(result, Err(ValidationError::NotValidated(_))));
}
