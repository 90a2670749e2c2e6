//! Integration tests over loopback gRPC: a real server on a free port, the typed client and raw requests.
//!
//! One test binary per package (one link instead of one per file): each module is one subject.

mod access;
mod applied_input;
mod budgets;
mod concurrency;
mod control_stream;
mod example_file;
mod first_move;
mod fuzz_requests;
mod hardening;
mod limits_api;
mod load;
mod malformed;
mod measure;
mod metrics;
mod plant_forms;
mod reflection;
mod resume;
mod server_smoke;
mod service;
mod status_codes;
mod study;
mod study_seeds;
mod sweep;
mod transport;
mod unix_socket;
mod weights_api;
