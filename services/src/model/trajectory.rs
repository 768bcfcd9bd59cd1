//! Reference trajectories and the reference-generator step function.

use crate::model::Invalid;
use it2track_types::{Pose, ReferenceSample};
use std::f64::consts::PI;
use std::path::Path;

/// Paper eqs. 43-44: `x = cx + ax sin(2 pi t / period)`, `y = ay sin(4 pi t / period)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Infinity {
    pub centre_x: f64,
    pub amplitude_x: f64,
    pub amplitude_y: f64,
    pub period: f64,
}

impl Infinity {
    /// The paper's: one lap of 100 s.
    pub const PAPER: Infinity = Infinity {
        centre_x: 0.75,
        amplitude_x: 0.75,
        amplitude_y: 1.0,
        period: 100.0,
    };
}

/// Paper eqs. 46-47: `x = -a sin(2 pi t / period_x)`, `y = a sin(2 pi t / period_y)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Star {
    pub amplitude: f64,
    pub period_x: f64,
    pub period_y: f64,
}

impl Star {
    /// The paper's: one closed lap of 60 s.
    pub const PAPER: Star = Star {
        amplitude: 2.5,
        period_x: 30.0,
        period_y: 20.0,
    };
}

/// A reference path as a function of time.
#[derive(Debug, Clone, PartialEq)]
pub enum Trajectory {
    Infinity(Infinity),
    Star(Star),
    /// Counter-clockwise circle starting at angle 0.
    Circle {
        centre: [f64; 2],
        radius: f64,
        period: f64,
    },
    /// Straight line at constant speed.
    Line {
        start: [f64; 2],
        heading: f64,
        speed: f64,
    },
    /// Piecewise-linear through `[t, x, y]` points with increasing `t`; held after the last.
    Waypoints {
        points: Vec<[f64; 3]>,
    },
}

impl Trajectory {
    /// Position at time `t` (seconds).
    pub fn position(&self, t: f64) -> [f64; 2] {
        match self {
            Trajectory::Infinity(Infinity {
                centre_x,
                amplitude_x,
                amplitude_y,
                period,
            }) => [
                centre_x + amplitude_x * (2.0 * PI * t / period).sin(),
                amplitude_y * (4.0 * PI * t / period).sin(),
            ],
            Trajectory::Star(Star {
                amplitude,
                period_x,
                period_y,
            }) => [
                -amplitude * (2.0 * PI * t / period_x).sin(),
                amplitude * (2.0 * PI * t / period_y).sin(),
            ],
            Trajectory::Circle {
                centre,
                radius,
                period,
            } => {
                let a = 2.0 * PI * t / period;
                [centre[0] + radius * a.cos(), centre[1] + radius * a.sin()]
            }
            Trajectory::Line {
                start,
                heading,
                speed,
            } => [
                start[0] + speed * t * heading.cos(),
                start[1] + speed * t * heading.sin(),
            ],
            Trajectory::Waypoints { points } => {
                let first = points[0];
                if t <= first[0] {
                    return [first[1], first[2]];
                }
                match points.windows(2).find(|w| t <= w[1][0]) {
                    Some(w) => {
                        let s = (t - w[0][0]) / (w[1][0] - w[0][0]);
                        [
                            w[0][1] + s * (w[1][1] - w[0][1]),
                            w[0][2] + s * (w[1][2] - w[0][2]),
                        ]
                    }
                    None => {
                        let last = points[points.len() - 1];
                        [last[1], last[2]]
                    }
                }
            }
        }
    }

    /// Checks the parameters; the message names the offending one.
    pub fn validate(&self) -> Result<(), Invalid> {
        let positive = |name: &str, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(Invalid(format!(
                    "{name} must be positive and finite (got {v})"
                )))
            }
        };
        let finite = |name: &str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(Invalid(format!("{name} must be finite (got {v})")))
            }
        };
        match self {
            Trajectory::Infinity(Infinity {
                centre_x,
                amplitude_x,
                amplitude_y,
                period,
            }) => {
                finite("centre_x", *centre_x)?;
                finite("amplitude_x", *amplitude_x)?;
                finite("amplitude_y", *amplitude_y)?;
                positive("period", *period)
            }
            Trajectory::Star(Star {
                amplitude,
                period_x,
                period_y,
            }) => {
                finite("amplitude", *amplitude)?;
                positive("period_x", *period_x)?;
                positive("period_y", *period_y)
            }
            Trajectory::Circle {
                centre,
                radius,
                period,
            } => {
                finite("centre", centre[0] + centre[1])?;
                positive("radius", *radius)?;
                if *period == 0.0 || !period.is_finite() {
                    return Err(Invalid(format!(
                        "period must be finite and non-zero (got {period})"
                    )));
                }
                Ok(())
            }
            Trajectory::Line {
                start,
                heading,
                speed,
            } => {
                finite("start", start[0] + start[1])?;
                finite("heading", *heading)?;
                finite("speed", *speed)
            }
            Trajectory::Waypoints { points } => {
                if points.len() < 2 {
                    return Err(Invalid(format!(
                        "points needs at least 2 entries (got {})",
                        points.len()
                    )));
                }
                for (i, p) in points.iter().enumerate() {
                    if !p.iter().all(|v| v.is_finite()) {
                        return Err(Invalid(format!("points[{i}] must be finite (got {p:?})")));
                    }
                }
                if let Some(i) = points.windows(2).position(|w| w[1][0] <= w[0][0]) {
                    return Err(Invalid(format!(
                        "points[{}] time {} must be greater than the previous {}",
                        i + 1,
                        points[i + 1][0],
                        points[i][0]
                    )));
                }
                Ok(())
            }
        }
    }
}

