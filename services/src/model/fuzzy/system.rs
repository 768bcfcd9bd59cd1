//! A two-input, one-output Mamdani interval type-2 fuzzy system.

use super::reduce::{self, Reduced, Switch, TypeReducer};
use super::sets::{GaussianColumns, Interval, It2Set};
use crate::model::Invalid;
use aligned_vec::{avec, AVec, CACHELINE_ALIGN};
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

/// Points aggregated together: wide chunks, then narrow ones for the rest; the sampled rows
/// are padded to a multiple of the narrow chunk.
const WIDE: usize = 32;
const NARROW: usize = 8;

/// The aggregated footprint `max over sets of T(firing, mu)`, pointwise for the lower and
/// the upper memberships at once, over whole chunks of the sampled rows (`rows_*[b]` = set
/// `b`'s memberships, padded with zeros). Branch-free so it vectorises (memberships are
/// never NaN); min, max and one multiply round identically at every vector width, so the
/// AVX2 and the generic variants give bit-identical results.
#[multiversion::multiversion(targets("x86_64+avx2"))]
fn aggregate(
    footprint: (&mut [f64], &mut [f64]),
    rows: (&[f64], &[f64]),
    firing: &[(usize, Interval)],
    tnorm: TNorm,
) {
    match tnorm {
        TNorm::Min => aggregate_with(footprint, rows, firing, |mu, f| if mu < f { mu } else { f }),
        TNorm::Product => aggregate_with(footprint, rows, firing, |mu, f| mu * f),
    }
}

#[inline(always)]
fn aggregate_with(
    (lower, upper): (&mut [f64], &mut [f64]),
    rows: (&[f64], &[f64]),
    firing: &[(usize, Interval)],
    t: impl Fn(f64, f64) -> f64 + Copy,
) {
    let n = lower.len();
    let wide = n / WIDE * WIDE;
    let (lower_wide, lower_rest) = lower.split_at_mut(wide);
    let (upper_wide, upper_rest) = upper.split_at_mut(wide);
    aggregate_chunks::<WIDE>((lower_wide, upper_wide), 0, n, rows, firing, t);
    aggregate_chunks::<NARROW>((lower_rest, upper_rest), wide, n, rows, firing, t);
}

/// [`aggregate`] over the points `from..` in chunks of `N` (rows of length `stride`).
#[inline(always)]
fn aggregate_chunks<const N: usize>(
    (lower, upper): (&mut [f64], &mut [f64]),
    from: usize,
    stride: usize,
    (rows_lower, rows_upper): (&[f64], &[f64]),
    firing: &[(usize, Interval)],
    t: impl Fn(f64, f64) -> f64,
) {
    let max = |a: f64, b: f64| if a > b { a } else { b };
    let chunks = lower.chunks_exact_mut(N).zip(upper.chunks_exact_mut(N));
    for (start, (out_lower, out_upper)) in (from..).step_by(N).zip(chunks) {
        let (mut acc_lower, mut acc_upper) = ([0.0f64; N], [0.0f64; N]);
        for &(row, f) in firing {
            let at = row * stride + start;
            let mu_lower = &rows_lower[at..at + N];
            let mu_upper = &rows_upper[at..at + N];
            for k in 0..N {
                acc_lower[k] = max(acc_lower[k], t(mu_lower[k], f.lower));
                acc_upper[k] = max(acc_upper[k], t(mu_upper[k], f.upper));
            }
        }
        out_lower.copy_from_slice(&acc_lower);
        out_upper.copy_from_slice(&acc_upper);
    }
}

/// What the fuzzified inputs hold.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Grades {
    Memberships,
    /// The memberships' exponents, for the min t-norm on Gaussian sets: `exp` is monotone,
    /// so the min (and the max) of memberships is the `exp` of the min (the max) of their
    /// exponents, and `exp` is taken per firing interval instead of per set and input.
    Exponents,
}

