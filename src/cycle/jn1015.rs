//! The Japanese 10·15 mode (`jn1015`), built from its segment table.
//!
//! The 10·15 test idles for 24 s, drives the urban 10-mode three times, then
//! the suburban 15-mode once: 660 s, the last 660 s of EPA's 1 Hz schedule
//! `j1015col.txt` (whose first 231 s are the preparatory 15-mode). Each mode is
//! a list of idling, constant-acceleration and cruising segments with integer
//! durations, so the cycle is piecewise linear with its breakpoints on the
//! 1 Hz grid, and the samples built here are exact; EPA's file lists the same
//! samples rounded to 0.1 km/h (`cycles/README.md`, checked in the tests below).

use super::{DriveCycle, Source};

/// One segment: speed at its end \[km/h\] and duration \[s\]; the speed moves
/// linearly from the previous segment's end speed.
type Segment = (f64, u32);

/// Idling after the preparatory 15-mode, before the first 10-mode \[s\].
const LEADING_IDLE_S: u32 = 24;

/// The 10-mode (urban): 135 s, 663.9 m. Its last stop decelerates at two
/// rates, 2 km/h/s to 20 km/h and 20/7 km/h/s from there.
const TEN_MODE: [Segment; 12] = [
    (0.0, 20),  // idle
    (20.0, 7),  // accelerate 0 → 20
    (20.0, 15), // cruise 20
    (0.0, 7),   // decelerate 20 → 0
    (0.0, 16),  // idle
    (40.0, 14), // accelerate 0 → 40
    (40.0, 15), // cruise 40
    (20.0, 10), // decelerate 40 → 20
    (20.0, 2),  // cruise 20
    (40.0, 12), // accelerate 20 → 40
    (20.0, 10), // decelerate 40 → 20
    (0.0, 7),   // decelerate 20 → 0
];

/// The 15-mode (suburban): 231 s, 2173.6 m. Its last stop decelerates at
/// 2 km/h/s to 30 km/h and 3 km/h/s from there.
const FIFTEEN_MODE: [Segment; 16] = [
    (0.0, 65),  // idle
    (50.0, 18), // accelerate 0 → 50
    (50.0, 12), // cruise 50
    (40.0, 4),  // decelerate 50 → 40
    (40.0, 4),  // cruise 40
    (60.0, 16), // accelerate 40 → 60
    (60.0, 10), // cruise 60
    (70.0, 11), // accelerate 60 → 70
    (70.0, 10), // cruise 70
    (50.0, 10), // decelerate 70 → 50
    (50.0, 4),  // cruise 50
    (70.0, 22), // accelerate 50 → 70
    (70.0, 5),  // cruise 70
    (30.0, 20), // decelerate 70 → 30
    (0.0, 10),  // decelerate 30 → 0
    (0.0, 10),  // idle
];

/// Appends 1 Hz samples of `segments`, starting from the last sample (at rest).
fn append(speeds_kmh: &mut Vec<f64>, segments: &[Segment]) {
    for &(v_end, duration) in segments {
        let v_start = *speeds_kmh.last().unwrap_or(&0.0);
        for i in 1..=duration {
            let w = f64::from(i) / f64::from(duration);
            speeds_kmh.push(v_start + w * (v_end - v_start));
        }
    }
}

/// The 10·15 mode in km/h at 1 Hz: 661 samples, 0 … 660 s.
fn speeds_kmh() -> Vec<f64> {
    let mut speeds_kmh = vec![0.0];
    append(&mut speeds_kmh, &[(0.0, LEADING_IDLE_S)]);
    for _ in 0..3 {
        append(&mut speeds_kmh, &TEN_MODE);
    }
    append(&mut speeds_kmh, &FIFTEEN_MODE);
    speeds_kmh
}

