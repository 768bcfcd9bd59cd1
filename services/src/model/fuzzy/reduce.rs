//! Type reduction of an interval type-2 output: points `x` (ascending) with weight
//! intervals `[lower, upper]`, reduced to the centroid interval `[c_l, c_r]`.
//!
//! KM, EKM and EIASC search the switch points by different routes and then evaluate
//! the same exact endpoint formula, so where they find the same switch points they
//! return bit-identical results.

use serde::{Deserialize, Serialize};

/// The reduced interval and the crisp (defuzzified) output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reduced {
    pub crisp: f64,
    pub c_l: f64,
    pub c_r: f64,
}

/// Type-reduction method of a fuzzy system.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TypeReducer {
    /// Centroid of the aggregated footprint, Karnik-Mendel iterations (the paper's).
    CentroidKm,
    /// Centroid, enhanced Karnik-Mendel (Wu & Mendel 2009).
    CentroidEkm,
    /// Centroid, enhanced iterative algorithm with stop condition (Wu & Nie 2011).
    CentroidEiasc,
    /// Centroid, Nie-Tan closed form: the centroid of the footprint's vertical midpoints.
    CentroidNieTan,
    /// Centroid, Wu-Mendel uncertainty bounds (closed-form approximation of KM).
    CentroidWuMendel,
    /// Centre-of-sets: KM over the rules' consequent centroids and firing intervals.
    CentreOfSets,
}

impl TypeReducer {
    pub const ALL: [TypeReducer; 6] = [
        TypeReducer::CentroidKm,
        TypeReducer::CentroidEkm,
        TypeReducer::CentroidEiasc,
        TypeReducer::CentroidNieTan,
        TypeReducer::CentroidWuMendel,
        TypeReducer::CentreOfSets,
    ];

    pub fn name(self) -> &'static str {
        match self {
            TypeReducer::CentroidKm => "centroid-km",
            TypeReducer::CentroidEkm => "centroid-ekm",
            TypeReducer::CentroidEiasc => "centroid-eiasc",
            TypeReducer::CentroidNieTan => "centroid-nie-tan",
            TypeReducer::CentroidWuMendel => "centroid-wu-mendel",
            TypeReducer::CentreOfSets => "centre-of-sets",
        }
    }
}

/// Number of points at or left of `y`: the switch index for both endpoints.
fn switch_index(x: &[f64], y: f64) -> usize {
    x.partition_point(|&xi| xi <= y)
}

fn total_is_zero(lower: &[f64], upper: &[f64]) -> bool {
    upper.iter().chain(lower).all(|&w| w <= 0.0)
}

/// The result when nothing fires: the middle of the universe.
fn no_firing(x: &[f64]) -> Reduced {
    let mid = 0.5 * (x[0] + x[x.len() - 1]);
    Reduced {
        crisp: mid,
        c_l: mid,
        c_r: mid,
    }
}

/// Weighted sums of `x` under two weight vectors at once: `[sum x w1, sum w1, sum x w2, sum w2]`,
/// accumulated in four fixed lanes. The order is the same on every call and at every
/// vector width (no fused multiply-add), so results are reproducible bit for bit.
#[multiversion::multiversion(targets("x86_64+avx2"))]
fn sums2(x: &[f64], w1: &[f64], w2: &[f64]) -> [f64; 4] {
    lane_sums(x, w1, w2)
}

/// [`sums2`], inlined into callers that dispatch once for several sums.
#[inline(always)]
fn lane_sums(x: &[f64], w1: &[f64], w2: &[f64]) -> [f64; 4] {
    let (w1, w2) = (&w1[..x.len()], &w2[..x.len()]);
    let mut acc = [[0.0f64; 4]; 4];
    let mut add = |k: usize, x: f64, w1: f64, w2: f64| {
        acc[0][k] += x * w1;
        acc[1][k] += w1;
        acc[2][k] += x * w2;
        acc[3][k] += w2;
    };
    let (xs, w1s, w2s) = (x.chunks_exact(4), w1.chunks_exact(4), w2.chunks_exact(4));
    let rest = (xs.remainder(), w1s.remainder(), w2s.remainder());
    for ((x, w1), w2) in xs.zip(w1s).zip(w2s) {
        for k in 0..4 {
            add(k, x[k], w1[k], w2[k]);
        }
    }
    for k in 0..rest.0.len() {
        add(k, rest.0[k], rest.1[k], rest.2[k]);
    }
    acc.map(|a| (a[0] + a[1]) + (a[2] + a[3]))
}

