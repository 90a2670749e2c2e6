//! The plant's model in the three request forms — continuous state space (`plant.model`), a
//! transfer matrix (`plant.transfer_matrix`) and a discrete-time model (`plant.discrete`) — as one
//! continuous-time state space (docs/method.md §1.1). Realisation and d2c are the core's
//! (`lti::TransferMatrix::realize`, `lti::d2c_zoh`); here are the field paths and the limits.

use ltrmpc::lti::{d2c_zoh, Domain, Mat, Rational, StateSpace, TransferMatrix};
use ltrmpc_proto::v1 as pb;
use tonic::Status;

use super::{invalid, matrix, Limits};

/// The plant model of a request in continuous time, with the path of the form it came in.
pub(super) struct Model {
    /// `An`.
    pub a: Mat,
    /// `Bn`.
    pub b: Mat,
    /// The model's `C`, if given.
    pub c: Option<Mat>,
    /// Path of the form's state-space message (`plant.model`, `plant.discrete.model`) or
    /// `plant.transfer_matrix`: the prefix of the errors about `a`, `b`, `c`, `d`.
    pub field: &'static str,
    /// True for a transfer matrix: the states are the service's realisation, so the request
    /// cannot name output matrices over them.
    pub realised: bool,
}

/// Why a feedthrough `D ≠ 0` is refused where the model's `C` is used (docs/method.md §1).
pub(super) const STRICTLY_PROPER: &str =
    "the plant must be strictly proper (D = 0) on the outputs \
     the controller uses: the filtered estimate x̂(k|k) takes y(k) before u(k) is computed, so \
     y(k) = C x(k) + D u(k) would close an algebraic loop through the law, and the predictions \
     and the cost use z = C x; D ≠ 0 is accepted only with both plant.measured_output and \
     plant.controlled_output given (then no output the controller uses has it)";

/// Exactly one of the three forms, converted to continuous time; `a` square, `b` with one row
/// per state, the counts within `limits`.
pub(super) fn model(p: &pb::Plant, limits: &Limits) -> Result<Model, Status> {
    let given: Vec<&str> = [
        ("plant.model", p.model.is_some()),
        ("plant.transfer_matrix", p.transfer_matrix.is_some()),
        ("plant.discrete", p.discrete.is_some()),
    ]
    .into_iter()
    .filter_map(|(f, g)| g.then_some(f))
    .collect();
    let both_outputs = p.measured_output.as_ref().is_some_and(|m| m.rows > 0)
        && p.controlled_output.as_ref().is_some_and(|m| m.rows > 0);
    let out = match (&p.model, &p.transfer_matrix, &p.discrete, given.len()) {
        (Some(ss), None, None, 1) => {
            let (a, b, c, d) = parts("plant.model", ss, limits)?;
            check_d("plant.model", d.as_ref(), both_outputs)?;
            Model {
                a,
                b,
                c,
                field: "plant.model",
                realised: false,
            }
        }
        (None, None, Some(dm), 1) => discrete(dm, limits, both_outputs)?,
        (None, Some(tm), None, 1) => {
            for f in ["measured_output", "controlled_output"] {
                let m = if f == "measured_output" {
                    &p.measured_output
                } else {
                    &p.controlled_output
                };
                if m.as_ref().is_some_and(|m| m.rows > 0 || m.cols > 0) {
                    return Err(invalid(
                        &format!("plant.{f}"),
                        "not allowed with plant.transfer_matrix: its states are the service's \
                         minimal realisation; every row of the transfer matrix is measured and \
                         controlled",
                    ));
                }
            }
            transfer(tm, limits)?
        }
        (_, _, _, 0) => {
            return Err(invalid(
                "plant",
                "give exactly one of plant.model, plant.transfer_matrix, plant.discrete (none \
                 given)",
            ))
        }
        _ => {
            return Err(invalid(
                "plant",
                format!(
                    "give exactly one of plant.model, plant.transfer_matrix, plant.discrete \
                     ({} given)",
                    given.join(" and ")
                ),
            ))
        }
    };
    let n = out.a.nrows();
    if out.realised && n > limits.max_states {
        return Err(invalid(
            out.field,
            format!(
                "its minimal realisation has {n} states, exceeding the limit of {}",
                limits.max_states
            ),
        ));
    }
    Ok(out)
}

