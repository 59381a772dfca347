//! The residual of the finite-size law: how far a coefficient measured at N particles per
//! cell, Ladd's term included (Dt, K) or not (Dr, eta), may still lie from its value in an
//! infinite system. Measured by `csm error-model` over particle counts 27, 64 and 125 at each
//! volume fraction of the published grid (`physics/data/finite-size-residual.csv`; the ladders in results/error-model): the corrected values fit
//! `X_N = X_inf + c / N` (the next term of Hasimoto's expansion of the periodic point-force
//! lattice is of order phi / N; Hasimoto, J. Fluid Mech. 5, 317 (1959)), and the table keeps,
//! per volume fraction and coefficient, the largest `(|c| + se(c)) / strength(X_inf)` over the
//! particles measured on the highest level of theory measured at that fraction (L = 3 with the
//! two-body correction where it was, else L = 2).
//!
//! The residual is a part of the hydrodynamic interactions, so it is measured against how far
//! the particle's coefficient is from its value without them ([`strength`]:
//! `min(|X|, |1 - X|)`): a nearly free-draining particle, whose coefficients are 1 to a few
//! parts in 10^4, gets almost no bound, while for strongly interacting particles (X < 1/2:
//! Dt, Dr and K of dense hard spheres) the bound is relative to the coefficient itself, as
//! the ladders measured it.
//! The bound at N is `c(phi) strength(X) / N`, linear in phi between the tabled fractions,
//! held at the first fraction's below it (c and 1 - X both vanish like phi, so their ratio has
//! a finite dilute limit), and beyond the last fraction extrapolated from the last two (never
//! below the last). It is part of every estimate's systematic error.

use std::sync::OnceLock;

use csm_observables::Observables;

/// The measured table (`csm error-model table`).
const TABLE: &str = include_str!("../data/finite-size-residual.csv");

/// Per coefficient, `(phi, c)` in increasing phi.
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
            dt: Vec::new(),
            dr: Vec::new(),
            k: Vec::new(),
            eta: Vec::new(),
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

/// How strongly a coefficient of value `x` (1 without interactions) is shaped by the
/// hydrodynamic interactions: its distance from 1, but never more than its own size.
pub fn strength(x: f64) -> f64 {
    x.abs().min((1.0 - x).abs())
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

/// The bound on the residual of each of `values` (coefficients at `n` particles per cell and
/// volume fraction `phi`).
pub fn residual(values: &Observables<f64>, phi: f64, n: usize) -> Observables<f64> {
    let t = table();
    let n = n.max(1) as f64;
    let bound = |c: &[(f64, f64)], x: f64| coefficient(c, phi) * strength(x) / n;
    Observables {
        dt: bound(&t.dt, values.dt),
        dr: bound(&t.dr, values.dr),
        k: bound(&t.k, values.k),
        eta: values.eta.map(|v| bound(&t.eta, v)),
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

    /// Held below the first tabled point, linear between tabled points, 1/N in N, held
    /// beyond the table; the bound scales with the interaction strength.
    #[test]
    fn interpolation() {
        let pts = [(0.1, 1.0), (0.3, 2.0)];
        assert_eq!(coefficient(&pts, 0.0), 1.0);
        assert_eq!(coefficient(&pts, 0.05), 1.0);
        assert!((coefficient(&pts, 0.2) - 1.5).abs() < 1e-12);
        assert!((coefficient(&pts, 0.5) - 3.0).abs() < 1e-12);
        let falling = [(0.1, 2.0), (0.3, 1.0)];
        assert_eq!(coefficient(&falling, 0.5), 1.0);
        assert_eq!(strength(0.3), 0.3);
        assert!((strength(0.9) - 0.1).abs() < 1e-15);
        assert!((strength(3.0) - 2.0).abs() < 1e-15);
        assert_eq!(strength(1.0), 0.0);
        let values = Observables {
            dt: 0.25,
            dr: 1.0,
            k: 0.1,
            eta: None,
        };
        let (r27, r54) = (residual(&values, 0.3, 27), residual(&values, 0.3, 54));
        assert!((r27.dt - 2.0 * r54.dt).abs() <= 1e-15 && r27.dt > 0.0);
        // A coefficient untouched by the interactions (1) gets no bound.
        assert_eq!(r27.dr, 0.0);
        assert!(r27.eta.is_none());
        let stronger = residual(&Observables { dt: 0.5, ..values }, 0.3, 27);
        assert!((stronger.dt - 2.0 * r27.dt).abs() <= 1e-15);
    }
}
