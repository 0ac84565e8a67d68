//! The convex strategy against DP: with DP's engine on/off and gear
//! sequence, the SOCP's plan burns within 1 % of DP's fuel, ends
//! charge-sustaining on the plant, and its battery cone is tight.

mod common;

use common::{hevopt, json_of, problem};
use hevopt::strategy::convex::{Convex, ConvexParams, ModeSource};
use hevopt::strategy::dp::{Dp, DpParams};
use hevopt::strategy::{self, Silent, check_charge_sustaining};

const CYCLES: [&str; 7] = [
    "udds", "hwfet", "us06", "nedc", "wltc3a", "wltc3b", "jn1015",
];

#[test]
fn convex_is_within_one_percent_of_dp_on_p2_and_series() {
    let dp = Dp {
        name: "dp".into(),
        params: DpParams::new(1001),
    };
    let convex = Convex {
        name: "convex".into(),
        params: ConvexParams {
            modes: ModeSource::Dp,
            dp_soc_points: Some(1001),
            dp: None,
            ool: None,
            max_iterations: 200,
            max_memory_bytes: None,
        },
    };
    for vehicle in ["p2", "series"] {
        for cycle in CYCLES {
            let p = problem(vehicle, cycle).unwrap();
            let best = strategy::run(&p, &dp, &mut Silent).unwrap();
            let plan = convex
                .plan_with_modes(&p, &best.plan.controls, "dp")
                .unwrap_or_else(|e| panic!("{vehicle}/{cycle}: {e}"));
            let facts = plan.convex.clone().unwrap();
            let replay = hevopt::sim::replay(
                &p.vehicle,
                p.powertrain.as_ref(),
                &p.demands,
                &plan.controls,
                p.soc_initial,
            )
            .unwrap();
            let run = strategy::RunResult {
                vehicle: vehicle.into(),
                cycle: cycle.into(),
                strategy: "convex".into(),
                replay,
                plan,
                runtime_s: 0.0,
                soc_target: p.soc_target,
            };
            assert!(
                check_charge_sustaining(&run, 0.001).is_ok(),
                "{vehicle}/{cycle}: {:?}",
                check_charge_sustaining(&run, 0.001)
            );
            let (c, d) = (
                run.replay.totals.corrected_fuel_g,
                best.replay.totals.corrected_fuel_g,
            );
            assert!(
                ((c - d) / d).abs() <= 0.01,
                "{vehicle}/{cycle}: convex {c:.2} g, DP {d:.2} g"
            );
            assert_eq!(facts.solver_status, "Solved");
            // Aimed by the plant's offset on the mode plan, the first solve
            // lands in the window (measured: all 20 benchmark pairs). A
            // second solve would still be correct, but it means the aim has
            // lost its accuracy: look at why before relaxing this.
            assert_eq!(facts.solves, 1, "{vehicle}/{cycle}");
            assert!(
                facts.relaxation_tight,
                "{vehicle}/{cycle}: cone slack {} W at step {}",
                facts.cone_slack_max_w, facts.cone_slack_step
            );
            assert!(facts.fitted_steps > 0, "{vehicle}/{cycle}");
            // Measured: at most 0.17 g/s (p2 US06, at full load), 0.05 g/s on
            // the other cycles. (The smallest R² is not bounded: a step whose
            // samples barely vary has a small R² at a tiny error.)
            assert!(
                facts.fit_max_error_g_per_s < 0.25,
                "{vehicle}/{cycle}: fit error {} g/s",
                facts.fit_max_error_g_per_s
            );
            // The optimum on the fitted models is close to the plant's fuel.
            assert!(
                ((facts.objective_fuel_g - run.replay.totals.fuel_g) / d).abs() < 0.01,
                "{vehicle}/{cycle}: fitted optimum {} g, plant {} g",
                facts.objective_fuel_g,
                run.replay.totals.fuel_g
            );
        }
    }
}

#[test]
fn convex_runs_from_the_cli_with_its_facts_in_the_json() {
    let doc = json_of([
        "run",
        "--vehicle",
        "p2",
        "--cycle",
        "jn1015",
        "--strategy",
        "convex",
        "--json",
    ]);
    assert_eq!(doc["strategy"], "convex");
    assert_eq!(doc["charge_sustaining"], true);
    let c = &doc["convex"];
    for key in [
        "solver_status",
        "solver_iterations",
        "solve_time_s",
        "objective_fuel_g",
        "fit_r2_min",
        "fit_max_error_g_per_s",
        "engine_fit_r2_min",
        "engine_fit_max_error_g_per_s",
        "cone_slack_max_w",
        "relaxation_tight",
    ] {
        assert!(!c[key].is_null(), "{key} missing: {c}");
    }
}