/// The firing interval of `rule` from the fuzzified inputs.
fn fire(s: &Scratch, rule: &Rule, tnorm: TNorm, grades: Grades) -> Interval {
    let (e, de) = (s.mu_e[rule.e], s.mu_de[rule.de]);
    match grades {
        Grades::Memberships => Interval {
            lower: tnorm.apply(e.lower, de.lower),
            upper: tnorm.apply(e.upper, de.upper),
        },
        Grades::Exponents => firing_exponents(s, rule).exp(),
    }
}

/// On [`Grades::Exponents`], the exponents of `rule`'s firing interval.
fn firing_exponents(s: &Scratch, rule: &Rule) -> Interval {
    let (e, de) = (s.mu_e[rule.e], s.mu_de[rule.de]);
    Interval {
        lower: e.lower.min(de.lower),
        upper: e.upper.min(de.upper),
    }
}

/// `a` and `b`'s larger ends; they are never NaN.
fn max_ends(a: Interval, b: Interval) -> Interval {
    let max = |a: f64, b: f64| if a > b { a } else { b };
    Interval {
        lower: max(a.lower, b.lower),
        upper: max(a.upper, b.upper),
    }
}

/// How far (in either input) a block's inputs may move from where its last switch points were
/// found for them to be its next start; further away they are no better than a fixed start.
pub const WARM_RADIUS: f64 = 0.05;

/// Where a block's centroid-KM searches start: the switch points of its last evaluation and
/// the inputs they were found at.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WarmStart {
    last: Option<(Switch, (f64, f64))>,
}

impl WarmStart {
    /// The last switch points, if they were found within [`WARM_RADIUS`] of `(e, de)`.
    fn near(&self, e: f64, de: f64) -> Option<Switch> {
        let (switch, (e0, de0)) = self.last?;
        ((e - e0).abs() <= WARM_RADIUS && (de - de0).abs() <= WARM_RADIUS).then_some(switch)
    }

    fn remember(&mut self, found: Option<Switch>, e: f64, de: f64) {
        self.last = found.map(|switch| (switch, (e, de)));
    }
}

/// Cells per input of a system's switch-point memory: each input's universe is cut into this
/// many.
const SWITCH_CELLS: usize = 16;

/// The switch points last found in each cell of the input plane by a block whose own last
/// inputs were far, shared by every block that evaluates the same system: where such a block
/// starts.
#[derive(Debug, Clone)]
struct SwitchMemory {
    /// Per cell `(generation, l, r)`; a cell holds switch points while its generation is the
    /// memory's, so forgetting them all takes one increment.
    cells: Vec<(u32, u32, u32)>,
    generation: u32,
    /// The universe's low end, and cells per unit of input.
    low: f64,
    scale: f64,
}

impl SwitchMemory {
    fn new((lo, hi): (f64, f64)) -> Self {
        SwitchMemory {
            cells: vec![(0, 0, 0); SWITCH_CELLS * SWITCH_CELLS],
            generation: 1,
            low: lo,
            scale: SWITCH_CELLS as f64 / (hi - lo),
        }
    }

    /// The cell of inputs `(e, de)`, already within the universe.
    fn cell(&self, e: f64, de: f64) -> usize {
        let index = |v: f64| (((v - self.low) * self.scale) as usize).min(SWITCH_CELLS - 1);
        index(e) * SWITCH_CELLS + index(de)
    }

    fn recall(&self, cell: usize) -> Option<Switch> {
        let (generation, l, r) = self.cells[cell];
        (generation == self.generation).then_some((l as usize, r as usize))
    }

    /// Keeps `found` for `cell`, if the evaluation had a cell.
    fn remember(&mut self, cell: Option<usize>, found: Option<Switch>) {
        if let (Some(cell), Some((l, r))) = (cell, found) {
            if let (Ok(l), Ok(r)) = (u32::try_from(l), u32::try_from(r)) {
                self.cells[cell] = (self.generation, l, r);
            }
        }
    }

