//! Strategy comparison through the library: p2 on the 10-15 mode, every
//! strategy preset planned on one problem and measured by the same plant
//! replay, with its gap to the DP optimum. `cargo run --example compare`.

use hevopt::cycle::DriveCycle;
use hevopt::strategy::{self, Problem, ProblemOptions, Silent, preset};
use hevopt::vehicle::Vehicle;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let problem = Problem::new(
        Vehicle::preset("p2")?,
        DriveCycle::builtin("jn1015")?,
        ProblemOptions::default(),
    )?;
    let mut runs = Vec::new();
    for name in preset::PRESET_NAMES {
        let chosen = preset::load(name)?;
        match strategy::run(&problem, chosen.as_ref(), &mut Silent) {
            Ok(run) => runs.push((chosen.is_optimum(), run)),
            Err(e) => println!("{name}: did not run: {e}"),
        }
    }
    let optimum = runs
        .iter()
        .find(|(is_dp, _)| *is_dp)
        .map(|(_, r)| r.replay.totals.corrected_fuel_g)
        .ok_or("DP did not run")?;
    println!("strategy   corrected fuel [g]   ΔSOC      gap to DP [%]   charge-sustaining");
    for (_, run) in &runs {
        let t = &run.replay.totals;
        let sustaining = strategy::check_charge_sustaining(run, problem.soc_tolerance).is_ok();
        println!(
            "{:<10} {:>18.2}   {:+.4}   {:>13.2}   {}",
            run.strategy,
            t.corrected_fuel_g,
            t.delta_soc,
            (t.corrected_fuel_g - optimum) / optimum * 100.0,
            if sustaining { "yes" } else { "no" }
        );
    }
    Ok(())
}