/// The exact endpoints at switch indices `l` and `r`: for `c_l` the first `l` points
/// take their upper weight, for `c_r` the first `r` points take their lower weight.
/// Every reducer that searches switch points ends here, so equal switch points give
/// bit-identical results.
pub fn endpoints_at(x: &[f64], lower: &[f64], upper: &[f64], l: usize, r: usize) -> (f64, f64) {
    let [num_l, den_l, num_r, den_r] = endpoint_sums(x, lower, upper, (l, r));
    (num_l / den_l, num_r / den_r)
}

/// Numerators and denominators of both endpoints at switch points `(l, r)`:
/// `[num_l, den_l, num_r, den_r]`.
#[multiversion::multiversion(targets("x86_64+avx2"))]
fn endpoint_sums(x: &[f64], lower: &[f64], upper: &[f64], (l, r): Switch) -> [f64; 4] {
    let (m1, m2) = (l.min(r), l.max(r));
    // Between the switch points both endpoints use the same weight.
    let middle = if l <= r { lower } else { upper };
    let head = lane_sums(&x[..m1], &upper[..m1], &lower[..m1]);
    let mid = lane_sums(&x[m1..m2], &middle[m1..m2], &middle[m1..m2]);
    let tail = lane_sums(&x[m2..], &lower[m2..], &upper[m2..]);
    [0, 1, 2, 3].map(|i| head[i] + mid[i] + tail[i])
}

/// Whether point `i` weighs differently either side of a switch point (equal weights,
/// such as zero ones, do not move an endpoint when a switch point crosses them).
fn movable(lower: &[f64], upper: &[f64], i: usize) -> bool {
    lower[i] != upper[i]
}

/// The switch point `k` moved left past the points that cannot move an endpoint: every
/// switch point in such a run gives the same endpoint, and this representative makes every
/// search end on the same sums.
fn canonical(lower: &[f64], upper: &[f64], mut k: usize) -> usize {
    while k > 0 && !movable(lower, upper, k - 1) {
        k -= 1;
    }
    k
}

/// The points a step of switch point `k` moves: the nearest movable one left of it and the
/// nearest at or right of it.
fn neighbours(lower: &[f64], upper: &[f64], k: usize) -> [Option<usize>; 2] {
    [
        (0..k).rev().find(|&i| movable(lower, upper, i)),
        (k..lower.len()).find(|&i| movable(lower, upper, i)),
    ]
}

/// The result at switch points `(l, r)`, polished where rounding may have stopped a search
/// beside the optimum; with the switch points it ends at. `known` may hold the
/// [`endpoint_sums`] at some switch points.
fn finish(
    x: &[f64],
    lower: &[f64],
    upper: &[f64],
    (l, r): Switch,
    known: Option<(Switch, [f64; 4])>,
) -> (Reduced, Switch) {
    let (mut l, mut r) = (canonical(lower, upper, l), canonical(lower, upper, r));
    let [num_l, den_l, num_r, den_r] = match known {
        Some((at, sums)) if at == (l, r) => sums,
        _ => endpoint_sums(x, lower, upper, (l, r)),
    };
    let (mut c_l, mut c_r) = (num_l / den_l, num_r / den_r);
    if near_switch(x, lower, upper, c_l, l) {
        (l, c_l) = polish(
            (l, c_l),
            |k| endpoints_at(x, lower, upper, k, r).0,
            |a, b| a < b,
            (lower, upper),
        );
    }
    if near_switch(x, lower, upper, c_r, r) {
        (r, c_r) = polish(
            (r, c_r),
            |k| endpoints_at(x, lower, upper, l, k).1,
            |a, b| a > b,
            (lower, upper),
        );
    }
    let reduced = Reduced {
        crisp: 0.5 * (c_l + c_r),
        c_l,
        c_r,
    };
    (reduced, (l, r))
}

