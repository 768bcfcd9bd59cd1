//! Population-based minimisers in ask/tell form: the firefly algorithm (two schedules),
//! differential evolution, random search and CMA-ES with IPOP restarts.
//!
//! Each generation draws its random numbers from a stream keyed by (seed, generation,
//! round), and every batch is evaluated as a whole, so the result does not depend on how
//! many workers evaluate a batch. The whole state serialises, so a run checkpointed at a
//! generation boundary resumes exactly.

use super::cma_es::{self, Run, Samples};
use crate::config::error::Whole;
use crate::model::Invalid;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// What to do with a coordinate that leaves the bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Boundary {
    /// Set it to the nearest bound.
    Clip,
    /// Mirror it back inside.
    Reflect,
}

/// Where candidates start and where they may go.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SearchBox {
    /// The initial population is uniform in `[init[0], init[1]]` per coordinate.
    pub init: [f64; 2],
    /// Moves are confined to `[bounds[0], bounds[1]]`.
    pub bounds: [f64; 2],
    pub boundary: Boundary,
}

impl SearchBox {
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let ordered = |b: [f64; 2]| b[0].is_finite() && b[1].is_finite() && b[0] < b[1];
        if !ordered(self.init) {
            return Err((
                "init",
                format!(
                    "must be [low, high] with low < high, finite (got {:?})",
                    self.init
                ),
            ));
        }
        if !ordered(self.bounds) {
            return Err((
                "bounds",
                format!(
                    "must be [low, high] with low < high, finite (got {:?})",
                    self.bounds
                ),
            ));
        }
        if self.init[0] < self.bounds[0] || self.init[1] > self.bounds[1] {
            return Err((
                "init",
                format!("{:?} must lie within bounds {:?}", self.init, self.bounds),
            ));
        }
        Ok(())
    }

    fn confine(&self, x: f64) -> f64 {
        let [lo, hi] = self.bounds;
        if !x.is_finite() {
            return if x > 0.0 { hi } else { lo };
        }
        match self.boundary {
            Boundary::Clip => x.clamp(lo, hi),
            Boundary::Reflect => {
                let width = hi - lo;
                let folded = (x - lo).rem_euclid(2.0 * width);
                lo + if folded > width {
                    2.0 * width - folded
                } else {
                    folded
                }
            }
        }
    }

    fn confine_all(&self, x: &mut [f64]) {
        for v in x {
            *v = self.confine(*v);
        }
    }

    fn sample_init(&self, rng: &mut ChaCha8Rng, dimension: usize) -> Vec<f64> {
        (0..dimension)
            .map(|_| rng.random_range(self.init[0]..self.init[1]))
            .collect()
    }

    fn sample_bounds(&self, rng: &mut ChaCha8Rng, dimension: usize) -> Vec<f64> {
        (0..dimension)
            .map(|_| rng.random_range(self.bounds[0]..self.bounds[1]))
            .collect()
    }
}

/// The two readings of the paper's firefly algorithm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Schedule {
    /// Yang's reference code: per generation evaluate all n, rank, then move every
    /// firefly toward each brighter one of the ranked population.
    Yang,
    /// The paper's Steps 6-14: pairwise moves toward brighter fireflies, each move
    /// evaluated; a firefly that no other outshines makes a random move, kept only if better.
    Paper,
}

/// Algorithm and its settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Algorithm {
    Firefly {
        schedule: Schedule,
        /// Light absorption: attraction falls off as exp(-gamma r^2).
        #[serde(default = "default_gamma")]
        gamma: f64,
        /// Random-step size, relative to the width of the init box.
        #[serde(default = "default_alpha")]
        alpha: f64,
        /// Attraction at distance zero (default: 1 for yang, 0.2 for paper).
        beta0: Option<f64>,
        /// Attraction floor (default: 0.2 for yang, as in Yang's code; 0 for paper).
        beta_min: Option<f64>,
        /// Shrink alpha each generation so it reaches 1e-4/0.9 of its start at the end
        /// (default: true for yang, false for paper).
        alpha_decay: Option<bool>,
    },
    /// DE/rand/1/bin.
    DifferentialEvolution {
        #[serde(default = "default_de_weight")]
        weight: f64,
        #[serde(default = "default_de_crossover")]
        crossover: f64,
    },
    /// Uniform samples over the bounds.
    Random,
    /// CMA-ES with IPOP restarts; the budget is population x generations evaluations.
    CmaEs {
        /// Initial step size, relative to the width of the init box.
        #[serde(default = "default_sigma0")]
        sigma0: f64,
        /// Lambda of the first run (default 4 + floor(3 ln n)); doubles at every restart.
        population: Option<usize>,
    },
}

