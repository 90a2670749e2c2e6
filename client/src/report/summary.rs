//! The summary tables: one row per study and solver or design with its headline figures, as
//! markdown and as plain text for the terminal.

use super::words::{num, us};
use super::{tracking_cases, Studies};

/// Rows of the summary: (study, who, figures...).
fn summary_rows(s: &Studies<'_>) -> (Vec<&'static str>, Vec<[String; 6]>) {
    let head = vec![
        "study",
        "solver / design / ρ",
        "metric 1",
        "metric 2",
        "metric 3",
        "metric 4",
    ];
    let mut rows = Vec::new();
    for (case, r) in tracking_cases(s) {
        for run in &r.runs {
            let rmse = run
                .outputs
                .iter()
                .map(|o| format!("{:.4}", o.rmse))
                .collect::<Vec<_>>()
                .join("/");
            let maxe = run
                .outputs
                .iter()
                .map(|o| format!("{:.4}", o.max_error))
                .collect::<Vec<_>>()
                .join("/");
            let sat = run
                .inputs
                .iter()
                .map(|u| format!("{:.1}", u.saturated_fraction * 100.0))
                .collect::<Vec<_>>()
                .join("/");
            rows.push([
                format!("tracking ({case})"),
                run.solver.clone(),
                format!("RMSE {rmse} m"),
                format!("max err {maxe} m"),
                format!("saturated {sat} %"),
                format!(
                    "p50 {}, p99 {}",
                    us(run.solve_time.p50),
                    us(run.solve_time.p99)
                ),
            ]);
        }
    }
    let predictions = s
        .prediction
        .map(|r| (s.prediction_plant.map(|p| p.short), r))
        .into_iter()
        .chain(s.prediction_other.map(|(p, r)| (Some(p.short), r)));
    for (plant, r) in predictions {
        let study = match plant {
            Some(p) => format!("prediction ({p})"),
            None => "prediction".to_string(),
        };
        for d in &r.designs {
            let over_seeds = r
                .seeds
                .as_ref()
                .and_then(|s| s.designs.iter().find(|x| x.design == d.design))
                .filter(|x| x.position_rmse.len() == d.position_rmse.len());
            let mut cells: Vec<String> = match (&d.skipped, over_seeds) {
                (Some(_), _) => vec!["skipped".into()],
                (None, Some(x)) => r
                    .horizons
                    .iter()
                    .zip(&x.position_rmse)
                    .map(|(h, iv)| {
                        format!(
                            "{h} s: {:.2} [{:.2}, {:.2}] mm",
                            iv.mean * 1e3,
                            iv.low * 1e3,
                            iv.high * 1e3
                        )
                    })
                    .collect(),
                (None, None) => r
                    .horizons
                    .iter()
                    .zip(&d.position_rmse)
                    .map(|(h, v)| format!("{h} s: {:.2} mm", v * 1e3))
                    .collect(),
            };
            cells.resize(4, String::new());
            if r.horizons.len() > 4 && d.skipped.is_none() {
                cells[3] = format!("… ({} horizons)", r.horizons.len());
            }
            rows.push([
                study.clone(),
                d.design.clone(),
                cells[0].clone(),
                cells[1].clone(),
                cells[2].clone(),
                cells[3].clone(),
            ]);
        }
    }
    if let Some(r) = s.ltr {
        for p in &r.points {
            rows.push([
                "ltr".into(),
                format!("ρ = {:e}", p.rho),
                format!("e_LTR {}", num(p.ltr_error)),
                format!("loop err {}", num(p.loop_error)),
                format!("peak S {}", num(p.sweep.peak_sensitivity)),
                format!("peak T {}", num(p.sweep.peak_complementary)),
            ]);
        }
    }
    (head, rows)
}

/// The summary as a Markdown table.
pub fn summary_markdown(s: &Studies<'_>) -> String {
    let (head, rows) = summary_rows(s);
    if rows.is_empty() {
        return "No study was given.\n".into();
    }
    let mut md = format!("| {} |\n", head.join(" | "));
    md.push_str(&format!("|{}\n", " --- |".repeat(head.len())));
    for r in rows {
        md.push_str(&format!("| {} |\n", r.join(" | ")));
    }
    md
}

/// The summary as an aligned plain-text table for the terminal.
pub fn summary_table(s: &Studies<'_>) -> String {
    let (head, rows) = summary_rows(s);
    if rows.is_empty() {
        return "no study\n".into();
    }
    let mut width: Vec<usize> = head.iter().map(|h| h.chars().count()).collect();
    for r in &rows {
        for (w, c) in width.iter_mut().zip(r) {
            *w = (*w).max(c.chars().count());
        }
    }
    let line = |cells: Vec<&str>| {
        let mut l = String::new();
        for (i, (c, w)) in cells.iter().zip(&width).enumerate() {
            if i > 0 {
                l.push_str("  ");
            }
            l.push_str(c);
            if i + 1 < cells.len() {
                l.push_str(&" ".repeat(w - c.chars().count()));
            }
        }
        l.trim_end().to_string() + "\n"
    };
    let mut out = line(head.clone());
    out.push_str(&line(
        width
            .iter()
            .map(|w| "-".repeat(*w))
            .collect::<Vec<_>>()
            .iter()
            .map(String::as_str)
            .collect(),
    ));
    for r in &rows {
        out.push_str(&line(r.iter().map(String::as_str).collect()));
    }
    out
}