/// Whether the endpoint at switch `k` is NaN or within rounding of a point a step of `k`
/// moves, where the searches' running sums cannot tell the optimum from its neighbour.
fn near_switch(x: &[f64], lower: &[f64], upper: &[f64], y: f64, k: usize) -> bool {
    let (first, last) = (x[0], x[x.len() - 1]);
    // Rounding scales with the points' magnitude too: a single point's universe has no width.
    let tol = 1e-12 * (last - first).max(first.abs()).max(last.abs());
    let near = |i: usize| (x[i] - y).abs() <= tol;
    y.is_nan() || neighbours(lower, upper, k).into_iter().flatten().any(near)
}

/// Steps the switch index to a neighbouring one while the exact endpoint improves.
fn polish(
    (mut k, mut y): (usize, f64),
    endpoint: impl Fn(usize) -> f64,
    better: impl Fn(f64, f64) -> bool,
    (lower, upper): (&[f64], &[f64]),
) -> (usize, f64) {
    for _ in 0..=lower.len() {
        let [left, right] = neighbours(lower, upper, k);
        let candidates = [
            left.map(|i| canonical(lower, upper, i)),
            right.map(|i| i + 1),
        ];
        let step = candidates
            .into_iter()
            .flatten()
            .map(|c| (c, endpoint(c)))
            .find(|&(_, v)| better(v, y) || (y.is_nan() && !v.is_nan()));
        match step {
            Some((c, v)) => (k, y) = (c, v),
            None => break,
        }
    }
    (k, y)
}

/// Switch indices `(l, r)`: for `c_l` the first `l` points take their upper weight, for `c_r`
/// the first `r` points take their lower weight.
pub type Switch = (usize, usize);

/// One endpoint's Karnik-Mendel iteration in progress: switch index `k` with sums `(a, b)`,
/// updated only over the points whose weight changes. Points left of the switch take their
/// `before` weight (the upper one for `c_l`, the lower one for `c_r`), the others `after`.
struct Search<'a> {
    x: &'a [f64],
    before: &'a [f64],
    after: &'a [f64],
    k: usize,
    a: f64,
    b: f64,
    /// The largest denominator the running sums held since they were last exact (they are at
    /// the start): their error is about one rounding of it.
    largest_b: f64,
}

impl<'a> Search<'a> {
    /// `None` if the denominator vanishes.
    fn new(
        x: &'a [f64],
        before: &'a [f64],
        after: &'a [f64],
        (k, a, b): (usize, f64, f64),
    ) -> Option<Self> {
        (b > 0.0).then_some(Search {
            x,
            before,
            after,
            k,
            a,
            b,
            largest_b: b,
        })
    }

    /// One iteration: the optimal switch index once it is there.
    #[inline(always)]
    fn step(&mut self) -> Option<usize> {
        let (x, before, after, n) = (self.x, self.before, self.after, self.x.len());
        let k = self.k;
        // A centroid lies inside the universe; rounding of the running sums may not.
        let y = (self.a / self.b).clamp(x[0], x[n - 1]);
        // The optimum: the endpoint lies between the points either side of its switch.
        if (k == 0 || x[k - 1] <= y) && (k == n || y <= x[k]) {
            return Some(k);
        }
        // Walk the switch to y, moving each point passed from `after` to `before` weights
        // (walking right) or back (walking left).
        let (mut next, mut a_next, mut b_next) = (k, self.a, self.b);
        while next < n && x[next] <= y {
            let delta = before[next] - after[next];
            (a_next, b_next) = (a_next + x[next] * delta, b_next + delta);
            next += 1;
        }
        while next > 0 && !(x[next - 1] <= y) {
            next -= 1;
            let delta = after[next] - before[next];
            (a_next, b_next) = (a_next + x[next] * delta, b_next + delta);
        }
        // Once the denominator is a thousandth of the largest one held, recompute exactly.
        self.largest_b = self.largest_b.max(b_next);
        if !(b_next > 1e-3 * self.largest_b) {
            let head = sums2(&x[..next], &before[..next], &before[..next]);
            let tail = sums2(&x[next..], &after[next..], &after[next..]);
            (a_next, b_next) = (head[0] + tail[0], head[1] + tail[1]);
            self.largest_b = b_next;
        }
        // Rounding can put a one-point centroid just left of its point; stay put then.
        if !(b_next > 0.0) {
            return Some(k);
        }
        (self.k, self.a, self.b) = (next, a_next, b_next);
        None
    }
}