fn default_gamma() -> f64 {
    1.0
}
fn default_alpha() -> f64 {
    0.5
}
fn default_de_weight() -> f64 {
    0.5
}
fn default_de_crossover() -> f64 {
    0.9
}
fn default_sigma0() -> f64 {
    0.3
}

/// Candidates a generation may have (CMA-ES: its first run's).
pub const POPULATION: Whole = Whole::new(4, 10_000);

/// Restarts after which the CMA-ES population stops doubling (512 x its first lambda).
const MAX_DOUBLINGS: usize = 9;

impl Default for Algorithm {
    fn default() -> Self {
        Algorithm::Firefly {
            schedule: Schedule::Yang,
            gamma: default_gamma(),
            alpha: default_alpha(),
            beta0: None,
            beta_min: None,
            alpha_decay: None,
        }
    }
}

/// Firefly settings with the per-schedule defaults filled in.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct Firefly {
    schedule: Schedule,
    gamma: f64,
    beta0: f64,
    beta_min: f64,
    alpha_decay: bool,
}

impl Firefly {
    fn beta(&self, a: &[f64], b: &[f64]) -> f64 {
        let r2: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
        (self.beta0 - self.beta_min) * (-self.gamma * r2).exp() + self.beta_min
    }
}

impl Algorithm {
    /// Differential evolution with its usual settings.
    pub const DE_DEFAULT: Algorithm = Algorithm::DifferentialEvolution {
        weight: 0.5,
        crossover: 0.9,
    };

    /// CMA-ES with Hansen's defaults and a step of 0.3 x the init box's width.
    pub const CMA_ES_DEFAULT: Algorithm = Algorithm::CmaEs {
        sigma0: 0.3,
        population: None,
    };

    pub fn name(&self) -> String {
        match self {
            Algorithm::Firefly { schedule, .. } => match schedule {
                Schedule::Yang => "firefly-yang".into(),
                Schedule::Paper => "firefly-paper".into(),
            },
            Algorithm::DifferentialEvolution { .. } => "differential-evolution".into(),
            Algorithm::Random => "random".into(),
            Algorithm::CmaEs { .. } => "cma-es".into(),
        }
    }

    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let check = |key: &'static str, v: f64, ok: bool| {
            if v.is_finite() && ok {
                Ok(())
            } else {
                Err((key, format!("out of range (got {v})")))
            }
        };
        match *self {
            Algorithm::Firefly {
                gamma,
                alpha,
                beta0,
                beta_min,
                ..
            } => {
                check("gamma", gamma, gamma >= 0.0)?;
                check("alpha", alpha, alpha >= 0.0)?;
                if let Some(b) = beta0 {
                    check("beta0", b, (0.0..=1.0).contains(&b))?;
                }
                if let Some(b) = beta_min {
                    check("beta_min", b, (0.0..=1.0).contains(&b))?;
                }
                Ok(())
            }
            Algorithm::DifferentialEvolution { weight, crossover } => {
                check("weight", weight, weight > 0.0 && weight <= 2.0)?;
                check("crossover", crossover, (0.0..=1.0).contains(&crossover))
            }
            Algorithm::Random => Ok(()),
            Algorithm::CmaEs { sigma0, population } => {
                check("sigma0", sigma0, sigma0 > 0.0)?;
                match population {
                    Some(p) => POPULATION
                        .check(p as u64)
                        .map(|_| ())
                        .map_err(|problem| ("population", problem)),
                    None => Ok(()),
                }
            }
        }
    }

    fn firefly(&self) -> Option<Firefly> {
        let Algorithm::Firefly {
            schedule,
            gamma,
            beta0,
            beta_min,
            alpha_decay,
            ..
        } = *self
        else {
            return None;
        };
        let yang = schedule == Schedule::Yang;
        Some(Firefly {
            schedule,
            gamma,
            beta0: beta0.unwrap_or(if yang { 1.0 } else { 0.2 }),
            beta_min: beta_min.unwrap_or(if yang { 0.2 } else { 0.0 }),
            alpha_decay: alpha_decay.unwrap_or(yang),
        })
    }
}

/// What the asked batch was for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
enum Pending {
    /// Nothing asked; the next ask starts a generation.
    Nothing,
    /// The whole population (initial, Yang's, random).
    Population(Vec<Vec<f64>>),
    /// DE trials, one per member.
    Trials(Vec<Vec<f64>>),
    /// Paper schedule: moves of these fireflies toward firefly `round`.
    Moves {
        round: usize,
        movers: Vec<usize>,
        positions: Vec<Vec<f64>>,
    },
    /// Paper schedule: random moves of the fireflies no one outshone.
    RandomMoves {
        movers: Vec<usize>,
        positions: Vec<Vec<f64>>,
    },
    /// CMA-ES: a generation's samples and the candidates they map to in the box.
    Samples {
        samples: Samples,
        candidates: Vec<Vec<f64>>,
    },
}

