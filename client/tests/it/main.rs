//! Tests of the ltrmpc command line: the demo (shortened), the plots and `tune --plot`.
//!
//! One test binary per package (one link instead of one per file): each module is one subject.

mod demo;
mod plots;
mod seeds_report;
mod tune_loops;
