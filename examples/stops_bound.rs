//! What charge sustenance at every stop costs: the least fuel of a controller
//! that is within a SOC tolerance of its target at *every* stop — one that
//! does not know which stop ends the drive must be, to be sure of the last —
//! against DP's optimum over the whole cycle. The cycle is cut at its stops
//! into micro-trips (each from the end of a standstill to the end of the next
//! one); with the SOC pinned at the stops, the best plan is DP on each trip
//! from the target back to it within the tolerance, and their corrected fuels
//! add up. `cargo run --release --example stops_bound -- [TOLERANCE]`
//! (default 0.003).

use hevopt::cycle::{BUILTIN_NAMES, DriveCycle};
use hevopt::strategy::{self, Problem, ProblemOptions, Silent, Strategy, preset};
use hevopt::vehicle::Vehicle;

type Error = Box<dyn std::error::Error>;

/// The micro-trips of a cycle, each with its own time from zero.
fn micro_trips(cycle: &DriveCycle) -> Result<Vec<DriveCycle>, Error> {
    let (t, v) = (cycle.time_s(), cycle.speed_mps());
    let last = t.len() - 1;
    let mut cuts = vec![0];
    for i in 1..last {
        // The last sample of a standstill that motion follows.
        if v[i] == 0.0 && v[i + 1] > 0.0 && i > cuts[cuts.len() - 1] + 1 {
            cuts.push(i);
        }
    }
    cuts.push(last);
    let mut trips = Vec::new();
    for w in cuts.windows(2).filter(|w| w[1] > w[0] + 1) {
        let time = t[w[0]..=w[1]].iter().map(|x| x - t[w[0]]).collect();
        let speed = v[w[0]..=w[1]].to_vec();
        trips.push(DriveCycle::new("trip", time, speed, Vec::new(), None)?);
    }
    Ok(trips)
}

/// DP's SOC-corrected fuel \[g\] on `cycle` from the middle of the window back
/// to it within `tolerance`.
fn dp_fuel(
    vehicle: &Vehicle,
    cycle: DriveCycle,
    tolerance: f64,
    dp: &dyn Strategy,
) -> Result<f64, Error> {
    let options = ProblemOptions {
        soc_tolerance: tolerance,
        ..ProblemOptions::default()
    };
    let problem = Problem::new(vehicle.clone(), cycle, options)?;
    Ok(strategy::run(&problem, dp, &mut Silent)?
        .replay
        .totals
        .corrected_fuel_g)
}

fn main() -> Result<(), Error> {
    let tolerance: f64 = match std::env::args().nth(1) {
        Some(x) => x.parse()?,
        None => 0.003,
    };
    let dp = preset::load("dp")?;
    println!(
        "| vehicle | cycle | trips | DP [g] | within {tolerance} at every stop [g] | above DP [%] |"
    );
    println!("|---|---|---:|---:|---:|---:|");
    for name in ["p2", "series", "prius"] {
        let vehicle = Vehicle::preset(name)?;
        for cycle_name in BUILTIN_NAMES {
            let cycle = DriveCycle::builtin(cycle_name)?;
            // A cycle the vehicle cannot follow has no optimum to compare with.
            let Ok(whole) = dp_fuel(&vehicle, cycle.clone(), 0.001, dp.as_ref()) else {
                continue;
            };
            let trips = micro_trips(&cycle)?;
            let mut pinned = 0.0;
            for trip in &trips {
                pinned += dp_fuel(&vehicle, trip.clone(), tolerance, dp.as_ref())?;
            }
            println!(
                "| {name} | {cycle_name} | {} | {whole:.1} | {pinned:.1} | {:+.2} |",
                trips.len(),
                (pinned / whole - 1.0) * 100.0
            );
        }
    }
    Ok(())
}
