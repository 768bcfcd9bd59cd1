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

/// `switch_index(x, y)` found by walking from `k`: cheap when the switch moves little.
fn walk_switch_index(x: &[f64], y: f64, mut k: usize) -> usize {
    while k < x.len() && x[k] <= y {
        k += 1;
    }
    while k > 0 && !(x[k - 1] <= y) {
        k -= 1;
    }
    k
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
    let (m1, m2) = (l.min(r), l.max(r));
    // Between the switch points both endpoints use the same weight.
    let middle = if l <= r { lower } else { upper };
    let head = sums2(&x[..m1], &upper[..m1], &lower[..m1]);
    let mid = sums2(&x[m1..m2], &middle[m1..m2], &middle[m1..m2]);
    let tail = sums2(&x[m2..], &lower[m2..], &upper[m2..]);
    let c_l = (head[0] + mid[0] + tail[0]) / (head[1] + mid[1] + tail[1]);
    let c_r = (head[2] + mid[2] + tail[2]) / (head[3] + mid[3] + tail[3]);
    (c_l, c_r)
}

fn finish(x: &[f64], lower: &[f64], upper: &[f64], l: usize, r: usize) -> Reduced {
    let mut l = l;
    let (mut c_l, mut c_r) = endpoints_at(x, lower, upper, l, r);
    if near_switch(x, c_l, l) {
        (l, c_l) = polish(
            l,
            c_l,
            |k| endpoints_at(x, lower, upper, k, r).0,
            |a, b| a < b,
            x.len(),
        );
    }
    if near_switch(x, c_r, r) {
        (_, c_r) = polish(
            r,
            c_r,
            |k| endpoints_at(x, lower, upper, l, k).1,
            |a, b| a > b,
            x.len(),
        );
    }
    Reduced {
        crisp: 0.5 * (c_l + c_r),
        c_l,
        c_r,
    }
}

/// Whether the endpoint at switch `k` is NaN or within rounding of a neighbouring point,
/// where the searches' running sums cannot tell the optimum from its neighbour.
fn near_switch(x: &[f64], y: f64, k: usize) -> bool {
    let tol = 1e-12 * (x[x.len() - 1] - x[0]);
    let near = |i: usize| x.get(i).is_some_and(|&xi| (xi - y).abs() <= tol);
    y.is_nan() || near(k) || (k > 0 && near(k - 1))
}

