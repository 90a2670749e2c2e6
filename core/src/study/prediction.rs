//! The `prediction` study (paper Fig. 3): open-loop output prediction per observer design on the
//! data of one driving closed loop (docs/quadrotor.md).

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::estimator::{add_into, matvec, Estimator, Summation};
use crate::lti::Mat;
use crate::reference::{Reference, ReferenceSpec};
use crate::session::{Prepared, Session, SolverKind};
use crate::sim::{Simulator, TruePlant};
use crate::tuning::{
    self, DisturbanceModel, EstimateForm, Formulation, ObserverSpec, Plant, TunedController,
    TuningError, TuningSpec, WeightPreset,
};

use super::seeds::{DesignSeeds, PredictionSeeds, PREDICTION_BASELINE};
use super::stats::SeedInterval;
use super::{
    check_compatible, invalid, per_channel, report, solver_name, steps_for, Progress, StudyError,
    PROGRESS_EVERY_MAX,
};

/// An observer design compared by the `prediction` study.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ObserverDesign {
    /// The proposed observer: J(s) by loop shaping with this W1 preset (not `Custom`).
    LoopShaping(WeightPreset),
    /// A Kalman baseline with this disturbance model.
    Kalman(DisturbanceModel),
}

impl ObserverDesign {
    /// The API name: `inverse`, `input_disturbance`, `static`, `kalman_nominal`,
    /// `kalman_output_integrators`, `kalman_input_integrators`.
    pub fn name(&self) -> &'static str {
        match self {
            ObserverDesign::LoopShaping(WeightPreset::Inverse) => "inverse",
            ObserverDesign::LoopShaping(WeightPreset::InputDisturbance) => "input_disturbance",
            ObserverDesign::LoopShaping(WeightPreset::Static) => "static",
            ObserverDesign::LoopShaping(WeightPreset::Custom) => "custom",
            ObserverDesign::Kalman(DisturbanceModel::None) => "kalman_nominal",
            ObserverDesign::Kalman(DisturbanceModel::OutputIntegrators) => {
                "kalman_output_integrators"
            }
            ObserverDesign::Kalman(DisturbanceModel::InputIntegrators) => {
                "kalman_input_integrators"
            }
        }
    }

    /// The three W1 presets and the three Kalman baselines.
    pub fn all() -> Vec<ObserverDesign> {
        vec![
            ObserverDesign::LoopShaping(WeightPreset::Inverse),
            ObserverDesign::LoopShaping(WeightPreset::InputDisturbance),
            ObserverDesign::LoopShaping(WeightPreset::Static),
            ObserverDesign::Kalman(DisturbanceModel::None),
            ObserverDesign::Kalman(DisturbanceModel::OutputIntegrators),
            ObserverDesign::Kalman(DisturbanceModel::InputIntegrators),
        ]
    }
}

/// Parameters of the `prediction` study.
#[derive(Debug, Clone, PartialEq)]
pub struct PredictionParams {
    /// The plant simulated.
    pub truth: TruePlant,
    /// The reference the driving closed loop follows.
    pub reference: ReferenceSpec,
    /// The designs compared.
    pub designs: Vec<ObserverDesign>,
    /// The controller whose closed loop (unconstrained law, preview) drives the true plant.
    pub driver: ObserverDesign,
    /// Prediction horizons, s (rounded to whole samples, at least one).
    pub horizons: Vec<f64>,
    /// Simulated duration, s (`None` = the reference's duration).
    pub duration: Option<f64>,
    /// Instants before this time are not scored (the observers' start-up transient), s.
    pub warmup: f64,
    /// Correlation time τ_d of the Kalman random-walk disturbance states, s (see
    /// [`kalman_covariances`]).
    pub kalman_disturbance_time: f64,
    /// Use the nominal plant's input-gain tables on the known inputs (`B(u)`, docs/method.md §4) in the
    /// observers and the predictions.
    pub schedule_input_gain: bool,
    /// Number of example prediction traces per design (evenly spread over the scored instants).
    pub traces: usize,
    /// Noise seeds to rerun the study with (docs/method.md §15); empty = the true plant's own
    /// seed, once. At most [`super::MAX_SEEDS`], all different.
    pub seeds: Vec<u64>,
}