/// `a`, `b`, `c`, `d` of a state-space message (`field` its path), `a` square and `b` with one
/// row per state and at most `limits.max_inputs` columns; `c` and `d` not yet checked.
fn parts(
    field: &str,
    ss: &pb::StateSpace,
    limits: &Limits,
) -> Result<(Mat, Mat, Option<Mat>, Option<Mat>), Status> {
    let a = matrix(&format!("{field}.a"), ss.a.as_ref(), limits)?
        .ok_or_else(|| invalid(&format!("{field}.a"), "required"))?;
    let b = matrix(&format!("{field}.b"), ss.b.as_ref(), limits)?
        .ok_or_else(|| invalid(&format!("{field}.b"), "required"))?;
    let c = matrix(&format!("{field}.c"), ss.c.as_ref(), limits)?;
    let d = matrix(&format!("{field}.d"), ss.d.as_ref(), limits)?;
    let n = a.nrows();
    if a.ncols() != n {
        return Err(invalid(
            &format!("{field}.a"),
            format!("must be square, got {}x{}", n, a.ncols()),
        ));
    }
    if n > limits.max_states {
        return Err(invalid(
            &format!("{field}.a"),
            format!("{n} states exceed the limit of {}", limits.max_states),
        ));
    }
    if b.nrows() != n {
        return Err(invalid(
            &format!("{field}.b"),
            format!("must have {n} rows (one per state), got {}", b.nrows()),
        ));
    }
    if b.ncols() > limits.max_inputs {
        return Err(invalid(
            &format!("{field}.b"),
            format!(
                "{} inputs exceed the limit of {}",
                b.ncols(),
                limits.max_inputs
            ),
        ));
    }
    if let Some(c) = &c {
        if c.ncols() != n {
            return Err(invalid(
                &format!("{field}.c"),
                format!("must have {n} columns, got {}", c.ncols()),
            ));
        }
    }
    if let (Some(d), Some(c)) = (&d, &c) {
        if d.nrows() != c.nrows() || d.ncols() != b.ncols() {
            return Err(invalid(
                &format!("{field}.d"),
                format!(
                    "must be {}x{} (outputs of c x inputs of b), got {}x{}",
                    c.nrows(),
                    b.ncols(),
                    d.nrows(),
                    d.ncols()
                ),
            ));
        }
    }
    Ok((a, b, c, d))
}

/// A nonzero `D` refused unless both output matrices replace the model's `C`.
fn check_d(field: &str, d: Option<&Mat>, both_outputs: bool) -> Result<(), Status> {
    match d {
        Some(d) if !both_outputs && d.iter().any(|&v| v != 0.0) => {
            Err(invalid(&format!("{field}.d"), STRICTLY_PROPER))
        }
        _ => Ok(()),
    }
}

/// `plant.discrete`: the continuous model whose zero-order hold it is (any sample time > 0; the
/// tuning then discretises at the spec's, so a different one is a resampling).
fn discrete(
    dm: &pb::DiscreteStateSpace,
    limits: &Limits,
    both_outputs: bool,
) -> Result<Model, Status> {
    const F: &str = "plant.discrete.model";
    let ts = dm.sample_time;
    if !(ts.is_finite() && ts > 0.0) {
        return Err(invalid(
            "plant.discrete.sample_time",
            format!("must be finite and > 0 s, got {ts}"),
        ));
    }
    let ss = dm.model.as_ref().ok_or_else(|| invalid(F, "required"))?;
    let (a, b, c, d) = parts(F, ss, limits)?;
    check_d(F, d.as_ref(), both_outputs)?;
    let (n, m) = (a.nrows(), b.ncols());
    let c_any = c.clone().unwrap_or_else(|| Mat::zeros(0, n));
    let d_any = Mat::zeros(c_any.nrows(), m);
    let sys =
        StateSpace::new(a, b, c_any, d_any, Domain::Discrete { ts }).map_err(|e| invalid(F, e))?;
    let cont = d2c_zoh(&sys).map_err(|e| invalid(&format!("{F}.a"), e))?;
    Ok(Model {
        a: cont.a,
        b: cont.b,
        c,
        field: F,
        realised: false,
    })
}