/// Both Karnik-Mendel searches, `c_l`'s from `(l, a, b)` and `c_r`'s from `(r, a, b)`, a step
/// of each in turn so that the processor overlaps them; `None` if a denominator vanishes.
fn switch_searches(
    x: &[f64],
    lower: &[f64],
    upper: &[f64],
    left: (usize, f64, f64),
    right: (usize, f64, f64),
) -> Option<Switch> {
    let mut searches = [
        Search::new(x, upper, lower, left)?,
        Search::new(x, lower, upper, right)?,
    ];
    let mut found = [None, None];
    // Each search terminates in at most n steps; the bound guards against rounding cycles.
    for _ in 0..=x.len() {
        for (search, found) in searches.iter_mut().zip(&mut found) {
            if found.is_none() {
                *found = search.step();
            }
        }
        if let [Some(l), Some(r)] = found {
            return Some((l, r));
        }
    }
    let [l, r] = [0, 1].map(|i| found[i].unwrap_or(searches[i].k));
    Some((l, r))
}

/// The centroid by definition: every switch point tried, the extreme endpoints kept. O(n^2);
/// the reference the other reducers are measured against.
pub fn exhaustive(x: &[f64], lower: &[f64], upper: &[f64]) -> Reduced {
    if total_is_zero(lower, upper) {
        return no_firing(x);
    }
    let (mut c_l, mut c_r) = (f64::INFINITY, f64::NEG_INFINITY);
    for k in 0..=x.len() {
        let (l, r) = endpoints_at(x, lower, upper, k, k);
        if l.is_finite() {
            c_l = c_l.min(l);
        }
        if r.is_finite() {
            c_r = c_r.max(r);
        }
    }
    Reduced {
        crisp: 0.5 * (c_l + c_r),
        c_l,
        c_r,
    }
}

/// Karnik-Mendel, started from the switch points of the midpoint (Nie-Tan) centroid;
/// EIASC where rounding leaves that start on a zero denominator.
pub fn karnik_mendel(x: &[f64], lower: &[f64], upper: &[f64]) -> Reduced {
    karnik_mendel_from(x, lower, upper, None).0
}

/// Karnik-Mendel started from switch points `(l, r)`, such as those of a nearby earlier
/// footprint, or as [`karnik_mendel`] without them; also returns the switch points found
/// (`None` when nothing fires). The iterations reach the same switch points from any
/// start, so the result is the same bit for bit; a good start only saves iterations.
pub fn karnik_mendel_from(
    x: &[f64],
    lower: &[f64],
    upper: &[f64],
    start: Option<Switch>,
) -> (Reduced, Option<Switch>) {
    if total_is_zero(lower, upper) {
        return (no_firing(x), None);
    }

    let n = x.len();
    let start = start.map_or_else(
        || {
            let [num_l, sum_l, num_u, sum_u] = sums2(x, lower, upper);
            let k = switch_index(x, (num_l + num_u) / (sum_l + sum_u));
            (k, k)
        },
        |(l, r)| (l.min(n), r.min(n)),
    );
    // EIASC where rounding leaves the start on a zero denominator.
    let (reduced, switch) =
        searches_from(x, lower, upper, start).unwrap_or_else(|| eiasc_switch(x, lower, upper));
    (reduced, Some(switch))
}

/// Centre-of-sets from the consequents' centroids and the rules' firing intervals: `c_l`
/// over the left centroid ends `left = [x, lower, upper]`, `c_r` over the right ends
/// `right`; Karnik-Mendel from `start` as in [`karnik_mendel_from`], returning `(l, r)` of
/// the two searches.
pub fn centre_of_sets_from(
    [x_l, lower_l, upper_l]: [&[f64]; 3],
    [x_r, lower_r, upper_r]: [&[f64]; 3],
    start: Option<Switch>,
) -> (Reduced, Option<Switch>) {
    let (left, left_switch) = karnik_mendel_from(x_l, lower_l, upper_l, start);
    let (right, right_switch) = karnik_mendel_from(x_r, lower_r, upper_r, start);
    let reduced = Reduced {
        crisp: 0.5 * (left.c_l + right.c_r),
        c_l: left.c_l,
        c_r: right.c_r,
    };
    let switch = left_switch.zip(right_switch).map(|((l, _), (_, r))| (l, r));
    (reduced, switch)
}