impl PredictionParams {
    /// All designs, driven by the `input_disturbance` controller, horizons 0.6/1.5/3 s, 5 s warm-up,
    /// τ_d = 1 s, scheduled input gain, 4 traces, the true plant's own seed.
    pub fn new(truth: TruePlant, reference: ReferenceSpec) -> Self {
        Self {
            truth,
            reference,
            designs: ObserverDesign::all(),
            driver: ObserverDesign::LoopShaping(WeightPreset::InputDisturbance),
            horizons: vec![0.6, 1.5, 3.0],
            duration: None,
            warmup: 5.0,
            kalman_disturbance_time: 1.0,
            schedule_input_gain: true,
            traces: 4,
            seeds: Vec::new(),
        }
    }
}

/// An example open-loop prediction from one instant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredictionTrace {
    /// The instant the observer loop is opened, s.
    pub start_time: f64,
    /// Times of the predicted samples, s.
    pub time: Vec<f64>,
    /// Predicted measured outputs `predicted[i][h]`.
    pub predicted: Vec<Vec<f64>>,
    /// Noise-free true measured outputs `actual[i][h]`.
    pub actual: Vec<Vec<f64>>,
}

/// One design's prediction errors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DesignPrediction {
    /// Design name.
    pub design: String,
    /// Why the design was left out (it does not tune on this plant), or `None`.
    pub skipped: Option<String>,
    /// Disturbance states d of the design.
    pub disturbance_states: usize,
    /// RMSE of the positions per horizon (RMS over the position outputs), m.
    pub position_rmse: Vec<f64>,
    /// RMSE per horizon and measured output `output_rmse[h][i]`.
    pub output_rmse: Vec<Vec<f64>>,
    /// Example traces.
    pub traces: Vec<PredictionTrace>,
}

/// The `prediction` report (paper Fig. 3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredictionReport {
    /// Horizons requested, s.
    pub horizons: Vec<f64>,
    /// The same in samples.
    pub horizon_steps: Vec<usize>,
    /// Measured outputs counted as positions (rows of C_meas that are rows of C_control; all
    /// measured outputs when none is).
    pub position_outputs: Vec<usize>,
    /// Number of scored instants.
    pub instants: usize,
    /// The driving controller.
    pub driver: String,
    /// Whether `B(u)` was scheduled in the observers and predictions.
    pub schedule_input_gain: bool,
    /// Per design, in request order.
    pub designs: Vec<DesignPrediction>,
    /// What the driving loop did (for context): fraction of samples with a saturated input.
    pub driver_saturated_fraction: f64,
    /// Driving loop noise-free measured outputs `y[i][k]` (for plotting the traces in context).
    pub measured: Vec<Vec<f64>>,
    /// Sample times, s.
    pub time: Vec<f64>,
    /// The figures over the seeds, when the study ran more than one (the rest of the report is
    /// the first seed's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seeds: Option<PredictionSeeds>,
}