/// A CMA-ES run that met a termination criterion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FinishedRun {
    pub population: usize,
    /// The optimiser's generation at which it stopped.
    pub generation: usize,
    /// The criterion it met (Hansen's name: TolFun, TolX, Stagnation, ConditionCov, ...).
    pub reason: String,
}

/// CMA-ES across restarts.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
struct Restarts {
    /// The current run; none until the next generation starts one.
    run: Option<Run>,
    finished: Vec<FinishedRun>,
}

/// One finished generation, for the history.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GenerationSummary {
    pub generation: usize,
    pub evaluations: u64,
    pub best: f64,
    pub mean: f64,
}

/// What a run searches, how, and for how long.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    pub algorithm: Algorithm,
    pub space: SearchBox,
    pub dimension: usize,
    pub population_size: usize,
    pub generations: usize,
    pub seed: u64,
}

/// The minimiser's complete state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Optimizer {
    settings: Settings,
    /// Candidates placed in the initial population before the random ones.
    start: Vec<Vec<f64>>,
    generation: usize,
    evaluations: u64,
    population: Vec<Vec<f64>>,
    cost: Vec<f64>,
    alpha: f64,
    best: Option<(Vec<f64>, f64)>,
    pending: Pending,
    /// Paper schedule, within a generation: positions and costs at its start, and who moved.
    snapshot: Vec<(Vec<f64>, f64)>,
    moved: Vec<bool>,
    /// CMA-ES only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    restarts: Option<Restarts>,
}

/// Ranks `NaN` as worst.
fn cost_key(c: f64) -> f64 {
    if c.is_nan() {
        f64::INFINITY
    } else {
        c
    }
}

impl Optimizer {
    /// `start` candidates (at most the population size, each of length `dimension`)
    /// replace the first random members of the initial population.
    pub fn new(settings: Settings, start: Vec<Vec<f64>>) -> Result<Optimizer, Invalid> {
        let Settings {
            algorithm,
            space,
            dimension,
            population_size,
            generations,
            ..
        } = settings;
        algorithm
            .validate()
            .map_err(|(k, p)| Invalid(format!("{k}: {p}")))?;
        space
            .validate()
            .map_err(|(k, p)| Invalid(format!("{k}: {p}")))?;
        if dimension == 0 || population_size < 4 || generations == 0 {
            return Err(Invalid(format!(
                "need dimension >= 1, population >= 4 and generations >= 1 (got {dimension}, {population_size}, {generations})"
            )));
        }
        if start.len() > population_size || start.iter().any(|s| s.len() != dimension) {
            return Err(Invalid(format!(
                "start: at most {population_size} candidates of {dimension} values each"
            )));
        }
        let alpha = match algorithm {
            Algorithm::Firefly { alpha, .. } => alpha,
            _ => 0.0,
        };
        Ok(Optimizer {
            settings,
            start,
            generation: 0,
            evaluations: 0,
            population: Vec::new(),
            cost: Vec::new(),
            alpha,
            best: None,
            pending: Pending::Nothing,
            snapshot: Vec::new(),
            moved: Vec::new(),
            restarts: matches!(algorithm, Algorithm::CmaEs { .. }).then(Restarts::default),
        })
    }

    fn rng(&self, round: usize) -> ChaCha8Rng {
        let mut key = [0u8; 32];
        key[..8].copy_from_slice(&self.settings.seed.to_le_bytes());
        key[8..16].copy_from_slice(&(self.generation as u64).to_le_bytes());
        key[16..24].copy_from_slice(&(round as u64).to_le_bytes());
        ChaCha8Rng::from_seed(key)
    }

    /// Generations finished so far.
    pub fn generation(&self) -> usize {
        self.generation
    }

    pub fn evaluations(&self) -> u64 {
        self.evaluations
    }

    pub fn algorithm(&self) -> &Algorithm {
        &self.settings.algorithm
    }

    /// The best candidate seen and its cost.
    pub fn best(&self) -> Option<(&[f64], f64)> {
        self.best.as_ref().map(|(x, c)| (x.as_slice(), *c))
    }

    pub fn is_done(&self) -> bool {
        match self.restarts {
            Some(_) => self.evaluations >= self.budget(),
            None => self.generation >= self.settings.generations,
        }
    }

    /// Population x generations: CMA-ES's budget, and the others' when every generation
    /// evaluates the population once.
    fn budget(&self) -> u64 {
        self.settings.population_size as u64 * self.settings.generations as u64
    }

