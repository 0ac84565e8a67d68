//! The built-in cycles against their published figures.

use hevopt::cycle::{BUILTIN_NAMES, DriveCycle, Source};

/// (name, duration s, distance m, max speed km/h) as published; sources in cycles/README.md.
const PUBLISHED: [(&str, f64, f64, f64); 6] = [
    ("udds", 1369.0, 11_990.0, 91.2),
    ("hwfet", 765.0, 16_510.0, 96.4),
    ("us06", 600.0, 12_890.0, 129.2),
    ("nedc", 1180.0, 11_007.0, 120.0),
    ("wltc3a", 1800.0, 23_194.0, 131.3),
    ("wltc3b", 1800.0, 23_266.0, 131.3),
];

#[test]
fn standard_cycles_match_published_duration_distance_and_top_speed() {
    for (name, duration, distance, vmax_kmh) in PUBLISHED {
        let s = DriveCycle::builtin(name).unwrap().stats();
        assert_eq!(s.duration_s, duration, "{name}");
        // Published distances are given to 3–5 digits; 0.1 % covers their rounding
        // (NEDC: 11.007 km published vs 11.013 km from the 1 Hz table, 0.06 %).
        let rel = (s.distance_m - distance).abs() / distance;
        assert!(rel < 1e-3, "{name}: {} m vs {distance} m", s.distance_m);
        assert!((s.max_speed_mps * 3.6 - vmax_kmh).abs() < 0.1, "{name}");
    }
}

#[test]
fn japanese_10_15_mode_duration_and_distance() {
    let c = DriveCycle::builtin("jn1015").unwrap();
    let s = c.stats();
    assert_eq!(s.duration_s, 660.0);
    assert_eq!(c.len(), 661);
    assert!((s.max_speed_mps * 3.6 - 70.0).abs() < 1e-9);
    // The segment tables (EPA's j1015col.txt, cycles/README.md) sum to
    // 3 × 2390 + 7825 = 14995 km/h·s = 4165.3 m exactly: the published
    // 4.16 km, and ETH's DPM's JN1015 of 4163.6 m within 0.05 %.
    assert!((s.distance_m - 14_995.0 / 3.6).abs() < 1e-9);
    assert!((s.distance_m - 4160.0).abs() / 4160.0 < 0.005);
    assert!((s.distance_m - 4163.6).abs() / 4163.6 < 0.0005);
}

#[test]
fn builtin_round_trips_through_csv() {
    for name in BUILTIN_NAMES {
        let c = DriveCycle::builtin(name).unwrap();
        let back =
            DriveCycle::from_csv_str(name, Source::Text(name.into()), &c.to_csv_string()).unwrap();
        assert_eq!(back, c, "{name}");
    }
}

#[test]
fn resampling_a_one_hertz_cycle_at_one_hertz_is_the_identity() {
    let c = DriveCycle::builtin("udds").unwrap();
    assert_eq!(c.resample(1.0).unwrap(), c);
    // Halving the step of a piecewise-linear trace keeps its distance exactly.
    let half = c.resample(0.5).unwrap();
    assert_eq!(half.len(), 2 * c.len() - 1);
    assert!((half.stats().distance_m - c.stats().distance_m).abs() < 1e-6);
}
