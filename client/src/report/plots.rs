//! The figures of the report: every plot the studies allow, drawn into the output directory.

use std::path::Path;

use super::{case_label, tracking_cases, ReportError, Studies};
use crate::plot::{self, Format, PlotError};

/// A plot of the report: its file name (in the output directory) and caption.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotFile {
    /// File name, e.g. `tracking_aggressive_xy.svg`.
    pub file: String,
    /// Caption (also the image's alt text).
    pub caption: String,
}

/// Draw every plot the studies allow into `dir`; returns them in report order.
pub fn write_plots(
    s: &Studies<'_>,
    dir: &Path,
    format: Format,
) -> Result<Vec<PlotFile>, ReportError> {
    let ext = format.extension();
    let mut out = Vec::new();
    let mut run = |stem: String, caption: String, f: &dyn Fn(&Path) -> Result<(), PlotError>| {
        let file = format!("{stem}.{ext}");
        f(&dir.join(&file)).map_err(|source| ReportError::Plot {
            file: file.clone(),
            source,
        })?;
        out.push(PlotFile { file, caption });
        Ok::<(), ReportError>(())
    };
    for (case, r) in tracking_cases(s) {
        let label = case_label(case);
        if r.reference.len() >= 2 {
            run(
                format!("tracking_{case}_xy"),
                format!("XY path per solver against the reference, {label}"),
                &|p| plot::tracking_xy(r, &label, p, format),
            )?;
        }
        run(
            format!("tracking_{case}_outputs"),
            if r.output_bounds.is_some() {
                format!(
                    "Controlled outputs z_i(t) per solver against r_i(t), with the output limits \
                     (dashed), {label}"
                )
            } else {
                format!("Controlled outputs z_i(t) per solver against r_i(t), {label}")
            },
            &|p| plot::tracking_outputs(r, &label, p, format),
        )?;
        run(
            format!("tracking_{case}_inputs"),
            format!("Commanded and applied inputs per solver with the actuator bounds (dashed), {label}"),
            &|p| plot::tracking_inputs(r, &label, p, format),
        )?;
        if r.rate_bounds.is_some() {
            run(
                format!("tracking_{case}_rates"),
                format!(
                    "Input increments Δu per solver, commanded and applied, with the rate limits \
                     (dashed), {label}"
                ),
                &|p| plot::tracking_rates(r, &label, p, format),
            )?;
        }
        if plot::has_slack(r) {
            run(
                format!("tracking_{case}_slack"),
                format!("Largest slack of the softened output limits per step, {label}"),
                &|p| plot::tracking_slack(r, &label, p, format),
            )?;
        }
        run(
            format!("tracking_{case}_solve_time"),
            format!("Per-step solve time per solver (log bins) and the paper's 5 ms, {label}"),
            &|p| plot::solve_time_histogram(r, &label, p, format),
        )?;
    }
    let predictions = s
        .prediction
        .map(|r| ("prediction", s.prediction_plant, r))
        .into_iter()
        .chain(
            s.prediction_other
                .map(|(p, r)| ("other_prediction", Some(p), r)),
        );
    for (stem, plant, r) in predictions {
        let on = plant.map_or(String::new(), |p| format!(", true plant: {}", p.short));
        let seeds = r.seeds.as_ref().map_or(1, |s| s.seeds.len());
        let over = if seeds > 1 {
            format!(", mean over {seeds} seeds with its 95 % interval")
        } else {
            String::new()
        };
        run(
            format!("{stem}_rmse"),
            format!(
                "Position RMSE of the open-loop prediction per observer design and horizon \
                 (Fig. 3){over}{on}"
            ),
            &|p| plot::prediction_rmse_on(r, plant.map(|l| l.short), p, format),
        )?;
        let designs = plot::trace_designs(r);
        if !designs.is_empty() {
            let first = if seeds > 1 { " (the first seed)" } else { "" };
            run(
                format!("{stem}_traces"),
                format!(
                    "Example open-loop predictions against the noise-free outputs{first}: {}{on}",
                    designs.join(", ")
                ),
                &|p| plot::prediction_traces_of(r, &designs, p, format),
            )?;
        }
    }
    if let Some(r) = s.ltr {
        run(
            "ltr_loops".into(),
            "σ_max of the desired loop L_DFL and of the actual loop L_AFL (and of T) vs ω, per ρ"
                .into(),
            &|p| plot::ltr_loops(r, p, format),
        )?;
        if r.points.iter().any(|p| p.rho > 0.0) {
            run(
                "ltr_error".into(),
                "Recovery error e_LTR and loop error vs ρ (log-log)".into(),
                &|p| plot::ltr_error(r, p, format),
            )?;
        }
    }
    Ok(out)
}