    fn forget(&mut self) {
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.cells.fill((0, 0, 0));
            self.generation = 1;
        }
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
    grid: Lines,
    /// Output set memberships on the grid, one row per set padded to whole chunks.
    output_lower: Lines,
    output_upper: Lines,
    /// Row length of the sampled memberships: the grid rounded up to whole chunks.
    padded: usize,
    /// Centre-of-sets points: the output sets in ascending order of their centroid's left
    /// end, then again in ascending order of its right end, with that end in `cos_x`.
    cos_outputs: Vec<usize>,
    cos_x: Vec<f64>,
    /// The input sets in columns, when they are all Gaussian.
    input_gaussians: Option<GaussianColumns>,
    grades: Grades,
    scratch: Scratch,
    /// Where the centroid-KM searches of [`It2Fis::evaluate`] start.
    warm: WarmStart,
    /// Where a block starts its centroid-KM searches when it cannot start warm.
    cold_start: Switch,
    /// Where a block starts when its own last inputs are far, before the cold start.
    switch_memory: SwitchMemory,
}

/// Values the vector kernels read and write: cache-line aligned, so that where a buffer lands
/// in the heap does not decide how many of their loads straddle two lines.
type Lines = AVec<f64>;

#[derive(Debug, Clone)]
struct Scratch {
    /// The inputs' [`Grades`] in each input set.
    mu_e: Vec<Interval>,
    mu_de: Vec<Interval>,
    firing_by_output: Vec<Interval>,
    /// `(set, firing)` of the output sets that fire.
    firing: Vec<(usize, Interval)>,
    lower: Lines,
    upper: Lines,
}

