//! Integration tests of the ltrmpc library: the numerics against the committed reference fixtures (scipy, python-control, slycot, cvxpy), properties, and the studies.
//!
//! One test binary per package (one link instead of one per file): each module is one subject.

mod alloc_count;
mod applied_input;
mod clipped;
mod common;
mod daqp;
mod qp_support;

mod freq_fixtures;
mod hardening;
mod limits;
mod limits_fixture;
mod loopshape_fixtures;
mod ltr_metrics;
mod mpc_alloc;
mod mpc_fixtures;
mod mpc_properties;
mod offset_free;
mod plant_forms;
mod qp_alloc;
mod qp_closed_loop;
mod qp_data;
mod qp_fixtures;
mod qp_schedule;
mod qp_sequence;
mod riccati_fixtures;
mod split_qp;
mod structure_fixtures;
mod study_limits;
mod study_reference;
mod study_runs;
mod study_seeds;
mod study_sim;
mod systems_fixture;
mod tuning_ltr;
mod tuning_quadrotor;
mod warnings;
mod weights;
