//! CMA-ES as in Hansen's tutorial ("The CMA Evolution Strategy: A Tutorial", 2016): the
//! (mu/mu_w, lambda) strategy with cumulative step-size adaptation, rank-one and rank-mu
//! covariance updates and the tutorial's default parameters, with the termination criteria of
//! Hansen's reference code (`cmaes.m`), on which [`super::optimize`] restarts with a doubled
//! population (IPOP, Auger and Hansen 2005).
//!
//! A run samples the whole space; [`super::optimize`] maps each sample into the search box to
//! be evaluated, and the update uses the samples themselves, so the strategy sees the box's
//! objective extended beyond the bounds (mirrored or clipped).

use nalgebra::{DMatrix, DVector, SymmetricEigen};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// Hansen's tolerances: on function values (TolFun), on the step (TolX, relative to the
/// initial step), on the step's growth (TolUpX, relative to the initial step) and on the
/// covariance's condition number.
const TOL_FUN: f64 = 1e-12;
const TOL_X: f64 = 1e-11;
const TOL_UP_X: f64 = 1e3;
const MAX_CONDITION: f64 = 1e14;

/// The tutorial's default parameters for dimension `n` and population `lambda`.
struct Parameters {
    n: usize,
    lambda: usize,
    /// Positive recombination weights of the mu best, summing to one.
    weights: Vec<f64>,
    mu_eff: f64,
    c_sigma: f64,
    d_sigma: f64,
    c_c: f64,
    c_1: f64,
    c_mu: f64,
    /// E||N(0, I)||.
    chi_n: f64,
}

impl Parameters {
    fn new(n: usize, lambda: usize) -> Parameters {
        let nf = n as f64;
        let mu = lambda / 2;
        let raw: Vec<f64> = (1..=mu)
            .map(|i| ((lambda as f64 + 1.0) / 2.0).ln() - (i as f64).ln())
            .collect();
        let sum: f64 = raw.iter().sum();
        let weights: Vec<f64> = raw.iter().map(|w| w / sum).collect();
        let mu_eff = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();
        let c_sigma = (mu_eff + 2.0) / (nf + mu_eff + 5.0);
        let c_1 = 2.0 / ((nf + 1.3).powi(2) + mu_eff);
        Parameters {
            n,
            lambda,
            weights,
            mu_eff,
            c_sigma,
            d_sigma: 1.0 + 2.0 * (((mu_eff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + c_sigma,
            c_c: (4.0 + mu_eff / nf) / (nf + 4.0 + 2.0 * mu_eff / nf),
            c_1,
            c_mu: (1.0 - c_1)
                .min(2.0 * (mu_eff - 2.0 + 1.0 / mu_eff) / ((nf + 2.0).powi(2) + mu_eff)),
            chi_n: nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf)),
        }
    }

    fn mu(&self) -> usize {
        self.weights.len()
    }

    /// Generations the function-value tests look back over: 10 + ceil(30 n / lambda).
    fn history(&self) -> usize {
        10 + (30 * self.n).div_ceil(self.lambda)
    }

    /// The rank compared with the best by EqualFunVals: 1 + ceil(0.1 + lambda / 4).
    fn kth(&self) -> usize {
        (1 + (0.1 + self.lambda as f64 / 4.0).ceil() as usize).min(self.lambda)
    }
}

/// Hansen's default population for dimension `n`: 4 + floor(3 ln n).
pub fn default_population(n: usize) -> usize {
    4 + (3.0 * (n as f64).ln()).floor() as usize
}

/// The order of a generation's costs, best first (ties by index); `NaN` worst.
pub fn rank(costs: &[f64]) -> Vec<usize> {
    let key = |c: f64| if c.is_nan() { f64::INFINITY } else { c };
    let mut order: Vec<usize> = (0..costs.len()).collect();
    order.sort_by(|&a, &b| key(costs[a]).total_cmp(&key(costs[b])).then(a.cmp(&b)));
    order
}

/// What a run remembers of one generation: its best, k-th best (EqualFunVals) and median
/// (Stagnation) cost.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct Record {
    best: f64,
    kth: f64,
    median: f64,
}

/// One generation's samples: per sample its step y (the sample is mean + sigma y) and the
/// standard normal z behind it (y = B D z).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Samples {
    pub points: Vec<Vec<f64>>,
    steps: Vec<Vec<f64>>,
    normals: Vec<Vec<f64>>,
}

/// One run: a search distribution N(mean, sigma^2 C) and its evolution paths.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Run {
    lambda: usize,
    sigma0: f64,
    mean: Vec<f64>,
    sigma: f64,
    /// C, column-major.
    covariance: Vec<f64>,
    path_sigma: Vec<f64>,
    path_c: Vec<f64>,
    records: Vec<Record>,
}