    /// How far the run is: done, total and the unit (generations; evaluations for CMA-ES,
    /// whose generations grow with its restarts).
    pub fn progress(&self) -> (u64, u64, &'static str) {
        match self.restarts {
            Some(_) => (self.evaluations, self.budget(), "evaluations"),
            None => (
                self.generation as u64,
                self.settings.generations as u64,
                "generation",
            ),
        }
    }

    /// CMA-ES: the runs that stopped, oldest first (empty for the other algorithms).
    pub fn finished_runs(&self) -> &[FinishedRun] {
        self.restarts.as_ref().map_or(&[], |r| &r.finished)
    }

    /// CMA-ES: the current run's population, if a run is under way.
    pub fn cma_population(&self) -> Option<usize> {
        self.restarts
            .as_ref()
            .and_then(|r| r.run.as_ref())
            .map(Run::lambda)
    }

    /// True between generations: the state a checkpoint holds.
    pub fn at_generation_boundary(&self) -> bool {
        self.pending == Pending::Nothing
    }

    fn initial_population(&self) -> Vec<Vec<f64>> {
        let mut rng = self.rng(0);
        let mut population = self.start.clone();
        while population.len() < self.settings.population_size {
            population.push(
                self.settings
                    .space
                    .sample_init(&mut rng, self.settings.dimension),
            );
        }
        for x in &mut population {
            self.settings.space.confine_all(x);
        }
        population
    }

    /// Per candidate of the asked batch, the cost above which its exact cost does not matter:
    /// a trial that challenges one member replaces it only if it is no worse, so past that
    /// member's cost it has lost. Infinite where every cost is ranked.
    pub fn bounds(&self) -> Vec<f64> {
        match &self.pending {
            Pending::Trials(trials) => self
                .cost
                .iter()
                .take(trials.len())
                .map(|&c| cost_key(c))
                .collect(),
            Pending::RandomMoves { movers, .. } => {
                movers.iter().map(|&i| cost_key(self.cost[i])).collect()
            }
            Pending::Population(p) | Pending::Samples { candidates: p, .. } => {
                vec![f64::INFINITY; p.len()]
            }
            Pending::Moves { positions, .. } => vec![f64::INFINITY; positions.len()],
            Pending::Nothing => Vec::new(),
        }
    }

    /// The next batch to evaluate, or `None` when the run is over.
    pub fn ask(&mut self) -> Option<Vec<Vec<f64>>> {
        if self.is_done() {
            return None;
        }
        if self.pending == Pending::Nothing {
            self.pending = self.begin_generation();
        }
        // The paper schedule may have rounds with no movers; skip them.
        while let Pending::Moves { movers, .. } = &self.pending {
            if !movers.is_empty() {
                break;
            }
            self.pending = self.next_round();
        }
        Some(match &self.pending {
            Pending::Population(p) | Pending::Trials(p) => p.clone(),
            Pending::Moves { positions, .. } | Pending::RandomMoves { positions, .. } => {
                positions.clone()
            }
            Pending::Samples { candidates, .. } => candidates.clone(),
            Pending::Nothing => unreachable!("a generation always asks for a batch"),
        })
    }

    fn begin_generation(&mut self) -> Pending {
        match self.settings.algorithm {
            Algorithm::CmaEs { sigma0, population } => self.cma_generation(sigma0, population),
            _ if self.population.is_empty() => Pending::Population(self.initial_population()),
            Algorithm::Random => {
                let mut rng = self.rng(0);
                Pending::Population(
                    (0..self.settings.population_size)
                        .map(|_| {
                            self.settings
                                .space
                                .sample_bounds(&mut rng, self.settings.dimension)
                        })
                        .collect(),
                )
            }
            Algorithm::DifferentialEvolution { weight, crossover } => {
                Pending::Trials(self.de_trials(weight, crossover))
            }
            Algorithm::Firefly { .. } => {
                let firefly = self.settings.algorithm.firefly().expect("firefly settings");
                match firefly.schedule {
                    // Yang's loop moves right after ranking, inside `tell`; here it
                    // evaluates the moved population.
                    Schedule::Yang => Pending::Population(self.population.clone()),
                    Schedule::Paper => {
                        self.snapshot = self
                            .population
                            .iter()
                            .cloned()
                            .zip(self.cost.iter().copied())
                            .collect();
                        self.moved = vec![false; self.settings.population_size];
                        self.paper_round(0)
                    }
                }
            }
        }
    }

