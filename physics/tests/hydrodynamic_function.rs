//! H(q) of one configuration against what it must equal: its self part, averaged over a
//! shell, is `Dt/D0t` of the same solve (to round-off), and the fast quadratic form equals the
//! direct double sum over pairs for every wave vector of a few shells.

use csm_physics::CoreShell;
use csm_physics::multipole::hydrodynamic_function::shells;
use csm_physics::multipole::observables::transport;
use csm_physics::multipole::periodic::DEFAULT_TOLERANCE;
use csm_physics::multipole::solver::Boundary;
use csm_physics::two_body::corrected::solve_corrected;

#[test]
fn self_part_is_dt_and_the_sum_over_pairs_is_exact() {
    let (n, phi, order) = (16, 0.3, 2);
    let config = csm_configs::generate(7, 0, n, phi).unwrap().config;
    let coefficients = CoreShell::new(0.9, 10.0)
        .unwrap()
        .coefficients(order)
        .unwrap();
    let boundary = Boundary::Periodic {
        box_length: config.box_length,
        tolerance: DEFAULT_TOLERANCE,
    };
    let sol = solve_corrected(&config.positions, &boundary, &coefficients, order, None).unwrap();
    let t = transport(&sol, &coefficients, Some(phi));
    let l = config.box_length;
    let out = shells(&sol, &config.positions, l, &coefficients, 8.0).unwrap();
    assert!(out.len() > 20, "{} shells", out.len());
    for s in &out {
        let self_part = s.h - s.h_distinct;
        assert!(
            (self_part - t.dt).abs() < 1e-12,
            "n2 = {}: self part {self_part} against Dt {}",
            s.n2,
            t.dt
        );
        assert!(s.s >= 0.0 && s.count > 0);
    }
    // The direct double sum (1/N) sum_ij q^.mu_ij.q^ cos(q.(R_i - R_j)) / mu0 over every vector
    // of the first shells, and |sum exp(i q.R)|^2 / N.
    let mu0 = coefficients.d0t_ratio();
    for shell in out.iter().take(6) {
        let m = (shell.n2 as f64).sqrt().ceil() as i32;
        let (mut h, mut s, mut count) = (0.0, 0.0, 0);
        for nx in -m..=m {
            for ny in -m..=m {
                for nz in -m..=m {
                    if (nx * nx + ny * ny + nz * nz) as u32 != shell.n2 {
                        continue;
                    }
                    count += 1;
                    let q = [nx, ny, nz].map(|k| 2.0 * std::f64::consts::PI * k as f64 / l);
                    let qn = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt();
                    let (mut rc, mut rs) = (0.0, 0.0);
                    for i in 0..n {
                        let pi = config.positions[i];
                        let phase_i = q[0] * pi[0] + q[1] * pi[1] + q[2] * pi[2];
                        rc += phase_i.cos();
                        rs += phase_i.sin();
                        for j in 0..n {
                            let pj = config.positions[j];
                            let d = q[0] * (pi[0] - pj[0])
                                + q[1] * (pi[1] - pj[1])
                                + q[2] * (pi[2] - pj[2]);
                            let mut form = 0.0;
                            for a in 0..3 {
                                for b in 0..3 {
                                    form += q[a] * q[b] * sol.mobility_at(6 * i + a, 6 * j + b);
                                }
                            }
                            h += form / (qn * qn) * d.cos();
                        }
                    }
                    s += (rc * rc + rs * rs) / n as f64;
                }
            }
        }
        assert_eq!(count, shell.count, "n2 = {}", shell.n2);
        let h = h / (n as f64 * mu0 * count as f64);
        let s = s / count as f64;
        assert!(
            (h - shell.h).abs() < 1e-12,
            "n2 = {}: {h} against {}",
            shell.n2,
            shell.h
        );
        assert!(
            (s - shell.s).abs() < 1e-12,
            "n2 = {}: {s} against {}",
            shell.n2,
            shell.s
        );
    }
}