/// `plant.transfer_matrix`: checked entry by entry (field paths `numerators[k]`,
/// `denominators[k]`, row-major `k`), strictly proper, then realised minimally by the core.
fn transfer(tm: &pb::TransferMatrix, limits: &Limits) -> Result<Model, Status> {
    const F: &str = "plant.transfer_matrix";
    let (rows, cols) = (tm.rows as usize, tm.cols as usize);
    if rows == 0 || cols == 0 {
        return Err(invalid(
            F,
            format!("needs at least one row and one column, got {rows}x{cols}"),
        ));
    }
    if rows > limits.max_outputs {
        return Err(invalid(
            &format!("{F}.rows"),
            format!("{rows} outputs exceed the limit of {}", limits.max_outputs),
        ));
    }
    if cols > limits.max_inputs {
        return Err(invalid(
            &format!("{F}.cols"),
            format!("{cols} inputs exceed the limit of {}", limits.max_inputs),
        ));
    }
    let count = rows * cols;
    for (name, list) in [
        ("numerators", &tm.numerators),
        ("denominators", &tm.denominators),
    ] {
        if list.len() != count {
            return Err(invalid(
                &format!("{F}.{name}"),
                format!(
                    "{rows}x{cols} needs {count} polynomials (row-major), got {}",
                    list.len()
                ),
            ));
        }
    }
    // Every entry's degree is at most max_states, and so is their sum (the order before
    // minimal realisation): bounds the work of the realisation.
    let mut total = 0usize;
    let mut entries = Vec::with_capacity(rows);
    for i in 0..rows {
        let mut row = Vec::with_capacity(cols);
        for j in 0..cols {
            let k = i * cols + j;
            let den = polynomial(
                &format!("{F}.denominators[{k}]"),
                &tm.denominators[k],
                limits,
            )?;
            let num = polynomial(&format!("{F}.numerators[{k}]"), &tm.numerators[k], limits)?;
            if den[0] == 0.0 {
                return Err(invalid(
                    &format!("{F}.denominators[{k}]"),
                    "leading coefficient is zero",
                ));
            }
            let num_deg = num
                .iter()
                .position(|&c| c != 0.0)
                .map(|p| num.len() - 1 - p);
            let den_deg = den.len() - 1;
            if let Some(nd) = num_deg {
                if nd > den_deg {
                    return Err(invalid(
                        &format!("{F}.numerators[{k}]"),
                        format!(
                            "entry ({i}, {j}) is improper: numerator degree {nd} exceeds the \
                             denominator degree {den_deg}"
                        ),
                    ));
                }
                if nd == den_deg {
                    return Err(invalid(
                        &format!("{F}.numerators[{k}]"),
                        format!(
                            "entry ({i}, {j}) is biproper (numerator degree = denominator \
                             degree = {nd}, so D ≠ 0): {STRICTLY_PROPER}"
                        ),
                    ));
                }
            }
            total += den_deg;
            if total > limits.max_states * rows.max(cols) {
                return Err(invalid(
                    F,
                    format!(
                        "the entries' denominators have {total}+ states in all, more than the \
                         limit of {} (max_states x max(rows, cols))",
                        limits.max_states * rows.max(cols)
                    ),
                ));
            }
            let r = Rational::from_coeffs(&num, &den)
                .map_err(|e| invalid(&format!("{F}.numerators[{k}]"), e))?;
            row.push(r);
        }
        entries.push(row);
    }
    let g = TransferMatrix::new(entries, Domain::Continuous).map_err(|e| invalid(F, e))?;
    let ss = g.realize().map_err(|e| invalid(F, e))?;
    if ss.nstates() == 0 {
        return Err(invalid(
            F,
            "G(s) is a constant: its minimal realisation has no states",
        ));
    }
    Ok(Model {
        a: ss.a,
        b: ss.b,
        c: Some(ss.c),
        field: F,
        realised: true,
    })
}

/// The coefficients of one polynomial: present, finite, at most `max_states + 1` of them.
fn polynomial(field: &str, p: &pb::Polynomial, limits: &Limits) -> Result<Vec<f64>, Status> {
    let c = &p.coefficients;
    if c.is_empty() {
        return Err(invalid(field, "required: no coefficients"));
    }
    if c.len() > limits.max_states + 1 {
        return Err(invalid(
            field,
            format!(
                "degree {} exceeds the limit of {} (max_states)",
                c.len() - 1,
                limits.max_states
            ),
        ));
    }
    if let Some(i) = c.iter().position(|v| !v.is_finite()) {
        return Err(invalid(field, format!("coefficient {i} is {}", c[i])));
    }
    if c.iter().all(|&v| v == 0.0) && field.contains("denominators") {
        return Err(invalid(field, "is the zero polynomial"));
    }
    Ok(c.clone())
}