    /// The next CMA-ES generation's samples, starting a run first if none is under way: run k
    /// is centred on the k-th start candidate, or else on a uniform point of the init box.
    fn cma_generation(&mut self, sigma0: f64, population: Option<usize>) -> Pending {
        let Settings {
            space, dimension, ..
        } = self.settings;
        let restarts = self.restarts.as_ref().expect("CMA-ES keeps its restarts");
        if restarts.run.is_none() {
            let k = restarts.finished.len();
            let mut mean = match self.start.get(k) {
                Some(x) => x.clone(),
                None => space.sample_init(&mut self.rng(1), dimension),
            };
            space.confine_all(&mut mean);
            let lambda0 = population.unwrap_or_else(|| cma_es::default_population(dimension));
            let run = Run::new(
                mean,
                sigma0 * self.step_scale(),
                lambda0 << k.min(MAX_DOUBLINGS),
            );
            self.restarts
                .as_mut()
                .expect("CMA-ES keeps its restarts")
                .run = Some(run);
        }
        let run = self
            .restarts
            .as_ref()
            .and_then(|r| r.run.as_ref())
            .expect("a run under way");
        let left = self.budget().saturating_sub(self.evaluations);
        let count = (run.lambda() as u64).min(left) as usize;
        let samples = run.sample(&mut self.rng(0), count);
        let candidates = samples
            .points
            .iter()
            .map(|x| {
                let mut x = x.clone();
                space.confine_all(&mut x);
                x
            })
            .collect();
        Pending::Samples {
            samples,
            candidates,
        }
    }

    /// CMA-ES: updates the run from a whole generation's costs (a generation cut short by the
    /// budget ends the search), and ends the run if it meets a termination criterion.
    fn cma_tell(&mut self, samples: &Samples, costs: &[f64]) {
        let space = self.settings.space;
        let generation = self.generation + 1;
        let restarts = self.restarts.as_mut().expect("CMA-ES keeps its restarts");
        let run = restarts.run.as_mut().expect("a run asked for this batch");
        if costs.len() < run.lambda() {
            return;
        }
        let stopped = run.update(samples, costs);
        if space.boundary == Boundary::Reflect {
            // Mirrored at both bounds, the objective repeats every two box widths.
            let [lo, hi] = space.bounds;
            let width = hi - lo;
            run.wrap_mean(lo - width / 2.0, 2.0 * width);
        }
        if let Some(reason) = stopped {
            restarts.finished.push(FinishedRun {
                population: run.lambda(),
                generation,
                reason: reason.to_string(),
            });
            restarts.run = None;
        }
    }

    fn de_trials(&self, weight: f64, crossover: f64) -> Vec<Vec<f64>> {
        let mut rng = self.rng(0);
        let n = self.settings.population_size;
        (0..n)
            .map(|i| {
                let mut pick = |avoid: &[usize]| loop {
                    let k = rng.random_range(0..n);
                    if !avoid.contains(&k) {
                        break k;
                    }
                };
                let a = pick(&[i]);
                let b = pick(&[i, a]);
                let c = pick(&[i, a, b]);
                let forced = rng.random_range(0..self.settings.dimension);
                let mut trial = self.population[i].clone();
                for (d, t) in trial.iter_mut().enumerate() {
                    if d == forced || rng.random::<f64>() < crossover {
                        *t = self.population[a][d]
                            + weight * (self.population[b][d] - self.population[c][d]);
                    }
                }
                self.settings.space.confine_all(&mut trial);
                trial
            })
            .collect()
    }

    /// Random-step scale: the init box's width, as in Yang's code.
    fn step_scale(&self) -> f64 {
        self.settings.space.init[1] - self.settings.space.init[0]
    }

    /// Paper schedule, round `round`: every firefly the snapshot's firefly `round`
    /// outshines moves toward it.
    fn paper_round(&self, round: usize) -> Pending {
        if round == self.settings.population_size {
            return self.paper_random_moves();
        }
        let firefly = self.settings.algorithm.firefly().expect("firefly settings");
        let mut rng = self.rng(round + 1);
        let (target, target_cost) = &self.snapshot[round];
        let mut movers = Vec::new();
        let mut positions = Vec::new();
        for i in 0..self.settings.population_size {
            if i == round || cost_key(*target_cost) >= cost_key(self.cost[i]) {
                continue;
            }
            let x = &self.population[i];
            let beta = firefly.beta(x, target);
            let mut moved: Vec<f64> = x
                .iter()
                .zip(target)
                .map(|(xi, ti)| {
                    xi + beta * (ti - xi)
                        + self.alpha * (rng.random::<f64>() - 0.5) * self.step_scale()
                })
                .collect();
            self.settings.space.confine_all(&mut moved);
            movers.push(i);
            positions.push(moved);
        }
        Pending::Moves {
            round,
            movers,
            positions,
        }
    }

    fn paper_random_moves(&self) -> Pending {
        let mut rng = self.rng(self.settings.population_size + 1);
        let movers: Vec<usize> = (0..self.settings.population_size)
            .filter(|&i| !self.moved[i])
            .collect();
        let positions = movers
            .iter()
            .map(|&i| {
                let mut x: Vec<f64> = self.population[i]
                    .iter()
                    .map(|v| v + self.alpha * (rng.random::<f64>() - 0.5) * self.step_scale())
                    .collect();
                self.settings.space.confine_all(&mut x);
                x
            })
            .collect();
        Pending::RandomMoves { movers, positions }
    }