/// Both Karnik-Mendel searches from `start`, finished; `None` where a start has a zero
/// denominator.
fn searches_from(
    x: &[f64],
    lower: &[f64],
    upper: &[f64],
    start: Switch,
) -> Option<(Reduced, Switch)> {
    let sums = endpoint_sums(x, lower, upper, start);
    let left = (start.0, sums[0], sums[1]);
    let right = (start.1, sums[2], sums[3]);
    let found = switch_searches(x, lower, upper, left, right)?;
    Some(finish(x, lower, upper, found, Some((start, sums))))
}

/// Enhanced Karnik-Mendel's switch points to start from on `n` points: n/2.4 and n/1.7.
pub fn enhanced_start(n: usize) -> Switch {
    let at = |divisor: f64| ((n as f64 / divisor).round() as usize).min(n);
    (at(2.4), at(1.7))
}

/// Enhanced Karnik-Mendel (Wu & Mendel 2009): the same iteration started at n/2.4 and
/// n/1.7; falls back to KM where that start has a zero denominator.
pub fn enhanced_karnik_mendel(x: &[f64], lower: &[f64], upper: &[f64]) -> Reduced {
    if total_is_zero(lower, upper) {
        return no_firing(x);
    }
    match searches_from(x, lower, upper, enhanced_start(x.len())) {
        Some((reduced, _)) => reduced,
        None => karnik_mendel(x, lower, upper),
    }
}

/// EIASC: grow the switch point from the left end for c_l and from the right end for c_r.
pub fn eiasc(x: &[f64], lower: &[f64], upper: &[f64]) -> Reduced {
    if total_is_zero(lower, upper) {
        return no_firing(x);
    }
    eiasc_switch(x, lower, upper).0
}

/// EIASC on weights that are not all zero, with the switch points it ends at.
fn eiasc_switch(x: &[f64], lower: &[f64], upper: &[f64]) -> (Reduced, Switch) {
    let n = x.len();
    let [a, b, ..] = sums2(x, lower, lower);
    let delta = |i: usize| upper[i] - lower[i];
    let l = eiasc_scan(n, (a, b), |s| (x[s], delta(s)), |y, next| y <= next);
    let from_right = |s: usize| (x[n - 1 - s], delta(n - 1 - s));
    let r = n - eiasc_scan(n, (a, b), from_right, |y, next| y >= next);
    finish(x, lower, upper, (l, r), None)
}

/// One EIASC scan from the sums `(a, b)` of the lower weights: step `s` moves point
/// `point(s) = (x, upper - lower)` to its upper weight, and the scan stops after the first
/// step whose running centroid `stops` before the next point. Returns the steps taken.
/// Four steps are summed at a time (their partial sums first, so the running sums are one
/// addition apart per four points); the association differs from a step-by-step scan only in
/// rounding, and [`finish`] settles any switch point rounding leaves in doubt.
#[inline(always)]
fn eiasc_scan(
    n: usize,
    (mut a, mut b): (f64, f64),
    point: impl Fn(usize) -> (f64, f64),
    stops: impl Fn(f64, f64) -> bool,
) -> usize {
    let mut s = 0;
    // A zero denominator gives NaN, which never stops the scan.
    while s + 4 < n {
        let p = [0, 1, 2, 3, 4].map(|i| point(s + i));
        let moment = [0, 1, 2, 3].map(|i| p[i].0 * p[i].1);
        let partial = |v: [f64; 4]| {
            [
                v[0],
                v[0] + v[1],
                (v[0] + v[1]) + v[2],
                ((v[0] + v[1]) + v[2]) + v[3],
            ]
        };
        let (da, db) = (partial(moment), partial([0, 1, 2, 3].map(|i| p[i].1)));
        let stopped = [0, 1, 2, 3].map(|i| stops((a + da[i]) / (b + db[i]), p[i + 1].0));
        if let Some(i) = stopped.iter().position(|&stop| stop) {
            return s + i + 1;
        }
        (a, b, s) = (a + da[3], b + db[3], s + 4);
    }
    while s < n {
        let (xs, d) = point(s);
        (a, b, s) = (a + xs * d, b + d, s + 1);
        if s == n || stops(a / b, point(s).0) {
            break;
        }
    }
    s
}