/// Reads `t,x,y` rows (with that header) from a CSV file.
pub fn read_waypoints(path: &Path) -> Result<Vec<[f64; 3]>, Invalid> {
    let label = path.display().to_string();
    let mut reader = csv::Reader::from_path(path).map_err(|e| format!("{label}: {e}"))?;
    let header = reader.headers().map_err(|e| format!("{label}: {e}"))?;
    if header.iter().map(str::trim).collect::<Vec<_>>() != ["t", "x", "y"] {
        return Err(Invalid(format!(
            "{label}: the header must be t,x,y (got {})",
            header.iter().collect::<Vec<_>>().join(",")
        )));
    }
    reader
        .deserialize::<[f64; 3]>()
        .enumerate()
        .map(|(i, row)| row.map_err(|e| Invalid(format!("{label}: row {}: {e}", i + 2))))
        .collect()
}

/// The sampled reference of one episode, `steps + 1` samples at `t_k = k T`.
#[derive(Debug, Clone)]
pub struct Reference {
    samples: Vec<ReferenceSample>,
}

impl Reference {
    /// Samples `trajectory`. The heading is the chord direction from `t - T` to `t`,
    /// unwrapped, and shifted by a multiple of 2 pi to the branch nearest `initial_heading`.
    pub fn new(trajectory: &Trajectory, period: f64, steps: usize, initial_heading: f64) -> Self {
        let positions: Vec<[f64; 2]> = (0..steps + 3)
            .map(|i| trajectory.position((i as f64 - 1.0) * period))
            .collect();
        let mut headings = Vec::with_capacity(steps + 2);
        let mut previous = None;
        for w in positions.windows(2) {
            let (dx, dy) = (w[1][0] - w[0][0], w[1][1] - w[0][1]);
            let heading = match previous {
                // A standing reference keeps its heading.
                Some(p) if dx.hypot(dy) < 1e-12 => p,
                Some(p) => unwrap_near(dy.atan2(dx), p),
                None => dy.atan2(dx),
            };
            headings.push(heading);
            previous = Some(heading);
        }
        let shift = 2.0 * PI * ((initial_heading - headings[0]) / (2.0 * PI)).round();
        let samples = (0..=steps)
            .map(|k| {
                let [x, y] = positions[k + 1];
                let [nx, ny] = positions[k + 2];
                ReferenceSample {
                    pose: Pose {
                        x,
                        y,
                        theta: headings[k] + shift,
                    },
                    v: (nx - x).hypot(ny - y) / period,
                    omega: (headings[k + 1] - headings[k]) / period,
                }
            })
            .collect();
        Reference { samples }
    }

    /// The reference at tick `k`; past the end, the last sample.
    pub fn sample(&self, tick: usize) -> ReferenceSample {
        self.samples[tick.min(self.samples.len() - 1)]
    }

    pub fn samples(&self) -> &[ReferenceSample] {
        &self.samples
    }
}

/// `angle + 2 pi m` closest to `near`.
pub fn unwrap_near(angle: f64, near: f64) -> f64 {
    angle + 2.0 * PI * ((near - angle) / (2.0 * PI)).round()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn star() -> Trajectory {
        Trajectory::Star(Star::PAPER)
    }

    #[test]
    fn star_start_heading_is_anchored_to_the_printed_branch() {
        let r = Reference::new(&star(), 0.1, 600, -4.1243);
        let raw = r.sample(0).pose.theta + 2.0 * PI;
        assert!(
            (r.sample(0).pose.theta - -4.1243).abs() < 1e-4,
            "{}",
            r.sample(0).pose.theta
        );
        assert!(raw.abs() < PI);
    }

    #[test]
    fn heading_is_continuous() {
        let r = Reference::new(&star(), 0.1, 600, 0.0);
        for w in r.samples().windows(2) {
            assert!((w[1].pose.theta - w[0].pose.theta).abs() < PI);
        }
    }

    #[test]
    fn feed_forward_velocities_reach_the_next_sample() {
        let r = Reference::new(&star(), 0.1, 50, 0.0);
        for w in r.samples().windows(2) {
            let theta = w[0].pose.theta + w[0].omega * 0.1;
            assert!((theta - w[1].pose.theta).abs() < 1e-12);
            let x = w[0].pose.x + w[0].v * theta.cos() * 0.1;
            let y = w[0].pose.y + w[0].v * theta.sin() * 0.1;
            assert!((x - w[1].pose.x).abs() < 1e-12 && (y - w[1].pose.y).abs() < 1e-12);
        }
    }

    #[test]
    fn waypoints_interpolate_and_hold() {
        let t = Trajectory::Waypoints {
            points: vec![[0.0, 0.0, 0.0], [1.0, 1.0, 2.0], [3.0, 1.0, 0.0]],
        };
        assert_eq!(t.position(0.5), [0.5, 1.0]);
        assert_eq!(t.position(2.0), [1.0, 1.0]);
        assert_eq!(t.position(10.0), [1.0, 0.0]);
        let r = Reference::new(&t, 0.5, 10, 0.0);
        assert_eq!(r.sample(9).pose.theta, r.sample(8).pose.theta);
    }

    #[test]
    fn waypoints_must_increase_in_time() {
        let t = Trajectory::Waypoints {
            points: vec![[0.0, 0.0, 0.0], [0.0, 1.0, 2.0]],
        };
        assert!(t.validate().unwrap_err().0.contains("points[1]"));
    }
}