    fn next_round(&self) -> Pending {
        match &self.pending {
            Pending::Moves { round, .. } => self.paper_round(round + 1),
            _ => unreachable!("rounds follow rounds"),
        }
    }

    fn note(&mut self, x: &[f64], cost: f64) {
        self.evaluations += 1;
        let better = match &self.best {
            None => true,
            Some((_, best)) => cost_key(cost) < cost_key(*best),
        };
        if better {
            self.best = Some((x.to_vec(), cost));
        }
    }

    /// Hands back the costs of the last batch, in order. Returns the generation's
    /// summary when this batch finished a generation.
    pub fn tell(&mut self, costs: &[f64]) -> Result<Option<GenerationSummary>, Invalid> {
        let pending = std::mem::replace(&mut self.pending, Pending::Nothing);
        let asked = match &pending {
            Pending::Population(p) | Pending::Trials(p) => p.len(),
            Pending::Moves { positions, .. } | Pending::RandomMoves { positions, .. } => {
                positions.len()
            }
            Pending::Samples { candidates, .. } => candidates.len(),
            Pending::Nothing => 0,
        };
        if costs.len() != asked || asked == 0 {
            self.pending = pending;
            return Err(Invalid(format!(
                "tell: expected {asked} costs, got {}",
                costs.len()
            )));
        }
        match pending {
            Pending::Population(batch) => {
                for (x, &c) in batch.iter().zip(costs) {
                    self.note(x, c);
                }
                self.population = batch;
                self.cost = costs.to_vec();
                if let Some(firefly) = self.settings.algorithm.firefly() {
                    if firefly.schedule == Schedule::Yang {
                        self.yang_move(firefly);
                    }
                }
            }
            Pending::Trials(trials) => {
                for (i, (x, &c)) in trials.into_iter().zip(costs).enumerate() {
                    self.note(&x, c);
                    if cost_key(c) <= cost_key(self.cost[i]) {
                        self.population[i] = x;
                        self.cost[i] = c;
                    }
                }
            }
            Pending::Moves {
                round,
                movers,
                positions,
            } => {
                for ((i, x), &c) in movers.into_iter().zip(positions).zip(costs) {
                    self.note(&x, c);
                    self.population[i] = x;
                    self.cost[i] = c;
                    self.moved[i] = true;
                }
                self.pending = self.paper_round(round + 1);
                return Ok(None);
            }
            Pending::RandomMoves { movers, positions } => {
                for ((i, x), &c) in movers.into_iter().zip(positions).zip(costs) {
                    self.note(&x, c);
                    if cost_key(c) < cost_key(self.cost[i]) {
                        self.population[i] = x;
                        self.cost[i] = c;
                    }
                }
            }
            Pending::Samples {
                samples,
                candidates,
            } => {
                for (x, &c) in candidates.iter().zip(costs) {
                    self.note(x, c);
                }
                self.cma_tell(&samples, costs);
                self.population = candidates;
                self.cost = costs.to_vec();
            }
            Pending::Nothing => unreachable!("checked above"),
        }
        Ok(Some(self.finish_generation()))
    }

    fn finish_generation(&mut self) -> GenerationSummary {
        if let Some(firefly) = self.settings.algorithm.firefly() {
            if firefly.alpha_decay {
                let delta = 1.0 - (1e-4f64 / 0.9).powf(1.0 / self.settings.generations as f64);
                self.alpha *= 1.0 - delta;
            }
        }
        self.snapshot.clear();
        self.moved.clear();
        self.generation += 1;
        let finite: Vec<f64> = self
            .cost
            .iter()
            .copied()
            .filter(|c| c.is_finite())
            .collect();
        GenerationSummary {
            generation: self.generation,
            evaluations: self.evaluations,
            best: self.best.as_ref().map_or(f64::INFINITY, |b| b.1),
            mean: if finite.is_empty() {
                f64::INFINITY
            } else {
                finite.iter().sum::<f64>() / finite.len() as f64
            },
        }
    }

