//! The controllers' gains: the IT2 PID's 24 (Table II order) and Kanayama's.

use serde::{Deserialize, Serialize};

/// Names in Table II order: per axis x, y, theta the PI-block input gains, the integral
/// gain, the PD-block input gains and the PD output gain; then the wheel-mixing weights.
pub const GAIN_NAMES: [&str; 24] = [
    "k_px1",
    "k_dx1",
    "k_ix",
    "k_px2",
    "k_dx2",
    "k_x", //
    "k_py1",
    "k_dy1",
    "k_iy",
    "k_py2",
    "k_dy2",
    "k_y", //
    "k_ptheta1",
    "k_dtheta1",
    "k_itheta",
    "k_ptheta2",
    "k_dtheta2",
    "k_theta", //
    "k_11",
    "k_12",
    "k_13",
    "k_21",
    "k_22",
    "k_23",
];

/// Kanayama's tunable gains, in order.
pub const KANAYAMA_GAIN_NAMES: [&str; 3] = ["k_x", "k_y", "k_theta"];

/// Table II of the paper.
pub const TABLE_II: [f64; 24] = [
    -4.9816, -0.9764, 5.6971, -0.7258, -0.2177, 1.1452, //
    0.77734, 1.253, 1.6649, 0.75326, 0.9504, 0.44458, //
    -3.2346, -0.35453, 2.7733, 0.34293, 0.067018, -0.37705, //
    4.483, 2.6002, -0.70379, 4.4896, -0.10925, 2.7368,
];

/// The gains of one axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisGains {
    pub pi_error: f64,
    pub pi_derivative: f64,
    pub integral: f64,
    pub pd_error: f64,
    pub pd_derivative: f64,
    pub pd_output: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gains(pub [f64; 24]);

impl Gains {
    pub const TABLE_II: Gains = Gains(TABLE_II);

    /// Gains of axis 0 (x), 1 (y) or 2 (theta).
    pub fn axis(&self, axis: usize) -> AxisGains {
        let g = &self.0[6 * axis..6 * axis + 6];
        AxisGains {
            pi_error: g[0],
            pi_derivative: g[1],
            integral: g[2],
            pd_error: g[3],
            pd_derivative: g[4],
            pd_output: g[5],
        }
    }

    /// Wheel-mixing weights: `[[k11, k12, k13], [k21, k22, k23]]` for right and left.
    pub fn mixing(&self) -> [[f64; 3]; 2] {
        let g = &self.0;
        [[g[18], g[19], g[20]], [g[21], g[22], g[23]]]
    }
}

/// Kanayama's gains and the wheelbase it mixes with.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KanayamaGains {
    pub k_x: f64,
    pub k_y: f64,
    pub k_theta: f64,
    pub half_wheelbase: f64,
}

impl Default for KanayamaGains {
    fn default() -> Self {
        KanayamaGains {
            k_x: 2.0,
            k_y: 20.0,
            k_theta: 6.0,
            half_wheelbase: 0.1,
        }
    }
}
