//! The residual of the finite-size law: how far a coefficient measured at N particles per
//! cell, Ladd's term included (Dt, K) or not (Dr, eta), may still lie from its value in an
//! infinite system. Measured by `csm error-model` over particle counts 27, 64 and 125 at each
//! volume fraction of the published grid (`physics/data/finite-size-residual.csv`; the ladders in results/error-model): the corrected values fit
//! `X_N = X_inf + c / N` (the next term of Hasimoto's expansion of the periodic point-force
//! lattice is of order phi / N; Hasimoto, J. Fluid Mech. 5, 317 (1959)), and the table keeps,
//! per volume fraction and coefficient, the largest `(|c| + se(c)) / X_inf` over the particles
//! measured on the highest level of theory measured at that fraction (L = 3 with the two-body
//! correction where it was, else L = 2).
//! The bound at N is `c(phi) |X| / N`, linear in phi between the tabled fractions, zero at
//! phi = 0, and beyond the last fraction extrapolated from the last two (never below the
//! last). It is part of every estimate's systematic error.

use std::sync::OnceLock;

use csm_observables::Observables;

/// The measured table (`csm error-model table`).
const TABLE: &str = include_str!("../data/finite-size-residual.csv");

/// Per coefficient, `(phi, c)` in increasing phi, `(0, 0)` first.
struct Residuals {
    dt: Vec<(f64, f64)>,
    dr: Vec<(f64, f64)>,
    k: Vec<(f64, f64)>,
    eta: Vec<(f64, f64)>,
}

fn table() -> &'static Residuals {
    static T: OnceLock<Residuals> = OnceLock::new();
    T.get_or_init(|| {
        let mut r = Residuals {
            dt: vec![(0.0, 0.0)],
            dr: vec![(0.0, 0.0)],
            k: vec![(0.0, 0.0)],
            eta: vec![(0.0, 0.0)],
        };
        for line in TABLE.lines().skip(1).filter(|l| !l.trim().is_empty()) {
            let f: Vec<&str> = line.split(',').collect();
            // The table is generated and embedded at build time; the test below parses it.
            let (Some(phi), Some(c)) = (
                f.first().and_then(|v| v.parse::<f64>().ok()),
                f.get(2).and_then(|v| v.parse::<f64>().ok()),
            ) else {
                continue;
            };
            let column = match f.get(1).copied() {
                Some("Dt") => &mut r.dt,
                Some("Dr") => &mut r.dr,
                Some("K") => &mut r.k,
                Some("eta") => &mut r.eta,
                _ => continue,
            };
            column.push((phi, c.abs()));
        }
        for c in [&mut r.dt, &mut r.dr, &mut r.k, &mut r.eta] {
            c.sort_by(|a, b| a.0.total_cmp(&b.0));
        }
        r
    })
}

/// `c(phi)` of one coefficient.
fn coefficient(points: &[(f64, f64)], phi: f64) -> f64 {
    let phi = phi.max(0.0);
    match points.iter().position(|&(p, _)| p >= phi) {
        Some(0) => points[0].1,
        Some(i) => {
            let ((p0, c0), (p1, c1)) = (points[i - 1], points[i]);
            c0 + (c1 - c0) * (phi - p0) / (p1 - p0)
        }
        None => match points {
            [.., (p0, c0), (p1, c1)] => {
                let slope = (c1 - c0) / (p1 - p0);
                (c1 + slope * (phi - p1)).max(*c1)
            }
            [(_, c)] => *c,
            [] => 0.0,
        },
    }
}

/// The bound on the finite-size law's residual of each coefficient at `n` particles per cell,
/// relative to the coefficient.
pub fn relative_residual(phi: f64, n: usize) -> Observables<f64> {
    let t = table();
    let n = n.max(1) as f64;
    Observables {
        dt: coefficient(&t.dt, phi) / n,
        dr: coefficient(&t.dr, phi) / n,
        k: coefficient(&t.k, phi) / n,
        eta: Some(coefficient(&t.eta, phi) / n),
    }
}

/// The bound on the residual of each of `values` (coefficients at `n` particles per cell).
pub fn residual(values: &Observables<f64>, phi: f64, n: usize) -> Observables<f64> {
    let r = relative_residual(phi, n);
    Observables {
        dt: r.dt * values.dt.abs(),
        dr: r.dr * values.dr.abs(),
        k: r.k * values.k.abs(),
        eta: values.eta.zip(r.eta).map(|(v, r)| r * v.abs()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every row of the embedded table parses, and each coefficient is tabled.
    #[test]
    fn the_table_is_complete() {
        let rows = TABLE.lines().skip(1).filter(|l| !l.trim().is_empty());
        for line in rows {
            let f: Vec<&str> = line.split(',').collect();
            assert!(f.len() >= 3, "{line}");
            assert!(
                f[0].parse::<f64>().is_ok() && f[2].parse::<f64>().is_ok(),
                "{line}"
            );
            assert!(["Dt", "Dr", "K", "eta"].contains(&f[1]), "{line}");
        }
        let t = table();
        for c in [&t.dt, &t.dr, &t.k, &t.eta] {
            assert!(c.len() >= 2);
        }
    }

    /// Zero at phi = 0, linear between tabled points, 1/N in N, held beyond the table.
    #[test]
    fn interpolation() {
        let pts = [(0.0, 0.0), (0.1, 1.0), (0.3, 2.0)];
        assert_eq!(coefficient(&pts, 0.0), 0.0);
        assert!((coefficient(&pts, 0.05) - 0.5).abs() < 1e-12);
        assert!((coefficient(&pts, 0.2) - 1.5).abs() < 1e-12);
        assert!((coefficient(&pts, 0.5) - 3.0).abs() < 1e-12);
        let falling = [(0.0, 0.0), (0.1, 2.0), (0.3, 1.0)];
        assert_eq!(coefficient(&falling, 0.5), 1.0);
        let r27 = relative_residual(0.3, 27);
        let r54 = relative_residual(0.3, 54);
        assert!((r27.dt - 2.0 * r54.dt).abs() <= 1e-15);
        let values = Observables {
            dt: -0.5,
            dr: 1.0,
            k: 0.1,
            eta: None,
        };
        let r = residual(&values, 0.3, 27);
        assert!((r.dt - 0.5 * r27.dt).abs() <= 1e-15 && r.eta.is_none());
    }
}
