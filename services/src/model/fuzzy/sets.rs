//! Interval type-2 membership functions.

use crate::model::Invalid;
use serde::{Deserialize, Serialize};

/// A membership interval `[lower, upper]` with `0 <= lower <= upper <= 1`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Interval {
    pub lower: f64,
    pub upper: f64,
}

impl Interval {
    pub const ZERO: Interval = Interval {
        lower: 0.0,
        upper: 0.0,
    };

    /// Both ends through `exp`.
    pub fn exp(self) -> Interval {
        Interval {
            lower: self.lower.exp(),
            upper: self.upper.exp(),
        }
    }
}

/// An interval type-2 fuzzy set on the real line.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "kebab-case", deny_unknown_fields)]
pub enum It2Set {
    /// Gaussian whose centre lies anywhere in `[centre_low, centre_high]` (paper eqs. 34/35).
    GaussianUncertainCentre {
        centre_low: f64,
        centre_high: f64,
        sigma: f64,
    },
    /// Gaussian whose width lies anywhere in `[sigma_low, sigma_high]` (paper eqs. 32/33).
    GaussianUncertainWidth {
        centre: f64,
        sigma_low: f64,
        sigma_high: f64,
    },
    /// Triangle `left..peak..right` as the upper membership; the lower one is the same
    /// triangle shrunk towards the peak by `shrink` (0 = no footprint) and scaled to `lower_height`.
    Triangular {
        left: f64,
        peak: f64,
        right: f64,
        shrink: f64,
        lower_height: f64,
    },
    /// Trapezoid rising over `left..left_top`, 1 up to `right_top`, falling to `right`, as the
    /// upper membership; the lower one is the same trapezoid with its slopes shrunk towards the
    /// top by `shrink` (0 = no footprint) and scaled to `lower_height`.
    Trapezoidal {
        left: f64,
        left_top: f64,
        right_top: f64,
        right: f64,
        shrink: f64,
        lower_height: f64,
    },
}

/// The exponent of a Gaussian membership: `gaussian(x) = exp(gaussian_exponent(x))`.
fn gaussian_exponent(x: f64, centre: f64, sigma: f64) -> f64 {
    let z = (x - centre) / sigma;
    -0.5 * z * z
}

/// Eqs. 32-35 as exponents, in one branch-free formula: the upper Gaussian from the point of
/// `[centre_low, centre_high]` nearest `x` (exponent 0 inside it), the lower one from the end
/// of it beyond `middle`; an uncertain width has both ends at its centre.
#[inline(always)]
fn gaussian_exponents(
    x: f64,
    [centre_low, centre_high, middle, sigma_lower, sigma_upper]: [f64; 5],
) -> Interval {
    let above_low = if x > centre_low { x } else { centre_low };
    let nearest = if above_low < centre_high {
        above_low
    } else {
        centre_high
    };
    let farther = if x <= middle { centre_high } else { centre_low };
    Interval {
        lower: gaussian_exponent(x, farther, sigma_lower),
        upper: gaussian_exponent(x, nearest, sigma_upper),
    }
}

/// A Gaussian set's parameters as [`gaussian_exponents`] takes them.
fn gaussian_row(low: f64, high: f64, sigma_lower: f64, sigma_upper: f64) -> [f64; 5] {
    [low, high, 0.5 * (low + high), sigma_lower, sigma_upper]
}

/// Gaussian sets in columns, so that one input's exponents in all of them are computed
/// together (the loop vectorises).
#[derive(Debug, Clone)]
pub struct GaussianColumns {
    /// `[centre_low, centre_high, middle, sigma_lower, sigma_upper]` of each set.
    columns: [Vec<f64>; 5],
}

impl GaussianColumns {
    /// `None` unless every set is Gaussian.
    pub fn new(sets: &[It2Set]) -> Option<Self> {
        let mut columns: [Vec<f64>; 5] = Default::default();
        for set in sets {
            for (column, value) in columns.iter_mut().zip(set.gaussian_parameters()?) {
                column.push(value);
            }
        }
        Some(GaussianColumns { columns })
    }

    /// The exponents of `x`'s membership intervals in every set: the intervals are their
    /// `exp` (an exponent of 0 gives exactly 1), bit for bit [`It2Set::membership`].
    pub fn exponents(&self, x: f64, out: &mut [Interval]) {
        columns_exponents(&self.columns, x, out);
    }
}

#[multiversion::multiversion(targets("x86_64+avx2"))]
fn columns_exponents(columns: &[Vec<f64>; 5], x: f64, out: &mut [Interval]) {
    let [centre_low, centre_high, middle, sigma_lower, sigma_upper] = columns;
    let n = out.len().min(centre_low.len());
    for i in 0..n {
        let parameters = [
            centre_low[i],
            centre_high[i],
            middle[i],
            sigma_lower[i],
            sigma_upper[i],
        ];
        out[i] = gaussian_exponents(x, parameters);
    }
}

#[cfg(test)]
fn gaussian(x: f64, centre: f64, sigma: f64) -> f64 {
    gaussian_exponent(x, centre, sigma).exp()
}

