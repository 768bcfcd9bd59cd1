//! The MSE table and JSON that `sim` and `run` print, and the per-tick CSV.

use it2track_services::config::scenario::{ControllerSpec, Scenario};
use it2track_services::model::metrics::Mse;
use it2track_services::record::EpisodeResult;
use serde_json::{json, Value};

/// A short description of the controller a scenario runs.
pub fn controller_label(scenario: &Scenario) -> String {
    match &scenario.controller {
        ControllerSpec::It2Pid { fis, .. } => format!("it2-pid, reducer {}", fis.reducer.name()),
        ControllerSpec::Kanayama(_) => "kanayama".to_string(),
    }
}

pub fn table(scenario: &Scenario, result: &EpisodeResult) -> String {
    let m = &result.metrics;
    let mut out = format!(
        "scenario {} ({}), {} steps, {}{}\n",
        scenario.name,
        scenario.source,
        m.steps,
        controller_label(scenario),
        if result.diverged { ", DIVERGED" } else { "" }
    );
    let paper = scenario.paper.as_ref();
    out += &format!(
        "{:<10} {:>12} {:>12} {:>8}   {}\n",
        "",
        "this run",
        "paper",
        "ratio",
        paper.map_or("", |p| p.source.as_str())
    );
    let rows = |mse: &Mse| {
        [
            ("x", mse.x),
            ("y", mse.y),
            ("theta", mse.theta),
            ("path", mse.path),
        ]
    };
    let paper_rows = paper.map(|p| rows(&p.mse));
    for (i, (axis, value)) in rows(&m.mse).into_iter().enumerate() {
        let (reported, ratio) = match paper_rows {
            Some(p) => (format!("{:.4e}", p[i].1), format!("{:.2}", value / p[i].1)),
            None => ("-".into(), "-".into()),
        };
        out += &format!(
            "{:<10} {:>12.4e} {:>12} {:>8}\n",
            format!("MSE {axis}"),
            value,
            reported,
            ratio
        );
    }
    if result.lost_ticks > 0 {
        out += &format!(
            "lost ticks: {} (a sample missing or refused; not in the MSEs)\n",
            result.lost_ticks
        );
    }
    let g = &m.mse_global;
    out += &format!(
        "global-frame MSE x {:.4e}, y {:.4e}, theta {:.4e}; max position error {:.4e} m\n",
        g.x, g.y, g.theta, m.max_error.position
    );
    out
}

pub fn json(scenario: &Scenario, result: &EpisodeResult) -> Value {
    let p = result.final_pose;
    json!({
        "scenario": scenario.name,
        "source": scenario.source,
        "controller": controller_label(scenario),
        "steps": result.metrics.steps,
        "mse": result.metrics.mse,
        "mse_global": result.metrics.mse_global,
        "max_error": result.metrics.max_error,
        "diverged": result.diverged,
        "lost_ticks": result.lost_ticks,
        "final_pose": {"x": p.x, "y": p.y, "theta": p.theta},
        "paper": scenario.paper.as_ref().map(|p| json!({"source": p.source, "mse": p.mse})),
    })
}

/// A table printed on the terminal and rendered into the HTML report.
#[derive(Debug, Clone, Default)]
pub struct Table {
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

impl Table {
    pub fn new(header: &[&str]) -> Self {
        Table {
            header: header.iter().map(|h| h.to_string()).collect(),
            rows: Vec::new(),
        }
    }

    pub fn push(&mut self, row: Vec<String>) {
        self.rows.push(row);
    }

    /// Columns padded to their widest cell; the first left-aligned, the rest right-aligned.
    pub fn text(&self) -> String {
        let cells = std::iter::once(&self.header).chain(&self.rows);
        let mut widths = vec![0; self.header.len()];
        for row in cells.clone() {
            for (w, cell) in widths.iter_mut().zip(row) {
                *w = (*w).max(cell.chars().count());
            }
        }
        let mut out = String::new();
        for row in cells {
            let line: Vec<String> = row
                .iter()
                .zip(&widths)
                .enumerate()
                .map(|(i, (cell, &w))| {
                    if i == 0 {
                        format!("{cell:<w$}")
                    } else {
                        format!("{cell:>w$}")
                    }
                })
                .collect();
            out += line.join("  ").trim_end();
            out.push('\n');
        }
        out
    }
}

/// The result of a study: what it did, its table, its data and its figures.
pub struct StudyOutcome {
    pub title: String,
    /// One paragraph: the setup, so the table can be read alone.
    pub setup: String,
    pub table: Table,
    /// The table summed up, where its rows are many.
    pub summary: Option<Table>,
    pub json: Value,
    /// Output directory with the study's CSV and figures.
    pub dir: std::path::PathBuf,
    /// PNG figures, for the report.
    pub figures: Vec<std::path::PathBuf>,
}

impl StudyOutcome {
    /// Prints the JSON, or the setup, the table and where the files went.
    pub fn print(&self, json_output: bool) {
        if json_output {
            println!("{}", self.json);
            return;
        }
        println!("{}\n{}\n", self.title, self.setup);
        print!("{}", self.table.text());
        if let Some(summary) = &self.summary {
            print!("\n{}", summary.text());
        }
        println!("files: {}", self.dir.display());
    }
}
