//! An order-difference level solved with the reference order's values given by the server
//! (the base level's merged result) equals the same level solved from scratch.

use csm_compute::LevelJob;
use csm_shared::service::LevelSpec;

fn job(order: u32, reference_order: Option<u32>) -> LevelJob {
    LevelJob {
        gamma: 0.9,
        y: 10.0,
        phi: 0.2,
        seed: 3,
        ewald_tolerance: csm_physics::multipole::periodic::DEFAULT_TOLERANCE,
        level: LevelSpec {
            n: 8,
            order,
            configs: 2,
            two_body: true,
            reference_order,
        },
        hq_qmax: None,
    }
}

#[test]
fn a_given_reference_replaces_the_base_solve() {
    let (base, diff) = (job(2, None), job(3, Some(2)));
    for index in 0..2 {
        let reference = base.solve_configuration(index, None).unwrap();
        let scratch = diff.solve_configuration(index, None).unwrap();
        let reused = diff.solve_configuration(index, Some(&reference)).unwrap();
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * a.abs().max(1e-3);
        for (name, a, b) in [
            ("dt", scratch.dt, reused.dt),
            ("dr", scratch.dr, reused.dr),
            ("k", scratch.k, reused.k),
            ("eta", scratch.eta.unwrap(), reused.eta.unwrap()),
            ("nu", scratch.nu.unwrap(), reused.nu.unwrap()),
        ] {
            assert!(close(a, b), "configuration {index} {name}: {a} vs {b}");
        }
        assert!(scratch.dt.abs() > 1e-6, "a real difference: {}", scratch.dt);
        // A reference for another configuration is not used.
        let other = base.solve_configuration(index + 1, None).unwrap();
        let ignored = diff.solve_configuration(index, Some(&other)).unwrap();
        assert!(close(scratch.dt, ignored.dt));
    }
}
