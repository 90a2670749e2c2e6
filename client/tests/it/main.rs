//! Tests of the ltrmpc command line: the demo (shortened) and the plots.
//!
//! One test binary per package (one link instead of one per file): each module is one subject.

mod demo;
mod plots;
mod seeds_report;
