//! One battery for every strategy: the component's zero-RC step
//! (`Problem::next_soc`, which ECMS, PMP, OOL and the rules take), DP's step
//! (`DpInput::step`, the kernel's arithmetic, proven equal to it in the DP's
//! own tests) and the `.npz` a problem is exported to give the same next SOC
//! and the same feasibility, on a pack whose η_d < 1 and whose
//! terminal-voltage window binds.

mod common;

use hevopt::cycle::DriveCycle;
use hevopt::source::Source;
use hevopt::strategy::dp::DpInput;
use hevopt::strategy::{self, Problem, ProblemOptions, Silent};
use hevopt::vehicle::{Vehicle, preset_toml};

/// The p2 with η_d = 0.98 and a cell window of 3.62–4.03 V (the preset's is
/// 3.0–4.2 V): its V_oc is 3.67–4.00 V over the SOC window, so hard
/// discharges at low SOC and hard charges at high SOC hit the window.
fn windowed_p2() -> Vehicle {
    let text = preset_toml("p2")
        .unwrap()
        .replace(
            "cell_voltage_min_v = 3.0",
            "cell_voltage_min_v = 3.62\ncoulombic_efficiency_discharge = 0.98",
        )
        .replace("cell_voltage_max_v = 4.2", "cell_voltage_max_v = 4.03");
    Vehicle::from_toml_str(Source::Text("p2 windowed".into()), &text, None).unwrap()
}

fn problem() -> Problem {
    let cycle = DriveCycle::load("udds").unwrap();
    Problem::new(windowed_p2(), cycle, ProblemOptions::default()).unwrap()
}

/// The SOC window with DP's slack.
fn in_window(input: &DpInput, x: f64) -> bool {
    x >= input.soc_min - 1e-12 && x <= input.soc_max + 1e-12
}

#[test]
fn the_strategies_dp_and_the_npz_step_the_battery_alike() {
    let problem = problem();
    let input = DpInput::from_problem(&problem).unwrap();
    assert_eq!(input.coulombic_efficiency_discharge, 0.98);
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("p2_windowed.npz");
    hevopt::strategy::npz::write(&input, &file).unwrap();
    let from_file = hevopt::strategy::npz::read(&file).unwrap();
    // Debug text compares NaN entries (infeasible controls) too.
    assert!(
        format!("{from_file:?}") == format!("{input:?}"),
        "the .npz carries the whole problem, battery included"
    );

    let pack = &problem.vehicle.battery.as_ref().unwrap().pack;
    let (lo, hi) = (input.soc_min, input.soc_max);
    let socs: Vec<f64> = (0..=60)
        .map(|i| lo + (hi - lo) * f64::from(i) / 60.0)
        .collect();
    let (mut compared, mut refused_by_voltage, mut largest_difference) = (0, 0, 0.0f64);
    for k in 0..input.n_steps() {
        for u in 0..input.n_controls {
            let Some((_, p)) = problem.table.get(k, u) else {
                continue;
            };
            for &x in &socs {
                let component = problem.next_soc(k, x, p);
                let dp = from_file.step(k, x, p).filter(|&x1| in_window(&input, x1));
                match (component, dp) {
                    (Some(a), Some(b)) => {
                        largest_difference = largest_difference.max((a - b).abs())
                    }
                    (None, None) => {}
                    _ => panic!(
                        "step {k}, control {u}, SOC {x}, {p} W: component {component:?}, DP {dp:?}"
                    ),
                }
                if let Err(hevopt::components::battery::BatteryLimit::Voltage { .. }) =
                    pack.step_rint(x, p, input.dt_s[k])
                {
                    refused_by_voltage += 1;
                }
                compared += 1;
            }
        }
    }
    assert!(
        largest_difference <= 1e-13,
        "next SOCs differ by up to {largest_difference:e}"
    );
    assert!(
        refused_by_voltage > 1000,
        "the window binds on {refused_by_voltage} of {compared} steps"
    );
}

/// On that pack DP stays the optimum: at or below ECMS, PMP and the convex
/// program (within DP's grid error, as on the presets).
#[test]
fn dp_stays_the_optimum_when_the_voltage_window_binds() {
    let problem = problem();
    let run = |name: &str| {
        let s = strategy::preset::load(name).unwrap();
        strategy::run(&problem, s.as_ref(), &mut Silent).unwrap_or_else(|e| panic!("{name}: {e}"))
    };
    let dp = run("dp");
    assert!(strategy::check_charge_sustaining(&dp, 0.001).is_ok());
    for name in ["ecms", "pmp", "convex"] {
        let other = run(name);
        let (a, b) = (
            dp.replay.totals.corrected_fuel_g,
            other.replay.totals.corrected_fuel_g,
        );
        assert!(a <= b * 1.0005, "DP {a:.2} g above {name} {b:.2} g");
    }
}