impl Run {
    pub fn new(mean: Vec<f64>, sigma0: f64, lambda: usize) -> Run {
        let n = mean.len();
        Run {
            lambda,
            sigma0,
            sigma: sigma0,
            covariance: DMatrix::<f64>::identity(n, n).as_slice().to_vec(),
            path_sigma: vec![0.0; n],
            path_c: vec![0.0; n],
            mean,
            records: Vec::new(),
        }
    }

    pub fn lambda(&self) -> usize {
        self.lambda
    }

    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    fn n(&self) -> usize {
        self.mean.len()
    }

    /// This run's generations so far.
    fn generation(&self) -> usize {
        self.records.len()
    }

    fn covariance(&self) -> DMatrix<f64> {
        DMatrix::from_column_slice(self.n(), self.n(), &self.covariance)
    }

    /// C = B diag(d^2) B^T, with d the axis lengths (negative rounding clamped to zero).
    fn eigen(&self) -> (DMatrix<f64>, DVector<f64>) {
        let e = SymmetricEigen::new(self.covariance());
        let d = e.eigenvalues.map(|v| v.max(0.0).sqrt());
        (e.eigenvectors, d)
    }

    /// `count` samples (lambda, or fewer when the budget ends within the generation).
    pub fn sample(&self, rng: &mut ChaCha8Rng, count: usize) -> Samples {
        let (b, d) = self.eigen();
        let n = self.n();
        let mut samples = Samples {
            points: Vec::with_capacity(count),
            steps: Vec::with_capacity(count),
            normals: Vec::with_capacity(count),
        };
        for _ in 0..count {
            let z = DVector::from_iterator(n, (0..n).map(|_| StandardNormal.sample(rng)));
            let y = &b * d.component_mul(&z);
            samples.points.push(
                self.mean
                    .iter()
                    .zip(y.iter())
                    .map(|(m, y)| m + self.sigma * y)
                    .collect(),
            );
            samples.steps.push(y.as_slice().to_vec());
            samples.normals.push(z.as_slice().to_vec());
        }
        samples
    }

    /// Moves the mean by whole periods of `period` per coordinate into `[low, low + period)`;
    /// for an objective periodic in each coordinate (mirrored at two bounds) this changes
    /// nothing but keeps the mean from drifting away.
    pub fn wrap_mean(&mut self, low: f64, period: f64) {
        for m in &mut self.mean {
            *m -= ((*m - low) / period).floor() * period;
        }
    }

