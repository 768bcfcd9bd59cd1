//! Properties of the fuzzy systems that hold for every input.

use it2track_services::model::fuzzy::reduce::{self, wu_mendel_bounds, Reduced};
use it2track_services::model::fuzzy::{FisConfig, RuleBase, SetShape, TNorm, TypeReducer};
use proptest::prelude::*;

fn any_input() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => -1.2f64..1.2,
        1 => prop::num::f64::ANY,
    ]
}

fn any_config() -> impl Strategy<Value = FisConfig> {
    (
        prop::sample::select(TypeReducer::ALL.to_vec()),
        prop::sample::select(vec![TNorm::Min, TNorm::Product]),
        prop::sample::select(vec![RuleBase::Diagonal, RuleBase::TableI]),
        prop::sample::select(vec![
            SetShape::GaussianUncertainCentre,
            SetShape::GaussianUncertainWidth,
            SetShape::Triangular,
            SetShape::Trapezoidal,
        ]),
        0.0f64..0.2,
    )
        .prop_map(|(reducer, tnorm, rules, shape, footprint)| FisConfig {
            reducer,
            tnorm,
            rules,
            shape,
            centre_spread: footprint,
            sigma_spread: footprint * 0.5,
            triangle_shrink: footprint * 4.0,
            grid_points: 51,
            ..FisConfig::default()
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn every_output_is_finite_and_inside_the_universe(config in any_config(), e in any_input(), de in any_input()) {
        let mut fis = config.build().unwrap();
        let out = fis.evaluate(e, de);
        for v in [out.crisp, out.c_l, out.c_r] {
            prop_assert!(v.is_finite() && (-1.0..=1.0).contains(&v), "{config:?} ({e}, {de}) -> {out:?}");
        }
        prop_assert!(out.c_l <= out.c_r + 1e-12);
    }

    #[test]
    fn km_ekm_and_eiasc_agree_exactly(config in any_config(), e in -1.0f64..1.0, de in -1.0f64..1.0) {
        let eval = |reducer| FisConfig { reducer, ..config }.build().unwrap().evaluate(e, de);
        let km = eval(TypeReducer::CentroidKm);
        prop_assert_eq!(km, eval(TypeReducer::CentroidEkm));
        prop_assert_eq!(km, eval(TypeReducer::CentroidEiasc));
    }

    #[test]
    fn km_ekm_and_eiasc_find_the_exact_centroid_of_any_weights(points in prop::collection::vec((0.0f64..1.0, 0.0f64..1.0, 0.0f64..1.0), 1..40)) {
        // Uneven spacing and weights (some zero, some equal), short and long enough for
        // every chunk and tail of the scans.
        let mut x = 0.0;
        let (mut xs, mut lower, mut upper) = (Vec::new(), Vec::new(), Vec::new());
        for &(gap, a, b) in &points {
            x += 0.01 + gap;
            xs.push(x);
            let (a, b) = (if a < 0.2 { 0.0 } else { a }, if b > 0.8 { a } else { b });
            lower.push(a.min(b));
            upper.push(a.max(b));
        }
        let exact = reduce::exhaustive(&xs, &lower, &upper);
        let km = reduce::karnik_mendel(&xs, &lower, &upper);
        let tol = 1e-12 * x;
        prop_assert!((km.c_l - exact.c_l).abs() <= tol && (km.c_r - exact.c_r).abs() <= tol, "{km:?} vs {exact:?}");
        prop_assert_eq!(km, reduce::enhanced_karnik_mendel(&xs, &lower, &upper));
        prop_assert_eq!(km, reduce::eiasc(&xs, &lower, &upper));
    }

    #[test]
    fn km_gives_the_same_bits_from_any_start(config in any_config(), e in -1.0f64..1.0, de in -1.0f64..1.0, l in 0usize..60, r in 0usize..60) {
        let mut fis = config.build().unwrap();
        let (lower, upper) = fis.footprint(e, de);
        let cold = reduce::karnik_mendel(fis.grid(), &lower, &upper);
        let (warm, _) = reduce::karnik_mendel_from(fis.grid(), &lower, &upper, Some((l, r)));
        prop_assert_eq!(cold, warm);
    }

    #[test]
    fn a_block_started_from_its_last_switch_points_matches_a_cold_start(config in any_config(), e0 in -1.0f64..1.0, de0 in -1.0f64..1.0, step in 0.0f64..0.05) {
        // Successive evaluations along a path, as in a control loop, each against a fresh block.
        let mut warm = config.build().unwrap();
        for i in 0..50 {
            let t = i as f64 * step;
            let (e, de) = (e0 * t.cos(), de0 * (1.3 * t).sin());
            prop_assert_eq!(warm.evaluate(e, de), config.build().unwrap().evaluate(e, de), "step {}", i);
        }
    }

    #[test]
    fn a_block_started_from_its_switch_memory_matches_a_cold_start(config in any_config(), inputs in prop::collection::vec((-0.3f64..0.3, -0.3f64..0.3), 1..60)) {
        // Scattered inputs in a few cells: each start is the switch points last found in the
        // inputs' cell, or those of the block's own last inputs.
        let mut remembering = config.build().unwrap();
        for (i, &(e, de)) in inputs.iter().enumerate() {
            prop_assert_eq!(remembering.evaluate(e, de), config.build().unwrap().evaluate(e, de), "input {}", i);
        }
    }

    #[test]
    fn km_is_the_exact_centroid(config in any_config(), e in -1.0f64..1.0, de in -1.0f64..1.0) {
        let mut fis = FisConfig { reducer: TypeReducer::CentroidKm, ..config }.build().unwrap();
        let out = fis.evaluate(e, de);
        let (lower, upper) = fis.footprint(e, de);
        // Where nothing fired, both give the universe's middle.
        let Reduced { c_l, c_r, .. } = reduce::exhaustive(fis.grid(), &lower, &upper);
        prop_assert!((out.c_l - c_l).abs() < 1e-14 && (out.c_r - c_r).abs() < 1e-14, "{out:?} vs {c_l} {c_r}");
    }

    #[test]
    fn nie_tan_lies_inside_the_exact_interval(e in -1.0f64..1.0, de in -1.0f64..1.0) {
        let eval = |reducer| FisConfig { reducer, ..FisConfig::default() }.build().unwrap().evaluate(e, de);
        let km = eval(TypeReducer::CentroidKm);
        let nt = eval(TypeReducer::CentroidNieTan);
        prop_assert!(nt.crisp >= km.c_l - 1e-12 && nt.crisp <= km.c_r + 1e-12, "{nt:?} vs {km:?}");
    }

    #[test]
    fn wu_mendel_bounds_bracket_the_exact_endpoints(config in any_config(), e in -1.0f64..1.0, de in -1.0f64..1.0) {
        let mut fis = FisConfig { reducer: TypeReducer::CentroidKm, ..config }.build().unwrap();
        let km = fis.evaluate(e, de);
        let (lower, upper) = fis.footprint(e, de);
        if let Some([outer_l, inner_l, inner_r, outer_r]) = wu_mendel_bounds(fis.grid(), &lower, &upper) {
            let tol = 1e-12;
            prop_assert!(outer_l <= km.c_l + tol && km.c_l <= inner_l + tol, "{outer_l} {} {inner_l}", km.c_l);
            prop_assert!(inner_r <= km.c_r + tol && km.c_r <= outer_r + tol, "{inner_r} {} {outer_r}", km.c_r);
        }
    }

    #[test]
    fn zero_footprint_is_type_1(shape in prop::sample::select(vec![SetShape::GaussianUncertainCentre, SetShape::GaussianUncertainWidth, SetShape::Triangular, SetShape::Trapezoidal]), e in -1.0f64..1.0, de in -1.0f64..1.0) {
        let config = FisConfig {
            shape,
            centre_spread: 0.0,
            sigma_spread: 0.0,
            triangle_shrink: 0.0,
            triangle_lower_height: 1.0,
            ..FisConfig::default()
        };
        let mut fis = config.build().unwrap();
        let out = fis.evaluate(e, de);
        let (lower, upper) = fis.footprint(e, de);
        prop_assert_eq!(&lower, &upper);
        // The type-1 centroid of the aggregated set.
        let (num, den) = fis.grid().iter().zip(&upper).fold((0.0, 0.0), |(n, d), (x, w)| (n + x * w, d + w));
        prop_assert!((out.c_l - out.c_r).abs() < 1e-12);
        // Where nothing fires (triangles) the output is the universe's middle.
        let type_1 = if den > 0.0 { num / den } else { 0.0 };
        prop_assert!((out.crisp - type_1).abs() < 1e-12, "{} vs {}", out.crisp, type_1);
    }
}

#[test]
fn no_firing_is_defined() {
    // Triangles that do not overlap leave gaps where nothing fires.
    let config = FisConfig {
        shape: SetShape::Triangular,
        triangle_shrink: 0.9,
        triangle_lower_height: 0.5,
        ..FisConfig::default()
    };
    let mut fis = config.build().unwrap();
    let (lower, upper) = fis.footprint(-1.0 + 1.0 / 6.0, 1.0 - 1.0 / 6.0);
    assert!(upper.iter().chain(&lower).all(|&w| w == 0.0));
    for reducer in TypeReducer::ALL {
        let mut fis = FisConfig { reducer, ..config }.build().unwrap();
        assert_eq!(
            fis.evaluate(-1.0 + 1.0 / 6.0, 1.0 - 1.0 / 6.0).crisp,
            0.0,
            "{reducer:?}"
        );
    }
}
