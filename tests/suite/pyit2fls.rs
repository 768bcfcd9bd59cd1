//! Cross-check against PyIT2FLS 0.9 (PyPI `pyit2fls`), an independent implementation,
//! configured identically. CI installs it; without it this test fails, it does not skip.

use it2track_services::model::fuzzy::{FisConfig, TypeReducer};
use serde_json::Value;
use std::process::Command;

#[test]
fn pyit2fls_agrees_at_seeded_random_inputs() {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/pyit2fls_block.py");
    let output = Command::new(crate::cli::python())
        .args([script, "--seed", "2024", "--count", "300"])
        .output()
        .expect("python runs");
    assert!(
        output.status.success(),
        "pyit2fls_block.py failed (tests/run installs pyit2fls into .venv):\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let mut km = FisConfig::default().build().unwrap();
    let mut nie_tan = FisConfig {
        reducer: TypeReducer::CentroidNieTan,
        ..FisConfig::default()
    }
    .build()
    .unwrap();
    let rows: Vec<Value> = String::from_utf8(output.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(rows.len(), 305);
    let (mut worst_km, mut worst_nt) = (0.0f64, 0.0f64);
    for row in &rows {
        let get = |k: &str| row[k].as_f64().unwrap();
        let (e, de) = (get("e"), get("de"));
        let ours = km.evaluate(e, de);
        for (a, b) in [
            (ours.crisp, get("km_crisp")),
            (ours.c_l, get("km_cl")),
            (ours.c_r, get("km_cr")),
        ] {
            worst_km = worst_km.max((a - b).abs());
        }
        worst_nt = worst_nt.max((nie_tan.evaluate(e, de).crisp - get("nt_crisp")).abs());
    }
    eprintln!("PyIT2FLS: KM max |diff| {worst_km:e}, Nie-Tan max |diff| {worst_nt:e}");
    assert!(worst_km < 1e-12, "KM differs by {worst_km}");
    assert!(worst_nt < 1e-14, "Nie-Tan differs by {worst_nt}");
}