/// The spec of `design` derived from `base` (loop-shaping parameters taken from `base.observer`
/// when it is a loop-shaping spec, else the paper's ω_B rules cannot be guessed: an error).
fn design_spec(
    base: &TuningSpec,
    design: ObserverDesign,
    kalman: Option<(Mat, Mat)>,
) -> Result<TuningSpec, StudyError> {
    let mut spec = base.clone();
    spec.observer = match design {
        ObserverDesign::LoopShaping(WeightPreset::Custom) => return Err(invalid(
            "designs",
            "the custom preset is not a study design (give its controller to the tracking study)",
        )),
        ObserverDesign::LoopShaping(preset) => match &base.observer {
            ObserverSpec::LoopShaping {
                bandwidth,
                integral_bandwidth,
                gamma_factor,
                w2,
                ..
            } => ObserverSpec::LoopShaping {
                bandwidth: *bandwidth,
                preset,
                integral_bandwidth: *integral_bandwidth,
                gamma_factor: *gamma_factor,
                w1: None,
                input_weight: None,
                w2: w2.clone(),
            },
            ObserverSpec::Kalman { .. } => return Err(invalid(
                "spec.observer",
                "the loop-shaping designs take ω_B, ω_I and the γ factor from a loop-shaping spec",
            )),
        },
        ObserverDesign::Kalman(disturbance) => ObserverSpec::Kalman {
            process_noise: kalman.as_ref().map(|k| k.0.clone()),
            measurement_noise: kalman.map(|k| k.1),
            disturbance,
        },
    };
    Ok(spec)
}

/// The Kalman baselines' covariances from the true plant (a documented choice):
/// measurement `V = diag(σ_i²)` (the sim's noise, floored at 1e-12); the plant-state process noise
/// is an input-equivalent white noise held over the sample, `Q_nn = B_nk Σ_w B_nkᵀ + 1e-9 I`, with
/// `σ_w,i² = d_i² + ((f_i − 1)·0.5)²` (the constant disturbance plus the gain mismatch at half
/// scale); disturbance states are random walks that can drift by their scale within τ_d:
/// input integrators `Σ_w·Ts/τ_d`, output integrators `σ_i²·Ts/τ_d` (the output's noise level).
pub fn kalman_covariances(
    truth: &TruePlant,
    b_nk: &Mat,
    c_dk: &Mat,
    disturbance: DisturbanceModel,
    ts: f64,
    tau_d: f64,
) -> (Mat, Mat) {
    let (n, m, l) = (b_nk.nrows(), b_nk.ncols(), truth.noutputs());
    let sw: Vec<f64> = (0..m)
        .map(|i| {
            let d = truth.disturbance.get(i).copied().unwrap_or(0.0);
            let f = truth.gain_factor.get(i).copied().unwrap_or(1.0);
            d * d + ((f - 1.0) * 0.5).powi(2)
        })
        .collect();
    let sigma_w = Mat::from_diagonal(&nalgebra::DVector::from_vec(sw.clone()));
    let v_diag: Vec<f64> = truth.noise_std.iter().map(|s| (s * s).max(1e-12)).collect();
    let v = Mat::from_diagonal(&nalgebra::DVector::from_vec(v_diag.clone()));
    let d = match disturbance {
        DisturbanceModel::None => 0,
        DisturbanceModel::OutputIntegrators => c_dk.ncols(),
        DisturbanceModel::InputIntegrators => m,
    };
    let mut q = Mat::zeros(n + d, n + d);
    let qn = b_nk * &sigma_w * b_nk.transpose() + Mat::identity(n, n) * 1e-9;
    q.view_mut((0, 0), (n, n)).copy_from(&qn);
    let rate = ts / tau_d;
    match disturbance {
        DisturbanceModel::None => {}
        DisturbanceModel::InputIntegrators => {
            for (i, s) in sw.iter().enumerate() {
                q[(n + i, n + i)] = s.max(1e-12) * rate;
            }
        }
        DisturbanceModel::OutputIntegrators => {
            for k in 0..d {
                let row = (0..l).find(|&r| c_dk[(r, k)] != 0.0).unwrap_or(0);
                q[(n + k, n + k)] = v_diag.get(row).copied().unwrap_or(1e-12) * rate;
            }
        }
    }
    (q, v)
}

