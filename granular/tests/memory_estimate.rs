//! `memory_estimate_bytes` (what `sim_node check` compares with the machine) is above what the
//! engines hold once built and run, and within a few times of it, for grains of the thesis's
//! size and for tiny ones (where the cell grid, not the grains, dominates).

use granular::{memory_estimate_bytes, CellPreset, Engine, EngineKind, EventEngine, SoftSphereEngine};

fn check(n: usize, radius_m: f64) {
    let mut cfg = CellPreset::set_s(n).config();
    for s in &mut cfg.species {
        s.radius_m = radius_m;
    }
    let Ok(mut dem) = SoftSphereEngine::new(cfg.clone()) else {
        panic!("set S, {n} grains of R = {radius_m}")
    };
    let Ok(mut event) = EventEngine::new(cfg.clone()) else {
        panic!("set S event, {n} grains of R = {radius_m}")
    };
    assert!(dem.run_steps(200).is_ok());
    assert!(event.run_steps(200).is_ok());
    for (kind, held) in [(EngineKind::Dem, dem.memory_bytes()), (EngineKind::Event, event.memory_bytes())] {
        let estimate = memory_estimate_bytes(kind, &cfg);
        let held = held as u64;
        assert!(estimate >= held, "{kind:?}, N = {n}, R = {radius_m}: estimate {estimate} B < held {held} B");
        assert!(
            estimate <= 8 * held + (1 << 20),
            "{kind:?}, N = {n}, R = {radius_m}: estimate {estimate} B is far above the {held} B held"
        );
    }
}

#[test]
fn the_estimate_bounds_what_the_engines_hold() {
    check(4000, 0.5e-3);
    check(500, 0.5e-3);
    // Tiny grains: the grids have many cells (event: up to 2^30 of them), which the estimate counts.
    check(2000, 0.05e-3);
}
