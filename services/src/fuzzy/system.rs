//! A two-input, one-output Mamdani interval type-2 fuzzy system.

use super::reduce::{self, Reduced, TypeReducer};
use super::sets::{Interval, It2Set};
use serde::{Deserialize, Serialize};

/// Conjunction and implication operator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TNorm {
    Min,
    Product,
}

impl TNorm {
    fn apply(self, a: f64, b: f64) -> f64 {
        match self {
            TNorm::Min => a.min(b),
            TNorm::Product => a * b,
        }
    }
}

/// `agg = max(agg, T(firing, mu))` pointwise; written branch-free so it vectorises
/// (memberships are never NaN). Min, max and one multiply round identically at every
/// vector width, so the wider variants give bit-identical results.
#[multiversion::multiversion(targets("x86_64+avx512f", "x86_64+avx2"))]
fn aggregate(agg: &mut [f64], mu: &[f64], firing: f64, tnorm: TNorm) {
    let max = |a: f64, b: f64| if a > b { a } else { b };
    match tnorm {
        TNorm::Min => {
            for (a, &m) in agg.iter_mut().zip(mu) {
                *a = max(*a, if m < firing { m } else { firing });
            }
        }
        TNorm::Product => {
            for (a, &m) in agg.iter_mut().zip(mu) {
                *a = max(*a, m * firing);
            }
        }
    }
}

/// The firing interval of `rule` from the fuzzified inputs.
fn fire(s: &Scratch, rule: &Rule, tnorm: TNorm) -> Interval {
    Interval {
        lower: tnorm.apply(s.mu_e[rule.e].lower, s.mu_de[rule.de].lower),
        upper: tnorm.apply(s.mu_e[rule.e].upper, s.mu_de[rule.de].upper),
    }
}

/// `IF E is inputs[e] AND DE is inputs[de] THEN U is outputs[output]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rule {
    pub e: usize,
    pub de: usize,
    pub output: usize,
}

/// The paper's Table I, row = E set, column = DE set, entry = output set (0 = NB .. 6 = PB).
pub const TABLE_I: [[usize; 7]; 7] = [
    [6, 6, 6, 6, 5, 4, 3],
    [6, 5, 6, 5, 4, 3, 2],
    [6, 5, 4, 4, 3, 2, 2],
    [5, 5, 4, 3, 2, 1, 1],
    [4, 4, 3, 2, 2, 1, 0],
    [4, 3, 2, 1, 0, 1, 0],
    [3, 2, 1, 0, 0, 0, 0],
];

/// The 7 main-diagonal rules of Table I: (A_i, A_i) -> B_(6-i).
pub fn diagonal_rules() -> Vec<Rule> {
    (0..7)
        .map(|i| Rule {
            e: i,
            de: i,
            output: TABLE_I[i][i],
        })
        .collect()
}

/// All 49 rules of Table I.
pub fn table_i_rules() -> Vec<Rule> {
    (0..7)
        .flat_map(|e| {
            (0..7).map(move |de| Rule {
                e,
                de,
                output: TABLE_I[e][de],
            })
        })
        .collect()
}

/// Everything that defines a fuzzy system; `It2Fis::new` checks it.
#[derive(Debug, Clone, PartialEq)]
pub struct FisSpec {
    /// Sets shared by both inputs, ascending by centre.
    pub input_sets: Vec<It2Set>,
    /// Output sets, ascending by centre.
    pub output_sets: Vec<It2Set>,
    pub rules: Vec<Rule>,
    pub tnorm: TNorm,
    pub reducer: TypeReducer,
    /// Universe of inputs and output.
    pub universe: (f64, f64),
    /// Points of the discretised output universe used by the centroid reducers.
    pub grid_points: usize,
}

/// The crisp output of one evaluation and the type-reduced interval.
pub type FisOutput = Reduced;

/// A ready-to-evaluate fuzzy system with its output sets sampled on the grid.
#[derive(Debug, Clone)]
pub struct It2Fis {
    spec: FisSpec,
    grid: Vec<f64>,
    /// Output set memberships on the grid, `[set][point]`.
    output_lower: Vec<Vec<f64>>,
    output_upper: Vec<Vec<f64>>,
    /// Rules sorted by consequent, with the consequent's centroid interval.
    cos_rules: Vec<(Rule, f64, f64)>,
    scratch: Scratch,
}

#[derive(Debug, Clone, Default)]
struct Scratch {
    mu_e: Vec<Interval>,
    mu_de: Vec<Interval>,
    firing_by_output: Vec<Interval>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    cos_x_l: Vec<f64>,
    cos_x_r: Vec<f64>,
}