fn tune_design(
    plant: &Plant,
    base: &TuningSpec,
    design: ObserverDesign,
    params: &PredictionParams,
) -> Result<TunedController, StudyError> {
    let wrap = |source: TuningError| StudyError::Tuning {
        design: design.name().into(),
        source,
    };
    let spec = match design {
        ObserverDesign::Kalman(dist) => {
            // Tune once with the defaults to learn the disturbance structure, then with the
            // study's covariances.
            let probe = tuning::tune_without_sweep(plant, &design_spec(base, design, None)?)
                .map_err(wrap)?;
            let cov = kalman_covariances(
                &params.truth,
                &probe.observer.b_nk,
                &probe.observer.c_dk,
                dist,
                base.sample_time,
                params.kalman_disturbance_time,
            );
            design_spec(base, design, Some(cov))?
        }
        ObserverDesign::LoopShaping(_) => design_spec(base, design, None)?,
    };
    tuning::tune_without_sweep(plant, &spec).map_err(wrap)
}

/// The `prediction` study (paper Fig. 3): drive `truth` in closed loop with the `driver` controller
/// following the reference; run every design's observer (eq. 8, fed the measured outputs and the
/// applied inputs) on the same data; at every instant after the warm-up open the observer loop and
/// predict the measured outputs `h` samples ahead with the design's own `A_aug, B_aug, C_aug` from
/// the filtered estimate `x̂(k|k)` and the known future inputs; compare with the noise-free true
/// outputs. Designs that do not tune on the plant are reported as skipped.
///
/// With several `seeds` the driving loop and the designs rerun on the noise of each (the tuning is
/// done once) and the report is the first seed's with the `seeds` section (see [`super::seeds`]).
pub fn prediction(
    plant: &Plant,
    spec: &TuningSpec,
    params: &PredictionParams,
    progress: Progress<'_>,
) -> Result<PredictionReport, StudyError> {
    let seeds = super::seeds::resolve(&params.seeds, params.truth.seed)?;
    let setup = setup(plant, spec, params, progress)?;
    let n = seeds.len();
    let mut reps = Vec::with_capacity(n);
    for (i, &seed) in seeds.iter().enumerate() {
        let truth = TruePlant {
            seed,
            ..params.truth.clone()
        };
        let suffix = if n > 1 {
            format!(" (seed {}/{n})", i + 1)
        } else {
            String::new()
        };
        let sub = |f: f64, stage: &str| {
            progress(
                0.1 + 0.9 * (i as f64 + (f - 0.1) / 0.9) / n as f64,
                &format!("{stage}{suffix}"),
            )
        };
        reps.push(run_seed(plant, spec, params, &setup, &truth, &sub)?);
    }
    let summary = (n > 1).then(|| prediction_seeds(&seeds, &reps));
    let mut first = reps.swap_remove(0);
    first.seeds = summary;
    report(progress, 1.0, "prediction: done")?;
    Ok(first)
}

/// What every seed of a prediction study shares: the checked request, the tuned driver and designs.
struct Setup {
    horizon_steps: Vec<usize>,
    h_max: usize,
    driver: Arc<TunedController>,
    reference: Reference,
    steps: usize,
    warm: usize,
    tuned: Vec<Result<TunedController, String>>,
}