/// Steps the switch index to a neighbour while the exact endpoint improves.
fn polish(
    mut k: usize,
    mut y: f64,
    endpoint: impl Fn(usize) -> f64,
    better: impl Fn(f64, f64) -> bool,
    n: usize,
) -> (usize, f64) {
    for _ in 0..=n {
        let candidates = [k.checked_sub(1), (k < n).then_some(k + 1)];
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

/// Which endpoint a switch-point search is for.
#[derive(Clone, Copy, PartialEq)]
enum Side {
    /// `c_l`: points left of the switch take their upper weight.
    Left,
    /// `c_r`: points left of the switch take their lower weight.
    Right,
}

/// Sums of lower and upper weights: totals and over the first `k` points.
struct Totals {
    all: [f64; 4],
}

impl Totals {
    fn new(x: &[f64], lower: &[f64], upper: &[f64]) -> Self {
        Totals {
            all: sums2(x, lower, upper),
        }
    }

    /// The sums over the first `k` points, for [`Totals::at`].
    fn head(x: &[f64], lower: &[f64], upper: &[f64], k: usize) -> [f64; 4] {
        sums2(&x[..k], &lower[..k], &upper[..k])
    }

    /// Numerator and denominator of the endpoint on `side` at a switch index whose
    /// [`Totals::head`] is `head`.
    fn at(&self, head: &[f64; 4], side: Side) -> (f64, f64) {
        let t = &self.all;
        match side {
            Side::Left => (head[2] + (t[0] - head[0]), head[3] + (t[1] - head[1])),
            Side::Right => (head[0] + (t[2] - head[2]), head[1] + (t[3] - head[3])),
        }
    }
}

/// The Karnik-Mendel iteration from switch index `k` with sums `(a, b)`, updating the
/// sums only over the points whose weight changes. `None` if a denominator vanishes.
fn switch_search(
    x: &[f64],
    lower: &[f64],
    upper: &[f64],
    (mut k, mut a, mut b): (usize, f64, f64),
    side: Side,
) -> Option<usize> {
    let n = x.len();
    let (before, after) = match side {
        Side::Left => (upper, lower),
        Side::Right => (lower, upper),
    };
    // The iteration terminates in at most n steps; the bound guards against rounding cycles.
    if !(b > 0.0) {
        return None;
    }
    for _ in 0..=n {
        // A centroid lies inside the universe; rounding of the running sums may not.
        let y = (a / b).clamp(x[0], x[n - 1]);
        // The optimum: the endpoint lies between the points either side of its switch.
        if (k == 0 || x[k - 1] <= y) && (k == n || y <= x[k]) {
            return Some(k);
        }
        let next = walk_switch_index(x, y, k);
        // Points in [k, next) move from `after` to `before` weights, or back.
        let (from, to, sign) = if next > k {
            (k, next, 1.0)
        } else {
            (next, k, -1.0)
        };
        let (mut a_next, mut b_next) = (a, b);
        for i in from..to {
            let delta = sign * (before[i] - after[i]);
            a_next += x[i] * delta;
            b_next += delta;
        }
        // Incremental sums lose precision when the denominator nearly cancels: recompute.
        if !(b_next > 1e-9 * b) {
            let head = sums2(&x[..next], &before[..next], &before[..next]);
            let tail = sums2(&x[next..], &after[next..], &after[next..]);
            (a_next, b_next) = (head[0] + tail[0], head[1] + tail[1]);
        }
        // Rounding can put a one-point centroid just left of its point; stay put then.
        if !(b_next > 0.0) {
            return Some(k);
        }
        (k, a, b) = (next, a_next, b_next);
    }
    Some(k)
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
    if total_is_zero(lower, upper) {
        return no_firing(x);
    }
    let totals = Totals::new(x, lower, upper);
    let t = &totals.all;
    let k = switch_index(x, (t[0] + t[2]) / (t[1] + t[3]));
    let head = Totals::head(x, lower, upper, k);
    let search = |side| {
        let (a, b) = totals.at(&head, side);
        switch_search(x, lower, upper, (k, a, b), side)
    };
    match (search(Side::Left), search(Side::Right)) {
        (Some(l), Some(r)) => finish(x, lower, upper, l, r),
        // Rounding left the midpoint centroid's switch on a zero denominator.
        _ => eiasc(x, lower, upper),
    }
}

/// Enhanced Karnik-Mendel (Wu & Mendel 2009): the same iteration started at n/2.4 and
/// n/1.7; falls back to KM where that start has a zero denominator.
pub fn enhanced_karnik_mendel(x: &[f64], lower: &[f64], upper: &[f64]) -> Reduced {
    if total_is_zero(lower, upper) {
        return no_firing(x);
    }
    let totals = Totals::new(x, lower, upper);
    let n = x.len();
    let search = |start: f64, side| {
        let k = (start.round() as usize).min(n);
        let (a, b) = totals.at(&Totals::head(x, lower, upper, k), side);
        switch_search(x, lower, upper, (k, a, b), side)
    };
    match (
        search(n as f64 / 2.4, Side::Left),
        search(n as f64 / 1.7, Side::Right),
    ) {
        (Some(l), Some(r)) => finish(x, lower, upper, l, r),
        _ => karnik_mendel(x, lower, upper),
    }
}

/// EIASC: grow the switch point from the left end for c_l and from the right end for c_r.
pub fn eiasc(x: &[f64], lower: &[f64], upper: &[f64]) -> Reduced {
    if total_is_zero(lower, upper) {
        return no_firing(x);
    }
    let n = x.len();
    let (mut a, mut b) = (0.0, 0.0);
    for i in 0..n {
        a += x[i] * lower[i];
        b += lower[i];
    }
    let (mut a_r, mut b_r) = (a, b);
    let mut l = 0;
    while l < n {
        let delta = upper[l] - lower[l];
        a += x[l] * delta;
        b += delta;
        l += 1;
        // A zero denominator gives NaN, which never stops the scan.
        if l == n || a / b <= x[l] {
            break;
        }
    }
    let mut r = n;
    while r > 0 {
        let delta = upper[r - 1] - lower[r - 1];
        a_r += x[r - 1] * delta;
        b_r += delta;
        r -= 1;
        if r == 0 || a_r / b_r >= x[r - 1] {
            break;
        }
    }
    finish(x, lower, upper, l, r)
}

/// Nie-Tan: the type-1 centroid of the vertical midpoints of the footprint.
pub fn nie_tan(x: &[f64], lower: &[f64], upper: &[f64]) -> Reduced {
    if total_is_zero(lower, upper) {
        return no_firing(x);
    }
    let (mut num, mut den) = (0.0, 0.0);
    for i in 0..x.len() {
        let w = lower[i] + upper[i];
        num += x[i] * w;
        den += w;
    }
    let y = num / den;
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
    let moment = |w: &[f64], from_first: bool| -> f64 {
        x.iter()
            .zip(w)
            .map(|(a, w)| w * if from_first { a - first } else { last - a })
            .sum()
    };
    let harmonic = |p: f64, q: f64| if p + q > 0.0 { p * q / (p + q) } else { 0.0 };
    let outer_l = inner_l - spread * harmonic(moment(lower, true), moment(upper, false));
    let outer_r = inner_r + spread * harmonic(moment(upper, true), moment(lower, false));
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