    /// The update from all lambda samples and their costs; the reason the run stops, if it
    /// meets one of Hansen's termination criteria.
    pub fn update(&mut self, samples: &Samples, costs: &[f64]) -> Option<&'static str> {
        let p = Parameters::new(self.n(), self.lambda);
        let n = self.n();
        let order = rank(costs);
        let selected = &order[..p.mu()];
        let weighted = |vectors: &[Vec<f64>]| {
            selected
                .iter()
                .zip(&p.weights)
                .fold(DVector::<f64>::zeros(n), |sum, (&i, w)| {
                    sum + DVector::from_column_slice(&vectors[i]) * *w
                })
        };
        let y_w = weighted(&samples.steps);
        let z_w = weighted(&samples.normals);
        let (b, _) = self.eigen();
        for (m, y) in self.mean.iter_mut().zip(y_w.iter()) {
            *m += self.sigma * y;
        }
        // p_sigma += sqrt(c_sigma (2 - c_sigma) mu_eff) C^(-1/2) y_w, and C^(-1/2) y_w = B z_w.
        let cs = p.c_sigma;
        let gain = (cs * (2.0 - cs) * p.mu_eff).sqrt();
        for (ps, v) in self.path_sigma.iter_mut().zip((&b * z_w).iter()) {
            *ps = (1.0 - cs) * *ps + gain * v;
        }
        let ps_norm = self.path_sigma.iter().map(|v| v * v).sum::<f64>().sqrt();
        let g = self.generation() + 1;
        let h_sigma = ps_norm / (1.0 - (1.0 - cs).powf(2.0 * g as f64)).sqrt()
            < (1.4 + 2.0 / (n as f64 + 1.0)) * p.chi_n;
        let cc = p.c_c;
        let gain_c = if h_sigma {
            (cc * (2.0 - cc) * p.mu_eff).sqrt()
        } else {
            0.0
        };
        for (pc, y) in self.path_c.iter_mut().zip(y_w.iter()) {
            *pc = (1.0 - cc) * *pc + gain_c * y;
        }
        let delta = if h_sigma { 0.0 } else { cc * (2.0 - cc) };
        let mut c = self.covariance() * (1.0 + p.c_1 * delta - p.c_1 - p.c_mu);
        let pc = DVector::from_column_slice(&self.path_c);
        c += (&pc * pc.transpose()) * p.c_1;
        for (&i, w) in selected.iter().zip(&p.weights) {
            let y = DVector::from_column_slice(&samples.steps[i]);
            c += (&y * y.transpose()) * (p.c_mu * w);
        }
        self.covariance = c.as_slice().to_vec();
        self.sigma *= ((cs / p.d_sigma) * (ps_norm / p.chi_n - 1.0)).exp();
        let cost = |rank: usize| costs[order[rank - 1]];
        self.records.push(Record {
            best: cost(1),
            kth: cost(p.kth()),
            median: cost(p.lambda.div_ceil(2)),
        });
        self.stop(&p, costs)
    }

    /// The termination criteria of Hansen's `cmaes.m`.
    fn stop(&self, p: &Parameters, costs: &[f64]) -> Option<&'static str> {
        let n = self.n();
        let h = p.history();
        let g = self.records.len();
        if g >= h {
            let recent = &self.records[g - h..];
            let values = recent.iter().map(|r| r.best).chain(costs.iter().copied());
            let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            });
            if hi - lo < TOL_FUN {
                return Some("TolFun");
            }
            if recent.iter().filter(|r| r.best == r.kth).count() * 3 > h {
                return Some("EqualFunVals");
            }
        }
        let c = self.covariance();
        let tol_x = TOL_X * self.sigma0;
        if (0..n).all(|i| {
            self.sigma * c[(i, i)].sqrt() < tol_x && self.sigma * self.path_c[i].abs() < tol_x
        }) {
            return Some("TolX");
        }
        let (b, d) = self.eigen();
        let (d_min, d_max) = (d.min(), d.max());
        if self.sigma * d_max > TOL_UP_X * self.sigma0 {
            return Some("TolUpX");
        }
        if d_min <= 0.0 || (d_max / d_min).powi(2) > MAX_CONDITION {
            return Some("ConditionCov");
        }
        let axis = g % n;
        if (0..n).all(|j| self.mean[j] + 0.1 * self.sigma * d[axis] * b[(j, axis)] == self.mean[j])
        {
            return Some("NoEffectAxis");
        }
        if (0..n).any(|i| self.mean[i] + 0.2 * self.sigma * c[(i, i)].sqrt() == self.mean[i]) {
            return Some("NoEffectCoord");
        }
        // Stagnation: over the last fifth of the run (at least 120 + 30 n / lambda generations,
        // at most 20,000), the median of the newest 30% of the best costs and of the median
        // costs is no better than that of the oldest 30%.
        let window = (120 + (30 * n).div_ceil(self.lambda))
            .max(g / 5)
            .min(20_000);
        if g >= window {
            let span = &self.records[g - window..];
            let part = (window * 3).div_ceil(10);
            let median = |rs: &[Record], f: fn(&Record) -> f64| {
                let mut v: Vec<f64> = rs.iter().map(f).collect();
                v.sort_by(f64::total_cmp);
                v[v.len() / 2]
            };
            let (old, new) = (&span[..part], &span[span.len() - part..]);
            if median(new, |r| r.best) >= median(old, |r| r.best)
                && median(new, |r| r.median) >= median(old, |r| r.median)
            {
                return Some("Stagnation");
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn the_default_parameters_are_the_tutorials() {
        // Hansen's tutorial, Table 1, for n = 24: lambda = 13, mu = 6.
        let p = Parameters::new(24, default_population(24));
        assert_eq!((p.lambda, p.mu()), (13, 6));
        assert!((p.weights.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        assert!(p.weights.windows(2).all(|w| w[0] > w[1]));
        // mu_eff = 1 / sum(w^2) and c_sigma = (mu_eff + 2) / (n + mu_eff + 5), by hand.
        assert!((p.mu_eff - 3.98087).abs() < 1e-5, "{}", p.mu_eff);
        assert!((p.c_sigma - 0.181344).abs() < 1e-6, "{}", p.c_sigma);
        assert!((p.chi_n - 4.848353).abs() < 1e-6, "{}", p.chi_n);
        assert_eq!(default_population(2), 6);
        assert_eq!(default_population(3), 7);
    }

    #[test]
    fn the_step_size_shrinks_on_the_sphere_and_the_mean_converges() {
        let mut run = Run::new(vec![1.0; 8], 0.5, default_population(8));
        let mut stopped = None;
        for g in 0..2000u64 {
            let mut rng = ChaCha8Rng::seed_from_u64(g);
            let samples = run.sample(&mut rng, run.lambda());
            let costs: Vec<f64> = samples
                .points
                .iter()
                .map(|x| x.iter().map(|v| v * v).sum())
                .collect();
            stopped = run.update(&samples, &costs);
            if stopped.is_some() {
                break;
            }
        }
        let norm = run.mean.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!(norm < 1e-5, "{norm}");
        assert!(run.sigma < 1e-5, "{}", run.sigma);
        // On the sphere the function values flatten out first.
        assert_eq!(stopped, Some("TolFun"));
    }

    #[test]
    fn wrapping_the_mean_moves_it_by_whole_periods() {
        let mut run = Run::new(vec![-13.0, 0.5, 25.0], 1.0, 6);
        run.wrap_mean(-6.0, 24.0);
        assert_eq!(run.mean, vec![11.0, 0.5, 1.0]);
    }
}
