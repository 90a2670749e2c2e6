//! ltrmpc: frequency-domain tuning of output-feedback MPC after González Burgos, López Martínez,
//! van de Molengraft and Steinbuch, and the service that runs it.
//!
//! The numerical modules (`lti`, `riccati`, `loopshape`, `tuning`, `mpc`, `session`) know
//! nothing of gRPC; `service` is the only module that speaks protobuf.

pub mod loopshape;
pub mod lti;
pub mod mpc;
pub mod qp_sequence;
pub mod quadrotor;
pub mod reference;
pub mod riccati;
pub mod service;
pub mod session;
pub mod sim;
pub mod store;
pub mod study;
pub mod tuning;