impl It2Fis {
    pub fn new(spec: FisSpec) -> Result<Self, Invalid> {
        Self::validate(&spec)?;
        let (lo, hi) = spec.universe;
        let n = spec.grid_points;
        let grid = Lines::from_iter(
            CACHELINE_ALIGN,
            (0..n).map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64),
        );
        let padded = n.div_ceil(NARROW) * NARROW;
        let sample = |set: &It2Set| -> (Vec<f64>, Vec<f64>) {
            let (mut lower, mut upper): (Vec<f64>, Vec<f64>) = grid
                .iter()
                .map(|&y| set.membership(y))
                .map(|m| (m.lower, m.upper))
                .unzip();
            lower.resize(padded, 0.0);
            upper.resize(padded, 0.0);
            (lower, upper)
        };
        let (rows_lower, rows_upper): (Vec<_>, Vec<_>) =
            spec.output_sets.iter().map(sample).unzip();
        let centroids: Vec<Reduced> = rows_lower
            .iter()
            .zip(&rows_upper)
            .map(|(l, u)| reduce::karnik_mendel(&grid, &l[..n], &u[..n]))
            .collect();
        let ascending = |end: fn(&Reduced) -> f64| {
            let mut points: Vec<(usize, f64)> = centroids.iter().map(end).enumerate().collect();
            points.sort_by(|a, b| a.1.total_cmp(&b.1));
            points
        };
        let (cos_outputs, cos_x) = ascending(|c| c.c_l)
            .into_iter()
            .chain(ascending(|c| c.c_r))
            .unzip();
        // On exponents the centroid takes two exps per fired consequent (the max of its rules'
        // firings is the exp of the max exponent) and centre-of-sets, which adds them, two per
        // rule; on memberships both take two per set and input.
        let input_gaussians = GaussianColumns::new(&spec.input_sets);
        let exponents_pay = spec.tnorm == TNorm::Min
            && input_gaussians.is_some()
            && (spec.reducer != TypeReducer::CentreOfSets
                || spec.rules.len() < 2 * spec.input_sets.len());
        let grades = if exponents_pay {
            Grades::Exponents
        } else {
            Grades::Memberships
        };
        let m = spec.output_sets.len();
        let scratch = Scratch {
            mu_e: vec![Interval::ZERO; spec.input_sets.len()],
            mu_de: vec![Interval::ZERO; spec.input_sets.len()],
            firing_by_output: vec![Interval::ZERO; spec.output_sets.len()],
            firing: Vec::with_capacity(spec.output_sets.len()),
            lower: avec![0.0; padded.max(2 * m)],
            upper: avec![0.0; padded.max(2 * m)],
        };
        let switch_memory = SwitchMemory::new(spec.universe);
        Ok(It2Fis {
            spec,
            grid,
            output_lower: Lines::from_slice(CACHELINE_ALIGN, &rows_lower.concat()),
            output_upper: Lines::from_slice(CACHELINE_ALIGN, &rows_upper.concat()),
            padded,
            cos_outputs,
            cos_x,
            input_gaussians,
            grades,
            scratch,
            warm: WarmStart::default(),
            cold_start: reduce::enhanced_start(n),
            switch_memory,
        })
    }

    /// A finite universe, at least two grid points, ordered valid sets and rules that name
    /// existing sets.
    fn validate(spec: &FisSpec) -> Result<(), Invalid> {
        let (lo, hi) = spec.universe;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(Invalid(format!(
                "universe must be a finite interval lo < hi (got [{lo}, {hi}])"
            )));
        }
        if spec.grid_points < 2 {
            return Err(Invalid(format!(
                "grid_points must be at least 2 (got {})",
                spec.grid_points
            )));
        }
        for (name, sets) in [("input", &spec.input_sets), ("output", &spec.output_sets)] {
            if sets.is_empty() {
                return Err(Invalid(format!("{name} sets must not be empty")));
            }
            for (i, set) in sets.iter().enumerate() {
                set.validate().map_err(|e| format!("{name} set {i}: {e}"))?;
            }
            if sets.windows(2).any(|w| w[0].centre() > w[1].centre()) {
                return Err(Invalid(format!("{name} sets must be ordered by centre")));
            }
        }
        if spec.rules.is_empty() {
            return Err("the rule base must not be empty".into());
        }
        for rule in &spec.rules {
            let n_in = spec.input_sets.len();
            if rule.e >= n_in || rule.de >= n_in || rule.output >= spec.output_sets.len() {
                return Err(Invalid(format!(
                    "rule {rule:?} names a set that does not exist"
                )));
            }
        }
        Ok(())
    }

    pub fn spec(&self) -> &FisSpec {
        &self.spec
    }

    /// Clears the switch-point memory: the next evaluations start as a new system's would.
    pub fn forget_switches(&mut self) {
        self.switch_memory.forget();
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
        let s = &mut self.scratch;
        let Some(gaussians) = &self.input_gaussians else {
            for (i, set) in self.spec.input_sets.iter().enumerate() {
                s.mu_e[i] = set.membership(e);
                s.mu_de[i] = set.membership(de);
            }
            return;
        };
        gaussians.exponents(e, &mut s.mu_e);
        gaussians.exponents(de, &mut s.mu_de);
        if self.grades == Grades::Memberships {
            for mu in s.mu_e.iter_mut().chain(&mut s.mu_de) {
                *mu = mu.exp();
            }
        }
    }

    fn aggregate_footprint(&mut self) {
        let s = &mut self.scratch;
        let tnorm = self.spec.tnorm;
        // max over rules of T(f, mu_B) equals T(max f, mu_B) for rules sharing a consequent.
        match self.grades {
            Grades::Memberships => {
                s.firing_by_output.fill(Interval::ZERO);
                for rule in &self.spec.rules {
                    let f = fire(s, rule, tnorm, self.grades);
                    let acc = &mut s.firing_by_output[rule.output];
                    *acc = max_ends(*acc, f);
                }
            }
            Grades::Exponents => {
                let nothing = Interval {
                    lower: f64::NEG_INFINITY,
                    upper: f64::NEG_INFINITY,
                };
                s.firing_by_output.fill(nothing);
                for rule in &self.spec.rules {
                    let f = firing_exponents(s, rule);
                    let acc = &mut s.firing_by_output[rule.output];
                    *acc = max_ends(*acc, f);
                }
                for firing in &mut s.firing_by_output {
                    *firing = firing.exp();
                }
            }
        }
        s.firing.clear();
        let fired = s.firing_by_output.iter().enumerate();
        s.firing
            .extend(fired.filter(|(_, f)| f.upper > 0.0).map(|(b, &f)| (b, f)));
        let padded = self.padded;
        aggregate(
            (&mut s.lower[..padded], &mut s.upper[..padded]),
            (&self.output_lower, &self.output_upper),
            &s.firing,
            tnorm,
        );
    }

    /// Evaluates the system at `(e, de)`.
    pub fn evaluate(&mut self, e: f64, de: f64) -> FisOutput {
        let mut warm = self.warm;
        let out = self.evaluate_from(e, de, &mut warm);
        self.warm = warm;
        out
    }

    /// Where the KM searches at `(e, de)` start: the block's last switch points when its inputs
    /// are near them, else those its cell keeps in the memory; with that cell, where the memory
    /// keeps what is found (the memory is consulted and kept only after a jump).
    fn km_start(&self, e: f64, de: f64, warm: &WarmStart) -> (Option<Switch>, Option<usize>) {
        if let Some(own) = warm.near(e, de) {
            return (Some(own), None);
        }
        let cell = self.switch_memory.cell(self.sanitize(e), self.sanitize(de));
        (self.switch_memory.recall(cell), Some(cell))
    }

    /// Evaluates the system at `(e, de)`, with the centroid-KM searches starting from `warm`
    /// (updated here) when it is near, else from the switch points last found in the inputs'
    /// cell, else where Enhanced KM starts. Any start gives the same result; a close one,
    /// such as the same block's at the previous tick, saves iterations.
    pub fn evaluate_from(&mut self, e: f64, de: f64, warm: &mut WarmStart) -> FisOutput {
        self.fuzzify(e, de);
        let tnorm = self.spec.tnorm;
        if self.spec.reducer == TypeReducer::CentreOfSets {
            let (near, cell) = self.km_start(e, de, warm);
            let s = &mut self.scratch;
            // Rules sharing a consequent share its centroid: their firing intervals add up.
            s.firing_by_output.fill(Interval::ZERO);
            for rule in &self.spec.rules {
                let f = fire(s, rule, tnorm, self.grades);
                let acc = &mut s.firing_by_output[rule.output];
                acc.lower += f.lower;
                acc.upper += f.upper;
            }
            for (k, &output) in self.cos_outputs.iter().enumerate() {
                s.lower[k] = s.firing_by_output[output].lower;
                s.upper[k] = s.firing_by_output[output].upper;
            }
            let m = self.cos_outputs.len() / 2;
            let ends = |from: usize| {
                [
                    &self.cos_x[from..][..m],
                    &s.lower[from..][..m],
                    &s.upper[from..][..m],
                ]
            };
            let (out, found) = reduce::centre_of_sets_from(ends(0), ends(m), near);
            warm.remember(found, e, de);
            self.switch_memory.remember(cell, found);
            return out;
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
            TypeReducer::CentroidKm | TypeReducer::CentreOfSets => {
                let (near, cell) = self.km_start(e, de, warm);
                let start = near.unwrap_or(self.cold_start);
                let (out, found) = reduce::karnik_mendel_from(x, lower, upper, Some(start));
                warm.remember(found, e, de);
                self.switch_memory.remember(cell, found);
                return out;
            }
        };
        reducer(x, lower, upper)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::fuzzy::{FisConfig, RuleBase, SetShape};

    #[test]
    fn a_block_starts_warm_only_near_its_last_inputs() {
        let mut fis = FisConfig::default().build().unwrap();
        let mut warm = WarmStart::default();
        assert_eq!(warm.near(0.3, -0.2), None);
        fis.evaluate_from(0.3, -0.2, &mut warm);
        let (found, inputs) = warm.last.unwrap();
        assert_eq!(inputs, (0.3, -0.2));
        assert_eq!(
            warm.near(0.3 + WARM_RADIUS, -0.2 - WARM_RADIUS),
            Some(found)
        );
        assert_eq!(warm.near(0.3 + 2.0 * WARM_RADIUS, -0.2), None);
        assert_eq!(warm.near(0.3, f64::NAN), None);
    }

    #[test]
    fn a_block_starts_from_the_switch_points_last_found_in_its_cell() {
        let mut fis = FisConfig::default().build().unwrap();
        assert_eq!(fis.spec.universe, (-1.0, 1.0));
        let memory = &fis.switch_memory;
        assert_eq!(memory.cell(-1.0, -1.0), 0);
        assert_eq!(memory.cell(1.0, 1.0), SWITCH_CELLS * SWITCH_CELLS - 1);
        assert_eq!(memory.cell(-1.0, 1.0), SWITCH_CELLS - 1);
        assert_eq!(memory.cell(0.0, -1.0), SWITCH_CELLS / 2 * SWITCH_CELLS);
        let cell = memory.cell(0.3, -0.2);
        assert_eq!(fis.switch_memory.recall(cell), None);
        let mut warm = WarmStart::default();
        fis.evaluate_from(0.3, -0.2, &mut warm);
        let found = warm.last.unwrap().0;
        assert_eq!(fis.switch_memory.recall(cell), Some(found));
        // A block starting from its own last switch points leaves the memory alone.
        fis.forget_switches();
        fis.evaluate_from(0.31, -0.2, &mut warm);
        assert_eq!(fis.switch_memory.recall(cell), None);
        // Inputs are placed in cells as the system sanitises them: clamped to the universe.
        fis.evaluate_from(7.0, -7.0, &mut warm);
        let corner = fis.switch_memory.cell(1.0, -1.0);
        assert_eq!(fis.switch_memory.recall(corner), Some(warm.last.unwrap().0));
        fis.forget_switches();
        assert_eq!(fis.switch_memory.recall(cell), None);
        // Once the generations wrap round, cells of the first generation are not current.
        let mut fis = FisConfig::default().build().unwrap();
        fis.evaluate_from(0.3, -0.2, &mut WarmStart::default());
        assert_eq!(fis.switch_memory.generation, 1);
        fis.switch_memory.generation = u32::MAX;
        fis.forget_switches();
        assert_eq!(fis.switch_memory.generation, 1);
        assert_eq!(fis.switch_memory.recall(cell), None);
    }

    #[test]
    fn firing_on_exponents_and_columns_give_the_set_by_set_bits() {
        let shapes = [
            SetShape::GaussianUncertainCentre,
            SetShape::GaussianUncertainWidth,
        ];
        let reducers = [TypeReducer::CentroidKm, TypeReducer::CentreOfSets];
        for (shape, rules, reducer) in shapes.into_iter().flat_map(|shape| {
            [RuleBase::Diagonal, RuleBase::TableI]
                .into_iter()
                .flat_map(move |rules| reducers.map(|reducer| (shape, rules, reducer)))
        }) {
            let config = FisConfig {
                shape,
                rules,
                reducer,
                ..FisConfig::default()
            };
            let mut fis = config.build().unwrap();
            // Centre-of-sets adds its rules' firings: exponents pay only with few rules.
            let expected = if reducer == TypeReducer::CentreOfSets && rules == RuleBase::TableI {
                Grades::Memberships
            } else {
                Grades::Exponents
            };
            assert_eq!(fis.grades, expected, "{config:?}");
            assert!(fis.input_gaussians.is_some());
            let mut on_memberships = fis.clone();
            on_memberships.grades = Grades::Memberships;
            let mut set_by_set = on_memberships.clone();
            set_by_set.input_gaussians = None;
            for i in 0..=60 {
                for j in 0..=60 {
                    let (e, de) = (-1.2 + 0.04 * i as f64, 1.2 - 0.0398 * j as f64);
                    let at = format!("{shape:?} {rules:?} {reducer:?} ({e}, {de})");
                    let footprint = fis.footprint(e, de);
                    assert_eq!(footprint, on_memberships.footprint(e, de), "{at}");
                    assert_eq!(footprint, set_by_set.footprint(e, de), "{at}");
                    let out = fis.evaluate(e, de);
                    assert_eq!(out, on_memberships.evaluate(e, de), "{at}");
                    assert_eq!(out, set_by_set.evaluate(e, de), "{at}");
                }
            }
        }
    }
}