/// Nie-Tan: the type-1 centroid of the vertical midpoints of the footprint.
pub fn nie_tan(x: &[f64], lower: &[f64], upper: &[f64]) -> Reduced {
    if total_is_zero(lower, upper) {
        return no_firing(x);
    }
    let [num_l, sum_l, num_u, sum_u] = sums2(x, lower, upper);
    let y = (num_l + num_u) / (sum_l + sum_u);
    Reduced {
        crisp: y,
        c_l: y,
        c_r: y,
    }
}

/// Wu-Mendel uncertainty bounds `[outer_l, inner_l, inner_r, outer_r]`, with
/// `outer_l <= c_l <= inner_l` and `inner_r <= c_r <= outer_r` (Wu & Mendel 2002,
/// Theorem 1). `None` when the lower or upper weights are all zero.
pub fn wu_mendel_bounds(x: &[f64], lower: &[f64], upper: &[f64]) -> Option<[f64; 4]> {
    let [num_l, sum_l, num_u, sum_u] = sums2(x, lower, upper);
    if !(sum_l > 0.0 && sum_u > 0.0) {
        return None;
    }
    let (first, last) = (x[0], x[x.len() - 1]);
    let (mean_l, mean_u) = (num_l / sum_l, num_u / sum_u);
    let inner_l = mean_l.min(mean_u);
    let inner_r = mean_l.max(mean_u);
    let spread = (sum_u - sum_l) / (sum_u * sum_l);
    // Moments about the universe's ends: sum w (x - first) and sum w (last - x).
    let (from_first_l, to_last_l) = (num_l - first * sum_l, last * sum_l - num_l);
    let (from_first_u, to_last_u) = (num_u - first * sum_u, last * sum_u - num_u);
    let harmonic = |p: f64, q: f64| {
        let (p, q) = (p.max(0.0), q.max(0.0));
        if p + q > 0.0 {
            p * q / (p + q)
        } else {
            0.0
        }
    };
    let outer_l = inner_l - spread * harmonic(from_first_l, to_last_u);
    let outer_r = inner_r + spread * harmonic(from_first_u, to_last_l);
    Some([outer_l, inner_l, inner_r, outer_r])
}