fn setup(
    plant: &Plant,
    spec: &TuningSpec,
    params: &PredictionParams,
    progress: Progress<'_>,
) -> Result<Setup, StudyError> {
    let ts = spec.sample_time;
    if !(ts.is_finite() && ts > 0.0) {
        return Err(invalid("spec.sample_time", "must be finite and > 0"));
    }
    if params.designs.is_empty() {
        return Err(invalid("designs", "name at least one observer design"));
    }
    if params.horizons.is_empty() {
        return Err(invalid("horizons", "name at least one horizon"));
    }
    let mut horizon_steps = Vec::with_capacity(params.horizons.len());
    for (i, &h) in params.horizons.iter().enumerate() {
        if !(h.is_finite() && h > 0.0) {
            return Err(invalid(
                format!("horizons[{i}]"),
                format!("must be finite and > 0, got {h}"),
            ));
        }
        let k = (h / ts).round();
        if k > crate::reference::MAX_SAMPLES as f64 {
            return Err(invalid(
                format!("horizons[{i}]"),
                format!(
                    "{h} s is more than {} samples",
                    crate::reference::MAX_SAMPLES
                ),
            ));
        }
        horizon_steps.push((k as usize).max(1));
    }
    if !(params.warmup.is_finite() && params.warmup >= 0.0) {
        return Err(invalid("warmup", "must be finite and >= 0"));
    }
    if !(params.kalman_disturbance_time.is_finite() && params.kalman_disturbance_time > 0.0) {
        return Err(invalid("kalman_disturbance_time", "must be finite and > 0"));
    }
    params.truth.validate()?;
    let h_max = horizon_steps.iter().copied().max().unwrap_or(1);
    report(progress, 0.0, "prediction: tuning")?;
    // The driving loop.
    check_compatible(plant, &params.truth)?;
    let driver = Arc::new(tune_design(plant, spec, params.driver, params)?);
    let reference = Reference::build(&params.reference, ts)?;
    if reference.dim() != plant.ncontrolled() {
        return Err(invalid(
            "reference",
            format!(
                "has {} values per sample, the plant has {} controlled outputs",
                reference.dim(),
                plant.ncontrolled()
            ),
        ));
    }
    if driver.spec.formulation != Formulation::Tracking {
        return Err(invalid(
            "spec.formulation",
            "the driving closed loop needs the tracking form",
        ));
    }
    let steps = steps_for(params.duration, &reference, ts)?;
    let warm = (params.warmup / ts).ceil().min(usize::MAX as f64) as usize;
    if warm.saturating_add(h_max) >= steps {
        return Err(invalid(
            "duration",
            format!(
                "{steps} samples leave no instant to score after the {warm}-sample warm-up with a \
                 {h_max}-sample horizon"
            ),
        ));
    }
    // Tune all designs before the (longer) simulation so a bad request fails early.
    let mut tuned: Vec<Result<TunedController, String>> = Vec::with_capacity(params.designs.len());
    for (i, &d) in params.designs.iter().enumerate() {
        report(
            progress,
            0.1 * i as f64 / params.designs.len() as f64,
            "prediction: tuning",
        )?;
        match tune_design(plant, spec, d, params) {
            Ok(c) => tuned.push(Ok(c)),
            Err(StudyError::Tuning { source, .. }) if !source.is_invalid_argument() => {
                tuned.push(Err(source.to_string()))
            }
            Err(e) => return Err(e),
        }
    }
    Ok(Setup {
        horizon_steps,
        h_max,
        driver,
        reference,
        steps,
        warm,
        tuned,
    })
}