    /// Yang's `ffa_move`: rank, then move each firefly toward every brighter one of the
    /// ranked population (positions update in place, as in the reference code).
    fn yang_move(&mut self, firefly: Firefly) {
        let mut order: Vec<usize> = (0..self.settings.population_size).collect();
        order.sort_by(|&a, &b| cost_key(self.cost[a]).total_cmp(&cost_key(self.cost[b])));
        let ranked: Vec<Vec<f64>> = order.iter().map(|&i| self.population[i].clone()).collect();
        let ranked_cost: Vec<f64> = order.iter().map(|&i| self.cost[i]).collect();
        let mut rng = self.rng(1);
        let scale = self.step_scale();
        let mut moved = ranked.clone();
        for i in 0..self.settings.population_size {
            for j in 0..self.settings.population_size {
                if cost_key(ranked_cost[i]) <= cost_key(ranked_cost[j]) {
                    continue;
                }
                let beta = firefly.beta(&moved[i], &ranked[j]);
                for (d, x) in moved[i].iter_mut().enumerate() {
                    *x = *x * (1.0 - beta)
                        + ranked[j][d] * beta
                        + self.alpha * (rng.random::<f64>() - 0.5) * scale;
                }
            }
            self.settings.space.confine_all(&mut moved[i]);
        }
        self.population = moved;
        self.cost = ranked_cost;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    type TestFunction = fn(&[f64]) -> f64;

    fn rosenbrock(x: &[f64]) -> f64 {
        x.windows(2)
            .map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2))
            .sum()
    }

    fn rastrigin(x: &[f64]) -> f64 {
        10.0 * x.len() as f64
            + x.iter()
                .map(|v| v * v - 10.0 * (2.0 * std::f64::consts::PI * v).cos())
                .sum::<f64>()
    }

    /// The sphere around (10, ..., 10): outside the boxes below, its best point in them is
    /// the corner (5, ..., 5), at cost 24 x 25.
    fn far_sphere(x: &[f64]) -> f64 {
        x.iter().map(|v| (v - 10.0).powi(2)).sum()
    }

    /// A 24-dimensional run in the box `[-r, r]` (both init and bounds), with
    /// `population x generations` evaluations.
    fn optimizer(
        algorithm: Algorithm,
        r: f64,
        boundary: Boundary,
        (population_size, generations): (usize, usize),
        seed: u64,
    ) -> Optimizer {
        let settings = Settings {
            algorithm,
            space: SearchBox {
                init: [-r, r],
                bounds: [-r, r],
                boundary,
            },
            dimension: 24,
            population_size,
            generations,
            seed,
        };
        Optimizer::new(settings, Vec::new()).unwrap()
    }

    /// Runs `opt` to its end (or to generation `until`) on `f`; the batches it asked.
    fn drive(opt: &mut Optimizer, f: TestFunction, until: usize) -> Vec<Vec<Vec<f64>>> {
        let mut asked = Vec::new();
        while opt.generation() < until {
            let Some(batch) = opt.ask() else { break };
            let costs: Vec<f64> = batch.iter().map(|x| f(x)).collect();
            opt.tell(&costs).unwrap();
            asked.push(batch);
        }
        asked
    }

    fn best_of(
        algorithm: Algorithm,
        f: TestFunction,
        r: f64,
        budget: (usize, usize),
        seed: u64,
    ) -> f64 {
        let mut opt = optimizer(algorithm, r, Boundary::Reflect, budget, seed);
        drive(&mut opt, f, usize::MAX);
        assert_eq!(opt.evaluations(), (budget.0 * budget.1) as u64);
        opt.best().unwrap().1
    }

    /// (worst, best) over seeds 1 to 3.
    fn spread(algorithm: Algorithm, f: TestFunction, r: f64, budget: (usize, usize)) -> (f64, f64) {
        (1..=3)
            .map(|seed| best_of(algorithm, f, r, budget, seed))
            .fold((f64::NEG_INFINITY, f64::INFINITY), |(w, b), c| {
                (w.max(c), b.min(c))
            })
    }

    #[test]
    fn cma_es_solves_rosenbrock_in_24_dimensions_and_beats_de_on_the_same_budget() {
        // 50,000 evaluations (20 x 2500); the first run meets TolFun after 32,000-35,000
        // (seeds 1-3), at 1e-15, without a restart. DE ends at 47 at best.
        let budget = (20, 2500);
        let (cma_worst, _) = spread(Algorithm::CMA_ES_DEFAULT, rosenbrock, 5.0, budget);
        let (_, de_best) = spread(Algorithm::DE_DEFAULT, rosenbrock, 5.0, budget);
        println!("rosenbrock-24: cma-es worst {cma_worst:.3e}, de best {de_best:.3e}");
        assert!(cma_worst < 1e-6, "{cma_worst}");
        assert!(de_best > 1e3 * cma_worst, "{de_best}");
    }

    #[test]
    fn cma_es_with_ipop_restarts_beats_de_on_rastrigin_in_24_dimensions() {
        // 200,000 evaluations (20 x 10,000): five restarts, up to lambda = 416, end within a
        // few unit local minima of the optimum (1-4 on seeds 1-3); DE ends at 12-40.
        let budget = (20, 10_000);
        let (cma_worst, _) = spread(Algorithm::CMA_ES_DEFAULT, rastrigin, 5.12, budget);
        let (_, de_best) = spread(Algorithm::DE_DEFAULT, rastrigin, 5.12, budget);
        println!("rastrigin-24: cma-es worst {cma_worst:.3e}, de best {de_best:.3e}");
        assert!(cma_worst <= 5.0, "{cma_worst}");
        assert!(cma_worst < de_best, "{cma_worst} vs {de_best}");
    }

    #[test]
    fn a_stalled_run_restarts_with_twice_the_population() {
        // On Rastrigin the first run settles in a local minimum and meets a termination
        // criterion long before the budget ends.
        let mut opt = optimizer(
            Algorithm::CMA_ES_DEFAULT,
            5.12,
            Boundary::Reflect,
            (20, 1000),
            1,
        );
        let sizes: Vec<usize> = drive(&mut opt, rastrigin, usize::MAX)
            .iter()
            .map(Vec::len)
            .collect();
        let runs = opt.finished_runs();
        assert!(!runs.is_empty(), "no restart");
        assert_eq!(runs[0].population, 13);
        let first = runs[0].generation;
        assert!(sizes[..first].iter().all(|&n| n == 13), "{sizes:?}");
        assert_eq!(sizes[first], 26);
        for pair in runs.windows(2) {
            assert_eq!(pair[1].population, 2 * pair[0].population);
        }
        assert_eq!(opt.cma_population(), Some(13 << runs.len()));
        assert_eq!(sizes.iter().sum::<usize>(), 20_000);
    }

    #[test]
    fn the_budget_ends_within_a_generation() {
        let mut opt = optimizer(Algorithm::CMA_ES_DEFAULT, 1.0, Boundary::Clip, (20, 3), 1);
        let sizes: Vec<usize> = drive(&mut opt, rosenbrock, usize::MAX)
            .iter()
            .map(Vec::len)
            .collect();
        assert_eq!(sizes, [13, 13, 13, 13, 8]);
        assert!(opt.is_done());
        assert_eq!(opt.ask(), None);
    }

    #[test]
    fn the_same_seed_asks_the_same_candidates_bit_for_bit() {
        let run = |seed| {
            let mut opt = optimizer(
                Algorithm::CMA_ES_DEFAULT,
                5.12,
                Boundary::Reflect,
                (20, 1000),
                seed,
            );
            let asked: Vec<Vec<u64>> = drive(&mut opt, rastrigin, usize::MAX)
                .iter()
                .flatten()
                .map(|x| x.iter().map(|v| v.to_bits()).collect())
                .collect();
            (asked, opt.finished_runs().len())
        };
        let (a, restarts) = run(7);
        assert!(restarts > 0, "the comparison spans a restart");
        assert_eq!(a, run(7).0);
        assert_ne!(a[0], run(8).0[0]);
    }

    #[test]
    fn every_candidate_lies_in_the_box_with_the_optimum_outside_it() {
        for boundary in [Boundary::Reflect, Boundary::Clip] {
            let mut opt = optimizer(Algorithm::CMA_ES_DEFAULT, 5.0, boundary, (20, 300), 3);
            let asked = drive(&mut opt, far_sphere, usize::MAX);
            assert!(asked
                .iter()
                .flatten()
                .flatten()
                .all(|v| (-5.0..=5.0).contains(v)));
            let (best, cost) = opt.best().unwrap();
            println!("{boundary:?}: {cost} at {:?}", &best[..3]);
            assert!(
                best.iter().all(|&v| v > 5.0 - 1e-6),
                "{boundary:?}: {best:?}"
            );
            assert!(cost - 600.0 < 1e-4, "{boundary:?}: {cost}");
        }
    }

    #[test]
    fn a_run_resumed_from_its_serialised_state_equals_the_uninterrupted_one() {
        let settings = || {
            optimizer(
                Algorithm::CMA_ES_DEFAULT,
                5.12,
                Boundary::Reflect,
                (20, 1000),
                2,
            )
        };
        let mut whole = settings();
        drive(&mut whole, rastrigin, usize::MAX);
        let first_restart = whole.finished_runs()[0].generation;
        // Once within the first run, once right after the first restart.
        for split in [first_restart / 2, first_restart + 1] {
            let mut part = settings();
            drive(&mut part, rastrigin, split);
            assert!(part.at_generation_boundary());
            let text = serde_json::to_string(&part).unwrap();
            let mut resumed: Optimizer = serde_json::from_str(&text).unwrap();
            drive(&mut resumed, rastrigin, usize::MAX);
            assert_eq!(resumed, whole, "split at generation {split}");
            assert_eq!(
                resumed.best().unwrap().1.to_bits(),
                whole.best().unwrap().1.to_bits()
            );
        }
    }
}
