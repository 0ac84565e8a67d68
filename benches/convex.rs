//! The convex strategy for given modes (DP's engine on/off and gear sequence,
//! computed once outside the timing): per-step fits, the SOCP solve
//! (clarabel), the tracking back to controls and the plant checks, for p2
//! and series on WLTC class 3b (1800 steps). Compare with `benches/dp.rs`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use hevopt::cycle::DriveCycle;
use hevopt::strategy::convex::{Convex, ConvexParams, ModeSource};
use hevopt::strategy::{self, Problem, ProblemOptions, Silent};
use hevopt::vehicle::Vehicle;

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("convex");
    group.sample_size(10);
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
        let problem = Problem::new(
            Vehicle::preset(vehicle).unwrap(),
            DriveCycle::builtin("wltc3b").unwrap(),
            ProblemOptions::default(),
        )
        .unwrap();
        let dp = strategy::preset::load("dp").unwrap();
        let modes = dp.plan(&problem, &mut Silent).unwrap().controls;
        let facts = convex
            .plan_with_modes(&problem, &modes, "dp")
            .unwrap()
            .convex
            .unwrap();
        println!(
            "{vehicle} wltc3b: clarabel {} in {} iterations, {:.3} s (its own timer); {} fitted steps",
            facts.solver_status, facts.solver_iterations, facts.solve_time_s, facts.fitted_steps
        );
        group.bench_function(format!("{vehicle} wltc3b, DP modes"), |b| {
            b.iter(|| {
                convex
                    .plan_with_modes(black_box(&problem), &modes, "dp")
                    .unwrap()
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
