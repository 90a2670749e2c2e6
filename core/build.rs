//! Builds the vendored DAQP (third_party/daqp, unmodified, MIT) and ltrmpc's glue to it
//! (csrc/daqp_glue.c) with the `cc` crate: no CMake, nothing fetched.

use std::path::PathBuf;

fn main() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let daqp = root.join("../third_party/daqp");
    let sources = [
        "api.c",
        "auxiliary.c",
        "avi.c",
        "bnb.c",
        "daqp.c",
        "daqp_prox.c",
        "eq_elim.c",
        "factorization.c",
        "hierarchical.c",
        "presolve.c",
        "utils.c",
    ];
    let mut build = cc::Build::new();
    build
        .include(daqp.join("include"))
        .files(sources.iter().map(|f| daqp.join("src").join(f)))
        .file(root.join("csrc/daqp_glue.c"))
        // upstream's Python build flags (setup.py), without its PROFILING timers
        .opt_level(3)
        .flag_if_supported("-fassociative-math")
        .flag_if_supported("-fno-signed-zeros")
        .flag_if_supported("-fno-trapping-math")
        .warnings(false);
    build.compile("daqp");
    println!("cargo:rerun-if-changed=csrc/daqp_glue.c");
    println!("cargo:rerun-if-changed=../third_party/daqp");
}
