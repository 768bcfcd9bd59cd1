//! Interval type-2 fuzzy sets and systems.

pub mod reduce;
pub mod sets;
pub mod system;

pub use reduce::{Reduced, TypeReducer};
pub use sets::{Interval, It2Set};
pub use system::{
    diagonal_rules, table_i_rules, FisOutput, FisSpec, It2Fis, Rule, TNorm, WarmStart, TABLE_I,
};

use crate::model::Invalid;
use serde::{Deserialize, Serialize};

/// Shape of the seven sets NB..PB.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SetShape {
    GaussianUncertainCentre,
    GaussianUncertainWidth,
    Triangular,
    Trapezoidal,
}

/// Which rules of Table I the blocks use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RuleBase {
    /// The 7 main-diagonal rules (the paper's choice).
    Diagonal,
    /// All 49 rules of Table I.
    TableI,
}

/// Points the output universe may be cut into.
pub const GRID_POINTS: std::ops::RangeInclusive<u64> = 2..=100_000;

/// Options of the controller's fuzzy blocks; the defaults are the reconstruction's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FisConfig {
    pub shape: SetShape,
    /// Gaussian width (0.1415: neighbouring type-1 sets cross at 0.5).
    pub sigma: f64,
    /// Half-width of the centre interval of `gaussian-uncertain-centre` sets; 0 is type-1.
    pub centre_spread: f64,
    /// Half-width of the sigma interval of `gaussian-uncertain-width` sets; 0 is type-1.
    pub sigma_spread: f64,
    /// How far the lower set of `triangular` and `trapezoidal` sets shrinks towards the top;
    /// 0 is type-1.
    pub triangle_shrink: f64,
    /// Height of the lower set of `triangular` and `trapezoidal` sets.
    pub triangle_lower_height: f64,
    /// Width of the flat top of `trapezoidal` sets, in [0, 2/3) (0 is a triangle).
    pub trapezoid_plateau: f64,
    pub rules: RuleBase,
    pub tnorm: TNorm,
    pub reducer: TypeReducer,
    /// Points of the discretised output universe [-1, 1].
    pub grid_points: usize,
}

impl Default for FisConfig {
    fn default() -> Self {
        FisConfig {
            shape: SetShape::GaussianUncertainCentre,
            sigma: 0.1415,
            centre_spread: 0.1,
            sigma_spread: 0.03,
            triangle_shrink: 0.3,
            triangle_lower_height: 1.0,
            trapezoid_plateau: 0.1,
            rules: RuleBase::Diagonal,
            tnorm: TNorm::Min,
            reducer: TypeReducer::CentroidKm,
            grid_points: 101,
        }
    }
}

impl FisConfig {
    /// The seven sets on [-1, 1] with centres `-1 + i/3`.
    pub fn sets(&self) -> Vec<It2Set> {
        (0..7)
            .map(|i| {
                let c = -1.0 + i as f64 / 3.0;
                match self.shape {
                    SetShape::GaussianUncertainCentre => It2Set::GaussianUncertainCentre {
                        centre_low: c - self.centre_spread,
                        centre_high: c + self.centre_spread,
                        sigma: self.sigma,
                    },
                    SetShape::GaussianUncertainWidth => It2Set::GaussianUncertainWidth {
                        centre: c,
                        sigma_low: self.sigma - self.sigma_spread,
                        sigma_high: self.sigma + self.sigma_spread,
                    },
                    SetShape::Triangular => It2Set::Triangular {
                        left: c - 1.0 / 3.0,
                        peak: c,
                        right: c + 1.0 / 3.0,
                        shrink: self.triangle_shrink,
                        lower_height: self.triangle_lower_height,
                    },
                    SetShape::Trapezoidal => It2Set::Trapezoidal {
                        left: c - 1.0 / 3.0,
                        left_top: c - 0.5 * self.trapezoid_plateau,
                        right_top: c + 0.5 * self.trapezoid_plateau,
                        right: c + 1.0 / 3.0,
                        shrink: self.triangle_shrink,
                        lower_height: self.triangle_lower_height,
                    },
                }
            })
            .collect()
    }

    pub fn spec(&self) -> FisSpec {
        FisSpec {
            input_sets: self.sets(),
            output_sets: self.sets(),
            rules: match self.rules {
                RuleBase::Diagonal => diagonal_rules(),
                RuleBase::TableI => table_i_rules(),
            },
            tnorm: self.tnorm,
            reducer: self.reducer,
            universe: (-1.0, 1.0),
            grid_points: self.grid_points,
        }
    }

    pub fn build(&self) -> Result<It2Fis, Invalid> {
        if !(0.0..2.0 / 3.0).contains(&self.trapezoid_plateau) {
            return Err(Invalid(format!(
                "trapezoid_plateau must lie in [0, 2/3) (got {})",
                self.trapezoid_plateau
            )));
        }
        if !GRID_POINTS.contains(&(self.grid_points as u64)) {
            return Err(Invalid(format!(
                "grid_points must be a whole number from {} to {} (got {})",
                GRID_POINTS.start(),
                GRID_POINTS.end(),
                self.grid_points
            )));
        }
        It2Fis::new(self.spec())
    }
}
