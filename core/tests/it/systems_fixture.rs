//! The shared system set loads and every system builds.

use crate::common;

#[test]
fn system_set_is_large_and_well_formed() {
    let systems = common::systems();
    assert!(systems.len() >= 60, "only {} systems", systems.len());
    for s in &systems {
        let sys = s.ss();
        assert!(sys.nstates() <= 20, "{}", s.name);
    }
    let max_n = systems.iter().map(|s| s.a.rows).max().unwrap_or(0);
    assert!(max_n >= 20);
}