/// The trapezoid `left..left_top..right_top..right` (a triangle when the tops coincide).
fn trapezoid(x: f64, left: f64, left_top: f64, right_top: f64, right: f64) -> f64 {
    if x < left || x > right {
        0.0
    } else if x < left_top {
        (x - left) / (left_top - left)
    } else if x <= right_top {
        1.0
    } else {
        (right - x) / (right - right_top)
    }
}

/// A linear set's membership interval: the upper trapezoid, and the lower one with its feet
/// moved towards the top by `shrink` and scaled to `lower_height`.
fn linear_membership(
    x: f64,
    [left, left_top, right_top, right]: [f64; 4],
    shrink: f64,
    lower_height: f64,
) -> Interval {
    let upper = trapezoid(x, left, left_top, right_top, right);
    let lower_left = left + shrink * (left_top - left);
    let lower_right = right - shrink * (right - right_top);
    let lower = lower_height * trapezoid(x, lower_left, left_top, right_top, lower_right);
    Interval {
        lower: lower.min(upper),
        upper,
    }
}

/// Checks the footprint parameters of a linear set.
fn validate_footprint(shrink: f64, lower_height: f64) -> Result<(), Invalid> {
    if !(0.0..=1.0).contains(&shrink) {
        return Err(Invalid(format!("shrink must lie in [0, 1] (got {shrink})")));
    }
    if !(0.0..=1.0).contains(&lower_height) {
        return Err(Invalid(format!(
            "lower_height must lie in [0, 1] (got {lower_height})"
        )));
    }
    Ok(())
}

impl It2Set {
    /// The membership interval of `x`.
    pub fn membership(&self, x: f64) -> Interval {
        match *self {
            It2Set::GaussianUncertainCentre {
                centre_low,
                centre_high,
                sigma,
            } => gaussian_exponents(x, gaussian_row(centre_low, centre_high, sigma, sigma)).exp(),
            It2Set::GaussianUncertainWidth {
                centre,
                sigma_low,
                sigma_high,
            } => gaussian_exponents(x, gaussian_row(centre, centre, sigma_low, sigma_high)).exp(),
            It2Set::Triangular {
                left,
                peak,
                right,
                shrink,
                lower_height,
            } => linear_membership(x, [left, peak, peak, right], shrink, lower_height),
            It2Set::Trapezoidal {
                left,
                left_top,
                right_top,
                right,
                shrink,
                lower_height,
            } => linear_membership(x, [left, left_top, right_top, right], shrink, lower_height),
        }
    }

    /// `[centre_low, centre_high, middle, sigma_lower, sigma_upper]` of a Gaussian set.
    fn gaussian_parameters(&self) -> Option<[f64; 5]> {
        match *self {
            It2Set::GaussianUncertainCentre {
                centre_low,
                centre_high,
                sigma,
            } => Some(gaussian_row(centre_low, centre_high, sigma, sigma)),
            It2Set::GaussianUncertainWidth {
                centre,
                sigma_low,
                sigma_high,
            } => Some(gaussian_row(centre, centre, sigma_low, sigma_high)),
            It2Set::Triangular { .. } | It2Set::Trapezoidal { .. } => None,
        }
    }

    /// A point where the upper membership is 1, used to order sets.
    pub fn centre(&self) -> f64 {
        match *self {
            It2Set::GaussianUncertainCentre {
                centre_low,
                centre_high,
                ..
            } => 0.5 * (centre_low + centre_high),
            It2Set::GaussianUncertainWidth { centre, .. } => centre,
            It2Set::Triangular { peak, .. } => peak,
            It2Set::Trapezoidal {
                left_top,
                right_top,
                ..
            } => 0.5 * (left_top + right_top),
        }
    }