/// One seed of the prediction study: the driving loop on `truth` and every design on its data.
fn run_seed(
    plant: &Plant,
    spec: &TuningSpec,
    params: &PredictionParams,
    setup: &Setup,
    truth: &TruePlant,
    progress: Progress<'_>,
) -> Result<PredictionReport, StudyError> {
    let ts = spec.sample_time;
    let Setup {
        horizon_steps,
        h_max,
        driver,
        reference,
        steps,
        warm,
        tuned,
    } = setup;
    let (h_max, steps, warm) = (*h_max, *steps, *warm);
    let prep = Arc::new(
        Prepared::new(Arc::clone(driver))
            .map_err(|e| StudyError::Numerical(format!("preparing the driver: {e}")))?,
    );
    let mut sess = Session::open(prep, SolverKind::UnconstrainedLs, &[], &[])
        .map_err(|e| StudyError::Numerical(format!("opening the driving session: {e}")))?;
    let mut sim = Simulator::new(truth, ts)?;
    // The driving loop (as `run_loop`, keeping the noisy measurements the observers are fed).
    let horizon = driver.spec.horizon;
    let mut y_meas = Vec::with_capacity(steps);
    let mut y_clean = Vec::with_capacity(steps);
    let mut u_app = Vec::with_capacity(steps);
    let mut sat = 0usize;
    let mut r = Vec::new();
    let every = (steps / 50).clamp(1, PROGRESS_EVERY_MAX);
    for k in 0..steps {
        if k % every == 0 {
            report(
                progress,
                0.1 + 0.4 * k as f64 / steps as f64,
                "prediction: driving loop",
            )?;
        }
        let y = sim.measure();
        y_clean.push(sim.measured_clean());
        reference.preview_into(k, horizon, &mut r);
        let out = sess
            .step(k as u64 + 1, &y, &r, None)
            .map_err(|source| StudyError::Session {
                solver: solver_name(SolverKind::UnconstrainedLs).into(),
                step: k,
                source,
            })?;
        let ua = sim.advance(&out.u)?;
        if ua != out.u {
            sat += 1;
        }
        y_meas.push(y);
        u_app.push(ua);
    }
    // The known inputs as the observers' model sees them.
    let gains = &plant.input_gain;
    let u_model: Vec<Vec<f64>> = u_app
        .iter()
        .map(|u| {
            u.iter()
                .enumerate()
                .map(|(i, &v)| {
                    if params.schedule_input_gain {
                        gains.get(i).map_or(1.0, |t| t.relative(v)) * v
                    } else {
                        v
                    }
                })
                .collect()
        })
        .collect();
    // Position outputs.
    let mut position_outputs: Vec<usize> = (0..plant.noutputs())
        .filter(|&i| {
            (0..plant.ncontrolled()).any(|j| {
                (0..plant.nstates())
                    .all(|c| (plant.c_meas[(i, c)] - plant.c_control[(j, c)]).abs() <= 1e-12)
            })
        })
        .collect();
    if position_outputs.is_empty() {
        position_outputs = (0..plant.noutputs()).collect();
    }
    let scored: Vec<usize> = (warm..steps - h_max).collect();
    let trace_at: Vec<usize> = if params.traces == 0 {
        Vec::new()
    } else {
        (0..params.traces.min(scored.len()))
            .map(|t| scored[(t * scored.len()) / params.traces.min(scored.len())])
            .collect()
    };
    let mut designs = Vec::with_capacity(tuned.len());
    let nd = tuned.len() as f64;
    for (di, (design, t)) in params.designs.iter().zip(tuned).enumerate() {
        report(
            progress,
            0.5 + 0.5 * di as f64 / nd,
            &format!("prediction: {}", design.name()),
        )?;
        let ctrl = match t {
            Ok(c) => c,
            Err(reason) => {
                designs.push(DesignPrediction {
                    design: design.name().into(),
                    skipped: Some(reason.clone()),
                    disturbance_states: 0,
                    position_rmse: Vec::new(),
                    output_rmse: Vec::new(),
                    traces: Vec::new(),
                });
                continue;
            }
        };
        let obs = &ctrl.observer;
        let (a, b, c) = (obs.a_aug(), obs.b_aug(), obs.c_aug());
        let ny = c.nrows();
        // Filtered estimates x̂(k|k) (eq. 8 with the known inputs as the model sees them).
        let mut est = Estimator::new(obs, EstimateForm::Filtered).with_summation(Summation::ByTerm);
        let diverged = || {
            StudyError::Numerical(format!(
                "the {} observer diverged on the study data",
                design.name()
            ))
        };
        let mut xf = Vec::with_capacity(steps);
        for k in 0..steps {
            let f = est.correct(&y_meas[k]).map_err(|_| diverged())?;
            xf.push(f.to_vec());
            est.predict(&u_model[k]).map_err(|_| diverged())?;
        }
        let mut se = vec![vec![0.0; ny]; horizon_steps.len()];
        let mut traces = Vec::new();
        // open-loop rollout buffers: x, A x + B u, the B u term, the predicted output
        let (mut x, mut x_next) = (vec![0.0; a.nrows()], vec![0.0; a.nrows()]);
        let (mut term, mut yh) = (vec![0.0; a.nrows()], vec![0.0; ny]);
        for &k in &scored {
            x.copy_from_slice(&xf[k]);
            let want_trace = trace_at.contains(&k);
            let mut pred = vec![Vec::with_capacity(h_max); ny];
            let mut act = vec![Vec::with_capacity(h_max); ny];
            for h in 1..=h_max {
                matvec(&a, &x, &mut x_next);
                matvec(&b, &u_model[k + h - 1], &mut term);
                add_into(&mut x_next, &term);
                std::mem::swap(&mut x, &mut x_next);
                matvec(&c, &x, &mut yh);
                for (hi, &hs) in horizon_steps.iter().enumerate() {
                    if hs == h {
                        for i in 0..ny {
                            let e = yh[i] - y_clean[k + h][i];
                            se[hi][i] += e * e;
                        }
                    }
                }
                if want_trace {
                    for i in 0..ny {
                        pred[i].push(yh[i]);
                        act[i].push(y_clean[k + h][i]);
                    }
                }
            }
            if want_trace {
                traces.push(PredictionTrace {
                    start_time: k as f64 * ts,
                    time: (1..=h_max).map(|h| (k + h) as f64 * ts).collect(),
                    predicted: pred,
                    actual: act,
                });
            }
        }
        let count = scored.len() as f64;
        let output_rmse: Vec<Vec<f64>> = se
            .iter()
            .map(|row| row.iter().map(|s| (s / count).sqrt()).collect())
            .collect();
        let position_rmse = se
            .iter()
            .map(|row| {
                (position_outputs.iter().map(|&i| row[i]).sum::<f64>()
                    / (count * position_outputs.len() as f64))
                    .sqrt()
            })
            .collect();
        designs.push(DesignPrediction {
            design: design.name().into(),
            skipped: None,
            disturbance_states: obs.a_dk.nrows(),
            position_rmse,
            output_rmse,
            traces,
        });
    }
    Ok(PredictionReport {
        horizons: params.horizons.clone(),
        horizon_steps: horizon_steps.clone(),
        position_outputs,
        instants: scored.len(),
        driver: params.driver.name().into(),
        schedule_input_gain: params.schedule_input_gain,
        designs,
        driver_saturated_fraction: sat as f64 / steps as f64,
        measured: per_channel(&y_clean),
        time: (0..steps).map(|k| k as f64 * ts).collect(),
        seeds: None,
    })
}