/// With the OOL rule's modes the program still solves and ends
/// charge-sustaining, at no less fuel than DP (whose modes are optimal).
#[test]
fn convex_with_the_ool_rules_modes() {
    let p = problem("p2", "udds").unwrap();
    let convex = Convex {
        name: "convex_ool".into(),
        params: ConvexParams {
            modes: ModeSource::Ool,
            dp_soc_points: Some(1001),
            dp: None,
            ool: None,
            max_iterations: 200,
            max_memory_bytes: None,
        },
    };
    let run = strategy::run(&p, &convex, &mut Silent).unwrap();
    assert!(check_charge_sustaining(&run, 0.001).is_ok());
    let facts = run.plan.convex.as_ref().unwrap();
    assert_eq!(facts.mode_plan_strategy, "ool");
    assert!(facts.relaxation_tight);
    let dp = strategy::run(
        &p,
        strategy::preset::load("dp").unwrap().as_ref(),
        &mut Silent,
    )
    .unwrap();
    assert!(run.replay.totals.corrected_fuel_g >= dp.replay.totals.corrected_fuel_g);
}

/// Battery sizing: σ* is optimal against pinned sizes around it (the convex
/// program's own total at 0.8σ* and 1.25σ* is no lower), and a dearer battery
/// gives a smaller one.
#[test]
fn battery_sizing_is_optimal_and_follows_the_battery_price() {
    use hevopt::strategy::convex::SizingCosts;
    let p = problem("p2", "jn1015").unwrap();
    let modes = strategy::preset::load("dp")
        .unwrap()
        .plan(&p, &mut Silent)
        .unwrap()
        .controls;
    let convex = Convex {
        name: "convex".into(),
        params: hevopt::strategy::preset::convex_params(),
    };
    let costs = |eur_per_kwh: f64, range: (f64, f64)| SizingCosts {
        battery_eur_per_kwh: eur_per_kwh,
        fuel_eur_per_l: 1.8,
        distance_km: 150_000.0,
        scale_range: range,
    };
    let best = convex.size(&p, &modes, costs(300.0, (0.25, 8.0))).unwrap();
    assert_eq!(best.solver_status, "Solved");
    assert!(best.relaxation_tight);
    assert!(best.scale > 0.25 && best.scale < 8.0, "σ* = {}", best.scale);
    assert!(
        (best.total_cost_eur - best.fuel_cost_eur - best.battery_cost_eur).abs()
            < 1e-6 * best.total_cost_eur
    );
    for factor in [0.8, 1.25] {
        let s = best.scale * factor;
        let pinned = convex.size(&p, &modes, costs(300.0, (s, s))).unwrap();
        assert!((pinned.scale - s).abs() < 1e-6);
        assert!(
            pinned.total_cost_eur >= best.total_cost_eur - 1e-6 * best.total_cost_eur,
            "σ = {s}: {} EUR < {} EUR at σ* = {}",
            pinned.total_cost_eur,
            best.total_cost_eur,
            best.scale
        );
        // A larger pack burns less fuel.
        assert_eq!(pinned.fuel_g > best.fuel_g, factor < 1.0);
    }
    let dear = convex.size(&p, &modes, costs(1000.0, (0.25, 8.0))).unwrap();
    assert!(dear.scale < best.scale, "{} vs {}", dear.scale, best.scale);
}

#[test]
fn size_runs_from_the_cli_and_rejects_bad_costs() {
    let doc = json_of([
        "size",
        "--vehicle",
        "p2",
        "--cycle",
        "jn1015",
        "--battery-cost",
        "300",
        "--json",
    ]);
    assert!(doc["sizing"]["capacity_kwh"].as_f64().unwrap() > 0.0);
    assert_eq!(doc["sizing"]["costs"]["fuel_eur_per_l"], 1.8);
    hevopt()
        .args([
            "size",
            "--vehicle",
            "p2",
            "--cycle",
            "jn1015",
            "--battery-cost=-5",
        ])
        .assert()
        .code(2)
        .stderr(predicates::str::contains(
            "battery_cost must be positive, found -5",
        ));
}