/// The 10·15 mode at 1 Hz: 661 samples, 0 … 660 s.
pub(super) fn build() -> DriveCycle {
    let speeds_kmh = speeds_kmh();
    let time_s = (0..speeds_kmh.len()).map(|i| i as f64).collect();
    let speed_mps = speeds_kmh.iter().map(|v| v / 3.6).collect();
    DriveCycle {
        name: "jn1015".to_string(),
        time_s,
        speed_mps,
        grade: vec![0.0; speeds_kmh.len()],
        gear: None,
    }
    .checked()
}

impl DriveCycle {
    /// Built-in cycles are constructed, not parsed: keep them honest in debug builds.
    fn checked(self) -> Self {
        debug_assert!(
            Self::new(
                self.name.clone(),
                self.time_s.clone(),
                self.speed_mps.clone(),
                self.grade.clone(),
                None
            )
            .is_ok(),
            "{}",
            Source::Builtin(self.name.clone())
        );
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distance of one mode by hand: Σ (v_start + v_end)/2 · duration.
    fn table_distance_m(segments: &[Segment]) -> f64 {
        let mut v_prev = 0.0;
        let mut d = 0.0;
        for &(v, t) in segments {
            d += 0.5 * (v_prev + v) / 3.6 * f64::from(t);
            v_prev = v;
        }
        d
    }

    #[test]
    fn mode_tables_by_hand() {
        // 10-mode, Σ (v_start + v_end)/2 · t in km/h·s, by hand:
        // 70 + 300 + 70 + 280 + 600 + 300 + 40 + 360 + 300 + 70 = 2390
        // → 663.89 m over 135 s.
        assert!((table_distance_m(&TEN_MODE) - 2390.0 / 3.6).abs() < 1e-9);
        assert_eq!(TEN_MODE.iter().map(|s| s.1).sum::<u32>(), 135);
        // 15-mode: 450 + 600 + 180 + 160 + 800 + 600 + 715 + 700 + 600 + 200
        // + 1320 + 350 + 1000 + 150 = 7825 km/h·s → 2173.61 m over 231 s.
        assert!((table_distance_m(&FIFTEEN_MODE) - 7825.0 / 3.6).abs() < 1e-9);
        assert_eq!(FIFTEEN_MODE.iter().map(|s| s.1).sum::<u32>(), 231);
    }

    #[test]
    fn samples_reproduce_the_tables_exactly() {
        let c = build();
        let expected = 3.0 * table_distance_m(&TEN_MODE) + table_distance_m(&FIFTEEN_MODE);
        assert!((c.stats().distance_m - expected).abs() < 1e-9);
        assert!((c.stats().max_speed_mps - 70.0 / 3.6).abs() < 1e-12);
    }

    /// EPA's `j1015col.txt`: (time \[s\], speed \[km/h\]) rows after its two
    /// header lines; the time restarts at 1 at each mode and at the idling.
    fn epa_schedule_kmh() -> Vec<f64> {
        include_str!("../../cycles/j1015col.txt")
            .lines()
            .skip(2)
            .map(|line| {
                let (_, v) = line.split_once('\t').unwrap();
                v.trim().parse().unwrap()
            })
            .collect()
    }

    #[test]
    fn every_second_matches_epas_schedule_to_its_rounding() {
        let epa = epa_schedule_kmh();
        // 232 samples of the preparatory 15-mode (0 … 231 s), then the test.
        assert_eq!(epa.len(), 232 + 660);
        let test = &epa[epa.len() - 661..];
        let ours = speeds_kmh();
        assert_eq!(ours.len(), test.len());
        for (t, (a, b)) in ours.iter().zip(test).enumerate() {
            // EPA lists 0.1 km/h; 20/7 km/h/s gives 2.857… → 2.9.
            assert!((a - b).abs() <= 0.05 + 1e-9, "t = {t} s: {a} vs EPA {b}");
        }
        // The preparatory 15-mode is the test's own 15-mode.
        for (a, b) in epa[..232].iter().zip(&test[test.len() - 232..]) {
            assert_eq!(a, b);
        }
    }
}