impl It2Fis {
    pub fn new(spec: FisSpec) -> Result<Self, String> {
        let (lo, hi) = spec.universe;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(format!(
                "universe must be a finite interval lo < hi (got [{lo}, {hi}])"
            ));
        }
        if spec.grid_points < 2 {
            return Err(format!(
                "grid_points must be at least 2 (got {})",
                spec.grid_points
            ));
        }
        for (name, sets) in [("input", &spec.input_sets), ("output", &spec.output_sets)] {
            if sets.is_empty() {
                return Err(format!("{name} sets must not be empty"));
            }
            for (i, set) in sets.iter().enumerate() {
                set.validate().map_err(|e| format!("{name} set {i}: {e}"))?;
            }
            if sets.windows(2).any(|w| w[0].centre() > w[1].centre()) {
                return Err(format!("{name} sets must be ordered by centre"));
            }
        }
        if spec.rules.is_empty() {
            return Err("the rule base must not be empty".into());
        }
        for rule in &spec.rules {
            let n_in = spec.input_sets.len();
            if rule.e >= n_in || rule.de >= n_in || rule.output >= spec.output_sets.len() {
                return Err(format!("rule {rule:?} names a set that does not exist"));
            }
        }
        let n = spec.grid_points;
        let grid: Vec<f64> = (0..n)
            .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
            .collect();
        let sample = |set: &It2Set| -> (Vec<f64>, Vec<f64>) {
            grid.iter()
                .map(|&y| set.membership(y))
                .map(|m| (m.lower, m.upper))
                .unzip()
        };
        let (output_lower, output_upper): (Vec<_>, Vec<_>) =
            spec.output_sets.iter().map(sample).unzip();
        let centroids: Vec<Reduced> = output_lower
            .iter()
            .zip(&output_upper)
            .map(|(l, u)| reduce::karnik_mendel(&grid, l, u))
            .collect();
        let mut cos_rules: Vec<(Rule, f64, f64)> = spec
            .rules
            .iter()
            .map(|&r| (r, centroids[r.output].c_l, centroids[r.output].c_r))
            .collect();
        cos_rules.sort_by_key(|(r, _, _)| r.output);
        let scratch = Scratch {
            mu_e: vec![Interval::ZERO; spec.input_sets.len()],
            mu_de: vec![Interval::ZERO; spec.input_sets.len()],
            firing_by_output: vec![Interval::ZERO; spec.output_sets.len()],
            lower: vec![0.0; n.max(spec.rules.len())],
            upper: vec![0.0; n.max(spec.rules.len())],
            cos_x_l: cos_rules.iter().map(|c| c.1).collect(),
            cos_x_r: cos_rules.iter().map(|c| c.2).collect(),
        };
        Ok(It2Fis {
            spec,
            grid,
            output_lower,
            output_upper,
            cos_rules,
            scratch,
        })
    }

    pub fn spec(&self) -> &FisSpec {
        &self.spec
    }

    /// The discretised output universe.
    pub fn grid(&self) -> &[f64] {
        &self.grid
    }

    /// Clamps to the universe; NaN is read as the universe's middle.
    fn sanitize(&self, v: f64) -> f64 {
        let (lo, hi) = self.spec.universe;
        if v.is_nan() {
            0.5 * (lo + hi)
        } else {
            v.clamp(lo, hi)
        }
    }

    /// The aggregated output footprint `(lower, upper)` on the grid at `(e, de)`.
    pub fn footprint(&mut self, e: f64, de: f64) -> (Vec<f64>, Vec<f64>) {
        self.fuzzify(e, de);
        self.aggregate_footprint();
        let n = self.grid.len();
        (
            self.scratch.lower[..n].to_vec(),
            self.scratch.upper[..n].to_vec(),
        )
    }

    fn fuzzify(&mut self, e: f64, de: f64) {
        let (e, de) = (self.sanitize(e), self.sanitize(de));
        for (i, set) in self.spec.input_sets.iter().enumerate() {
            self.scratch.mu_e[i] = set.membership(e);
            self.scratch.mu_de[i] = set.membership(de);
        }
    }

    fn aggregate_footprint(&mut self) {
        let s = &mut self.scratch;
        let tnorm = self.spec.tnorm;
        // max over rules of T(f, mu_B) equals T(max f, mu_B) for rules sharing a consequent.
        s.firing_by_output.fill(Interval::ZERO);
        for rule in &self.spec.rules {
            let f = fire(s, rule, tnorm);
            let acc = &mut s.firing_by_output[rule.output];
            acc.lower = acc.lower.max(f.lower);
            acc.upper = acc.upper.max(f.upper);
        }
        let n = self.grid.len();
        let (lower, upper) = (&mut s.lower[..n], &mut s.upper[..n]);
        lower.fill(0.0);
        upper.fill(0.0);
        for (b, f) in s.firing_by_output.iter().enumerate() {
            if f.upper <= 0.0 {
                continue;
            }
            aggregate(lower, &self.output_lower[b], f.lower, tnorm);
            aggregate(upper, &self.output_upper[b], f.upper, tnorm);
        }
    }

    /// Evaluates the system at `(e, de)`.
    pub fn evaluate(&mut self, e: f64, de: f64) -> FisOutput {
        self.fuzzify(e, de);
        let tnorm = self.spec.tnorm;
        if self.spec.reducer == TypeReducer::CentreOfSets {
            let m = self.cos_rules.len();
            let s = &mut self.scratch;
            for (k, (rule, _, _)) in self.cos_rules.iter().enumerate() {
                let f = fire(s, rule, tnorm);
                s.lower[k] = f.lower;
                s.upper[k] = f.upper;
            }
            let (lower, upper) = (&s.lower[..m], &s.upper[..m]);
            let left = reduce::karnik_mendel(&s.cos_x_l, lower, upper);
            let right = reduce::karnik_mendel(&s.cos_x_r, lower, upper);
            return Reduced {
                crisp: 0.5 * (left.c_l + right.c_r),
                c_l: left.c_l,
                c_r: right.c_r,
            };
        }
        self.aggregate_footprint();
        let s = &self.scratch;
        let n = self.grid.len();
        let (lower, upper) = (&s.lower[..n], &s.upper[..n]);
        let x = &self.grid[..];
        let reducer = match self.spec.reducer {
            TypeReducer::CentroidEkm => reduce::enhanced_karnik_mendel,
            TypeReducer::CentroidEiasc => reduce::eiasc,
            TypeReducer::CentroidNieTan => reduce::nie_tan,
            TypeReducer::CentroidWuMendel => reduce::wu_mendel,
            TypeReducer::CentroidKm | TypeReducer::CentreOfSets => reduce::karnik_mendel,
        };
        reducer(x, lower, upper)
    }
}
