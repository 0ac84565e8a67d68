//! The SOC grids of the stages (the window's, and refined grids covering a
//! narrow feasible interval) and their battery values as columns.

use super::input::DpInput;
use super::moves::R_IDEAL_OHM;

/// Grid points per chunk of a stage: the grid split evenly over the threads
/// (a multiple of 8, the AVX-512 width), at most 512 points so that a chunk's
/// columns stay in L1 (the chunk sizes measured are in docs/benchmarks.md).
pub(super) fn kernel_chunk(m: usize, threads: usize) -> usize {
    m.div_ceil(threads.max(1)).next_multiple_of(8).clamp(8, 512)
}

/// The grid and its battery values as columns, for the stage kernel.
pub(super) struct GridColumns {
    pub(super) x: Vec<f64>,
    pub(super) v: Vec<f64>,
    pub(super) r_dis: Vec<f64>,
    pub(super) r_chg: Vec<f64>,
    /// 1/(2R) for discharge and charge (the [`battery_current`] factor).
    pub(super) h_dis: Vec<f64>,
    pub(super) h_chg: Vec<f64>,
    /// Every resistance is at least [`R_IDEAL_OHM`]: the current needs no
    /// P/V branch.
    pub(super) resistive: bool,
}

impl GridColumns {
    pub(super) fn new(grid: &[f64], battery: &[[f64; 3]]) -> Self {
        let column = |f: &dyn Fn(&[f64; 3]) -> f64| battery.iter().map(f).collect::<Vec<f64>>();
        let resistive = battery
            .iter()
            .all(|b| b[1] >= R_IDEAL_OHM && b[2] >= R_IDEAL_OHM);
        Self {
            x: grid.to_vec(),
            v: column(&|b| b[0]),
            r_dis: column(&|b| b[1]),
            r_chg: column(&|b| b[2]),
            h_dis: column(&|b| 0.5 / b[1]),
            h_chg: column(&|b| 0.5 / b[2]),
            resistive,
        }
    }
}

/// Finest refinement of a stage grid: cells of the window's spacing / 2^20.
const MAX_LEVEL: u32 = 20;

/// The grid of one stage: `m` nodes of the window's lattice refined by
/// 2^`level`, from lattice node `first` on. Level 0, first 0 is the uniform
/// grid over the SOC window. Near the end of the cycle the SOCs that can
/// still reach the final window shrink to a narrow interval; the stage's m
/// nodes are then spread over it (finer cells where the cost-to-go has the
/// steps and kinks the discrete controls and the hard final window make),
/// and every coarser lattice node stays a node, so transitions that land on
/// the window's grid points stay exact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct StageGrid {
    pub(super) soc_min: f64,
    span: f64,
    pub(super) m: usize,
    level: u32,
    pub(super) first: u64,
}

impl StageGrid {
    pub(super) fn new(input: &DpInput, m: usize, level: u32, first: u64) -> Self {
        Self {
            soc_min: input.soc_min,
            span: input.soc_max - input.soc_min,
            m,
            level,
            first,
        }
    }

    /// Lattice nodes over the window at this level.
    fn cells(&self) -> u64 {
        ((self.m - 1) as u64) << self.level
    }

    pub(super) fn points(&self) -> Vec<f64> {
        let cells = self.cells() as f64;
        (0..self.m as u64)
            .map(|i| self.soc_min + self.span * ((self.first + i) as f64 / cells))
            .collect()
    }

    pub(super) fn columns(&self, input: &DpInput) -> GridColumns {
        let x = self.points();
        let battery: Vec<[f64; 3]> = x.iter().map(|&x| input.battery_at(x)).collect();
        GridColumns::new(&x, &battery)
    }

    /// The finest grid whose nodes cover, with two cells to spare each side,
    /// an estimate of the SOCs at step k from which some control lands in
    /// `reach` (the next stage's feasible interval): each control's SOC change
    /// at the middle of `reach`. The estimate only sets the resolution; the
    /// stage's interval is then found exactly ([`boundaries`]).
    pub(super) fn covering(input: &DpInput, k: usize, m: usize, (a, b): (f64, f64)) -> Self {
        let window = Self::new(input, m, 0, 0);
        if a.is_nan() || b.is_nan() || a > b {
            return window;
        }
        let mid = 0.5 * (a + b);
        let battery = input.battery_at(mid);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for u in 0..input.n_controls {
            let Some((_, p)) = input.entry(k, u) else {
                continue;
            };
            let Some(x1) = input.step_with(k, mid, p, &battery) else {
                continue;
            };
            let drop = mid - x1;
            lo = lo.min(a + drop);
            hi = hi.max(b + drop);
        }
        let (lo, hi) = (lo.max(input.soc_min), hi.min(input.soc_max));
        if lo > hi {
            return window;
        }
        let dx0 = window.span / (m - 1) as f64;
        let mut level = 0;
        while level < MAX_LEVEL {
            let dx = dx0 / f64::from(1u32 << (level + 1));
            if (hi - lo) / dx + 4.0 > (m - 1) as f64 {
                break;
            }
            level += 1;
        }
        if level == 0 {
            return window;
        }
        let grid = Self::new(input, m, level, 0);
        let dx = dx0 / f64::from(1u32 << level);
        let below = ((lo - input.soc_min) / dx).floor() - 2.0;
        let last_first = grid.cells() - (m - 1) as u64;
        let first = (below.max(0.0) as u64).min(last_first);
        Self { first, ..grid }
    }
}