/// Wu-Mendel: each endpoint estimated as the middle of its uncertainty bounds.
/// Falls back to Nie-Tan where the bounds are undefined.
pub fn wu_mendel(x: &[f64], lower: &[f64], upper: &[f64]) -> Reduced {
    let Some([outer_l, inner_l, inner_r, outer_r]) = wu_mendel_bounds(x, lower, upper) else {
        return nie_tan(x, lower, upper);
    };
    let c_l = 0.5 * (outer_l + inner_l);
    let c_r = 0.5 * (inner_r + outer_r);
    Reduced {
        crisp: 0.5 * (c_l + c_r),
        c_l,
        c_r,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let x: Vec<f64> = (0..21).map(|i| -1.0 + 0.1 * i as f64).collect();
        let upper: Vec<f64> = x
            .iter()
            .map(|v| (-(v - 0.3) * (v - 0.3) * 4.0).exp())
            .collect();
        let lower: Vec<f64> = upper
            .iter()
            .zip(&x)
            .map(|(u, v)| u * (0.3 + 0.2 * v.sin().abs()))
            .collect();
        (x, lower, upper)
    }

    #[test]
    fn iterative_reducers_match_exhaustive_search() {
        let (x, lower, upper) = sample();
        let Reduced { c_l, c_r, .. } = exhaustive(&x, &lower, &upper);
        for reduce in [karnik_mendel, enhanced_karnik_mendel, eiasc] {
            let out = reduce(&x, &lower, &upper);
            assert!((out.c_l - c_l).abs() < 1e-14, "{} vs {c_l}", out.c_l);
            assert!((out.c_r - c_r).abs() < 1e-14, "{} vs {c_r}", out.c_r);
        }
    }

    #[test]
    fn searches_do_not_stop_on_cancelled_running_sums() {
        // Weights spanning 200 orders of magnitude: walking c_l down from the midpoint
        // centroid cancels the running numerator to about 1e-8 relative.
        let x = [
            -0.97018127148236,
            -0.7793659589484834,
            -0.48685335178566647,
            -0.1553108067934641,
            0.17768572635465696,
            0.5112013180727044,
            0.8005485215638396,
        ];
        let lower = [
            0.0,
            1.1683902819048371e-197,
            1.2095298244835861e-101,
            7.049024664912476e-42,
            2.312731852138594e-18,
            4.271745162947996e-31,
            4.4419042631731566e-80,
        ];
        let upper = [
            4.2868169210507677e-17,
            1.615866192675141e-10,
            9.60127094102507e-6,
            0.008993006934076522,
            0.13278040943520658,
            0.03090408936343628,
            0.00011338373803555274,
        ];
        let exact = exhaustive(&x, &lower, &upper);
        for reduce in [karnik_mendel, enhanced_karnik_mendel, eiasc] {
            let out = reduce(&x, &lower, &upper);
            assert!(
                (out.c_l - exact.c_l).abs() < 1e-14,
                "{} vs {}",
                out.c_l,
                exact.c_l
            );
            assert!(
                (out.c_r - exact.c_r).abs() < 1e-14,
                "{} vs {}",
                out.c_r,
                exact.c_r
            );
        }
    }

    #[test]
    fn a_search_from_tiny_weights_recomputes_once_its_sums_shrink() {
        // Started where the denominator is 1e-19, a walk raises it to 0.06 and back down to
        // 3e-13: the running sums then carry the rounding of the 0.06.
        let x = [
            -0.9661204655156896,
            -0.7724461265035403,
            -0.4752995226680695,
            -0.14366542978587704,
            0.1897771295560941,
            0.5233519989876303,
            0.8093512443977163,
        ];
        let lower = [
            1.1426480431167798e-49,
            8.186151404565743e-20,
            7.155400191904778e-20,
            7.630885670423958e-50,
            9.928938674132889e-110,
            1.5762226820736833e-199,
            3.05293e-319,
        ];
        let upper = [
            0.0008202728738343133,
            0.06258566910083806,
            0.062056831686894395,
            0.0007996546143450054,
            1.339101343841178e-7,
            2.914221739165525e-13,
            8.24194839056507e-21,
        ];
        let exact = exhaustive(&x, &lower, &upper);
        let (warm, _) = karnik_mendel_from(&x, &lower, &upper, Some((1, 6)));
        assert!(
            (warm.c_r - exact.c_r).abs() < 1e-14,
            "{} vs {}",
            warm.c_r,
            exact.c_r
        );
        assert_eq!(warm, karnik_mendel(&x, &lower, &upper));
    }

    #[test]
    fn approximations_lie_near_the_exact_interval() {
        let (x, lower, upper) = sample();
        let exact = karnik_mendel(&x, &lower, &upper);
        let nt = nie_tan(&x, &lower, &upper);
        let wm = wu_mendel(&x, &lower, &upper);
        assert!(nt.crisp > exact.c_l && nt.crisp < exact.c_r);
        assert!((wm.crisp - exact.crisp).abs() < 0.05);
        assert!(wm.c_l < wm.c_r);
    }

    #[test]
    fn no_firing_gives_the_universe_middle() {
        let x = [-1.0, 0.0, 1.0];
        let zero = [0.0; 3];
        for reduce in [
            karnik_mendel,
            enhanced_karnik_mendel,
            eiasc,
            nie_tan,
            wu_mendel,
        ] {
            assert_eq!(reduce(&x, &zero, &zero).crisp, 0.0);
        }
    }

    #[test]
    fn zero_lower_weights_stay_finite() {
        let x = [-1.0, -0.5, 0.0, 0.5, 1.0];
        let lower = [0.0; 5];
        let upper = [0.0, 0.0, 1.0, 0.5, 0.0];
        for reduce in [
            karnik_mendel,
            enhanced_karnik_mendel,
            eiasc,
            nie_tan,
            wu_mendel,
        ] {
            let out = reduce(&x, &lower, &upper);
            assert!(out.c_l.is_finite() && out.c_r.is_finite(), "{out:?}");
            assert!(out.c_l >= -1.0 && out.c_r <= 1.0);
        }
    }
}
