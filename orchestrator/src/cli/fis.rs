//! `it2track fis`: one IT2 block of the controller, at an input or over its surface.

use anyhow::{bail, Context, Result};
use it2track_services::config::scenario::{ControllerSpec, Scenario};
use it2track_services::model::fuzzy::FisConfig;

/// `E,DE` from the command line.
pub fn parse_pair(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s
        .split_once(',')
        .ok_or_else(|| format!("expected E,DE (two numbers separated by a comma), got {s:?}"))?;
    let parse = |v: &str| {
        v.trim()
            .parse::<f64>()
            .map_err(|_| format!("{v:?} is not a number"))
            .and_then(|x| {
                if x.is_finite() {
                    Ok(x)
                } else {
                    Err(format!("{v:?} is not finite"))
                }
            })
    };
    Ok((parse(a)?, parse(b)?))
}

pub fn fis_config(config: Option<&str>) -> Result<FisConfig> {
    let Some(config) = config else {
        return Ok(FisConfig::default());
    };
    match Scenario::load(config)?.controller {
        ControllerSpec::It2Pid { fis, .. } => Ok(fis),
        _ => bail!("{config}: controller: not an it2-pid controller, it has no fuzzy blocks"),
    }
}

pub fn run(
    input: Option<(f64, f64)>,
    surface: Option<usize>,
    config: Option<&str>,
    json: bool,
) -> Result<()> {
    let mut fis = fis_config(config)?.build()?;
    if let Some(n) = surface {
        if !(2..=1001).contains(&n) {
            bail!("--surface: N must be between 2 and 1001 (got {n})");
        }
        println!("e,de,crisp,c_l,c_r");
        for i in 0..n {
            for j in 0..n {
                let e = -1.0 + 2.0 * i as f64 / (n - 1) as f64;
                let de = -1.0 + 2.0 * j as f64 / (n - 1) as f64;
                let out = fis.evaluate(e, de);
                println!("{e},{de},{},{},{}", out.crisp, out.c_l, out.c_r);
            }
        }
        return Ok(());
    }
    let (e, de) = input.context("--input E,DE is required")?;
    let out = fis.evaluate(e, de);
    if json {
        println!(
            "{}",
            serde_json::json!({"e": e, "de": de, "crisp": out.crisp, "c_l": out.c_l, "c_r": out.c_r})
        );
    } else {
        println!(
            "E = {e}, DE = {de}: crisp {:.12}, [c_l, c_r] = [{:.12}, {:.12}]",
            out.crisp, out.c_l, out.c_r
        );
    }
    Ok(())
}
