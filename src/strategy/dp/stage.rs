//! One step's cost-to-go J_k on its grid, with the boundary-line method's
//! virtual nodes, and its interpolation.

/// The cost-to-go of one step on the grid, exact at the feasible interval.
///
/// `nodes` holds J at the grid points inside the interval \[lo, hi\]; the
/// node just outside each end holds the *virtual* value that puts the exact
/// boundary point (lo, J(lo)) or (hi, J(hi)) on the line of its cell, so plain
/// linear interpolation of `nodes` over \[lo, hi\] is the boundary-line
/// interpolation; every other node is ∞ and queries outside \[lo, hi\] are
/// infeasible.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Stage {
    /// J at the grid nodes, virtual next to the ends, ∞ elsewhere.
    pub(super) nodes: Vec<f64>,
    /// Feasible interval (empty when lo > hi).
    pub(super) lo: f64,
    pub(super) hi: f64,
    /// SOC of node 0.
    pub(super) origin: f64,
    /// 1 / grid spacing.
    pub(super) inv_dx: f64,
}

impl Stage {
    /// The stage from J at the grid points (∞ where infeasible) and the
    /// exact interval with the costs at its ends.
    pub(super) fn new(
        grid: &[f64],
        values: Vec<f64>,
        lo: f64,
        hi: f64,
        j_lo: f64,
        j_hi: f64,
    ) -> Self {
        let m = grid.len();
        let dx = grid[1] - grid[0];
        let mut nodes = values;
        let usable = lo <= hi && j_lo.is_finite() && j_hi.is_finite();
        if !usable {
            nodes.iter_mut().for_each(|v| *v = f64::INFINITY);
            return Self {
                nodes,
                lo: 1.0,
                hi: 0.0,
                origin: grid[0],
                inv_dx: 1.0 / dx,
            };
        }
        let first = grid.partition_point(|&g| g < lo);
        let last = grid.partition_point(|&g| g <= hi);
        for (i, v) in nodes.iter_mut().enumerate() {
            if i < first || i >= last {
                *v = f64::INFINITY;
            }
        }
        // The value at `node` of the line through (xa, ja) and (xb, jb).
        let extend = |node: usize, xa: f64, ja: f64, xb: f64, jb: f64| {
            if xb - xa <= 1e-9 * dx {
                ja.max(jb)
            } else {
                ja + (grid[node] - xa) / (xb - xa) * (jb - ja)
            }
        };
        if first < last {
            if first > 0 {
                nodes[first - 1] = extend(first - 1, lo, j_lo, grid[first], nodes[first]);
            }
            if last < m {
                nodes[last] = extend(last, grid[last - 1], nodes[last - 1], hi, j_hi);
            }
        } else {
            // The interval lies inside one cell: both nodes on the line through its ends.
            let i = first - 1;
            nodes[i] = extend(i, lo, j_lo, hi, j_hi);
            nodes[i + 1] = extend(i + 1, lo, j_lo, hi, j_hi);
        }
        Self {
            nodes,
            lo,
            hi,
            origin: grid[0],
            inv_dx: 1.0 / dx,
        }
    }
}

/// Round-off slack of the closed SOC windows and intervals.
pub(super) const EPS: f64 = crate::vehicle::SOC_WINDOW_SLACK;

/// A query this close to a node (in cell fractions) takes the node's value,
/// so transitions that land on grid points stay exact.
pub(super) const SNAP: f64 = 1e-9;

/// J_{k+1} at x: linear interpolation of the stage's nodes over its interval
/// (∞ outside). The stage kernel inlines the same arithmetic.
#[inline]
pub(super) fn lookup(stage: &Stage, x: f64) -> f64 {
    if !(x >= stage.lo - EPS && x <= stage.hi + EPS) {
        return f64::INFINITY;
    }
    interpolate(stage, x)
}

/// The interpolation of [`lookup`], for x within the interval's slack.
#[inline(always)]
fn interpolate(stage: &Stage, x: f64) -> f64 {
    // Plain comparisons and an i32 conversion: x is finite here, and the
    // NaN-aware max/min and the saturating f64 → usize cast cost more than
    // the arithmetic in the stage kernel (perf).
    let m = stage.nodes.len();
    let xc = if x < stage.lo {
        stage.lo
    } else if x > stage.hi {
        stage.hi
    } else {
        x
    };
    let pos = (xc - stage.origin) * stage.inv_dx;
    let pos = if pos > 0.0 { pos } else { 0.0 };
    let n0 = (pos as i32 as usize).min(m - 2);
    let w = pos - n0 as f64;
    let (ja, jb) = (stage.nodes[n0], stage.nodes[n0 + 1]);
    if w <= SNAP {
        ja
    } else if w >= 1.0 - SNAP {
        jb
    } else {
        ja + w * (jb - ja)
    }
}