/// Summarise the per-seed prediction reports (same designs and horizons, seed order).
fn prediction_seeds(seeds: &[u64], reps: &[PredictionReport]) -> PredictionSeeds {
    let first = &reps[0];
    let base = first
        .designs
        .iter()
        .position(|d| d.design == PREDICTION_BASELINE && d.skipped.is_none());
    let nh = first.horizons.len();
    let per_seed = |di: usize, h: usize| -> Vec<f64> {
        reps.iter()
            .map(|r| r.designs[di].position_rmse[h])
            .collect()
    };
    let designs = first
        .designs
        .iter()
        .enumerate()
        .map(|(di, d)| {
            if d.skipped.is_some() {
                return DesignSeeds {
                    design: d.design.clone(),
                    position_rmse: Vec::new(),
                    advantage: Vec::new(),
                };
            }
            let position_rmse = (0..nh).map(|h| SeedInterval::of(per_seed(di, h))).collect();
            let advantage = match base {
                Some(b) if b != di => (0..nh)
                    .map(|h| SeedInterval::ratio(&per_seed(b, h), &per_seed(di, h)))
                    .collect(),
                _ => Vec::new(),
            };
            DesignSeeds {
                design: d.design.clone(),
                position_rmse,
                advantage,
            }
        })
        .collect();
    PredictionSeeds {
        seeds: seeds.to_vec(),
        baseline: base.map(|b| first.designs[b].design.clone()),
        designs,
    }
}