    /// Checks the parameters; the message names the offending one.
    pub fn validate(&self) -> Result<(), Invalid> {
        let finite = |name: &str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(Invalid(format!("{name} must be finite (got {v})")))
            }
        };
        match *self {
            It2Set::GaussianUncertainCentre {
                centre_low,
                centre_high,
                sigma,
            } => {
                finite("centre_low", centre_low)?;
                finite("centre_high", centre_high)?;
                if centre_low > centre_high {
                    return Err(Invalid(format!(
                        "centre_low ({centre_low}) must not exceed centre_high ({centre_high})"
                    )));
                }
                if !(sigma > 0.0 && sigma.is_finite()) {
                    return Err(Invalid(format!("sigma must be positive (got {sigma})")));
                }
            }
            It2Set::GaussianUncertainWidth {
                centre,
                sigma_low,
                sigma_high,
            } => {
                finite("centre", centre)?;
                if !(sigma_low > 0.0 && sigma_low <= sigma_high && sigma_high.is_finite()) {
                    return Err(Invalid(format!(
                        "need 0 < sigma_low <= sigma_high (got {sigma_low}, {sigma_high})"
                    )));
                }
            }
            It2Set::Triangular {
                left,
                peak,
                right,
                shrink,
                lower_height,
            } => {
                for (name, v) in [("left", left), ("peak", peak), ("right", right)] {
                    finite(name, v)?;
                }
                if !(left <= peak && peak <= right && left < right) {
                    return Err(Invalid(format!(
                        "need left <= peak <= right and left < right (got {left}, {peak}, {right})"
                    )));
                }
                validate_footprint(shrink, lower_height)?;
            }
            It2Set::Trapezoidal {
                left,
                left_top,
                right_top,
                right,
                shrink,
                lower_height,
            } => {
                let corners = [
                    ("left", left),
                    ("left_top", left_top),
                    ("right_top", right_top),
                    ("right", right),
                ];
                for (name, v) in corners {
                    finite(name, v)?;
                }
                if !(left <= left_top
                    && left_top <= right_top
                    && right_top <= right
                    && left < right)
                {
                    return Err(Invalid(format!(
                        "need left <= left_top <= right_top <= right and left < right \
                         (got {left}, {left_top}, {right_top}, {right})"
                    )));
                }
                validate_footprint(shrink, lower_height)?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uncertain_centre_follows_eqs_34_35() {
        let set = It2Set::GaussianUncertainCentre {
            centre_low: -0.1,
            centre_high: 0.1,
            sigma: 0.2,
        };
        let inside = set.membership(0.05);
        assert_eq!(inside.upper, 1.0);
        assert_eq!(inside.lower, gaussian(0.05, -0.1, 0.2));
        // The tie at the midpoint takes the first branch of eq. 35.
        assert_eq!(set.membership(0.0).lower, gaussian(0.0, 0.1, 0.2));
        let left = set.membership(-0.5);
        assert_eq!(left.upper, gaussian(-0.5, -0.1, 0.2));
        assert_eq!(left.lower, gaussian(-0.5, 0.1, 0.2));
    }

    #[test]
    fn uncertain_width_brackets_the_narrow_gaussian() {
        let set = It2Set::GaussianUncertainWidth {
            centre: 0.0,
            sigma_low: 0.1,
            sigma_high: 0.3,
        };
        let m = set.membership(0.2);
        assert!(m.lower < m.upper);
        assert_eq!(
            set.membership(0.0),
            Interval {
                lower: 1.0,
                upper: 1.0
            }
        );
    }

    #[test]
    fn triangular_lower_never_exceeds_upper() {
        let set = It2Set::Triangular {
            left: -1.0,
            peak: 0.0,
            right: 1.0,
            shrink: 0.5,
            lower_height: 0.8,
        };
        for i in 0..=40 {
            let m = set.membership(-1.0 + i as f64 * 0.05);
            assert!(m.lower <= m.upper && m.upper <= 1.0 && m.lower >= 0.0);
        }
        assert_eq!(
            set.membership(0.0),
            Interval {
                lower: 0.8,
                upper: 1.0
            }
        );
        assert_eq!(set.membership(-0.75).lower, 0.0);
    }

    #[test]
    fn trapezoidal_has_a_plateau_and_its_lower_set_shrinks_towards_it() {
        let set = It2Set::Trapezoidal {
            left: -1.0,
            left_top: -0.2,
            right_top: 0.2,
            right: 1.0,
            shrink: 0.5,
            lower_height: 0.8,
        };
        let top = Interval {
            lower: 0.8,
            upper: 1.0,
        };
        assert_eq!(set.membership(-0.2), top);
        assert_eq!(set.membership(0.1), top);
        let slope = set.membership(0.6);
        assert_eq!(slope.upper, 0.5);
        // The lower foot sits at 0.6: half way from the right foot to the top.
        assert_eq!(slope.lower, 0.0);
        assert!((set.membership(0.4).lower - 0.8 * 0.5).abs() < 1e-15);
        assert_eq!(set.membership(1.1), Interval::ZERO);
        assert_eq!(set.centre(), 0.0);
        let triangle = It2Set::Triangular {
            left: -1.0,
            peak: 0.0,
            right: 1.0,
            shrink: 0.5,
            lower_height: 0.8,
        };
        let degenerate = It2Set::Trapezoidal {
            left: -1.0,
            left_top: 0.0,
            right_top: 0.0,
            right: 1.0,
            shrink: 0.5,
            lower_height: 0.8,
        };
        for i in 0..=40 {
            let x = -1.0 + i as f64 * 0.05;
            assert_eq!(triangle.membership(x), degenerate.membership(x));
        }
        let bad = It2Set::Trapezoidal {
            left: -1.0,
            left_top: 0.3,
            right_top: 0.2,
            right: 1.0,
            shrink: 0.0,
            lower_height: 1.0,
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .0
            .contains("left_top <= right_top"));
    }

    #[test]
    fn validation_names_the_parameter() {
        let bad = It2Set::GaussianUncertainCentre {
            centre_low: 0.2,
            centre_high: 0.1,
            sigma: 0.1,
        };
        assert!(bad.validate().unwrap_err().0.contains("centre_low"));
    }
}
