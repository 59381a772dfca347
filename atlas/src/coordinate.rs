//! The particle coordinate `s(gamma, y) = (Omega_t - gamma) / (1 - gamma)` in [0, 1]: how far
//! the particle's translational friction `Omega_t` has gone from that of its bare core
//! (`Omega_t = gamma` at y = 0: the shell is then plain fluid) towards the hard sphere's
//! (`Omega_t = 1` at y = inf). The hydrodynamic-radius picture (e.g. Riest et al., Soft Matter
//! 11, 2821, 2015) says that a particle's coefficients follow mostly from `Omega_t`; along a
//! line of constant gamma they vary far more gently in `s` than in y, which is what an
//! interpolation between few values of y needs.

use crate::file::CoordinateTable;

/// `s`, and the intrinsic-viscosity ratio where the file has it, on the table's grid, read
/// bilinearly.
#[derive(Clone, Debug)]
pub struct Coordinate {
    gamma: Vec<f64>,
    t: Vec<f64>,
    s: Vec<Vec<f64>>,
    viscosity: Option<Vec<Vec<f64>>>,
}

impl Coordinate {
    /// From the `Omega_t` table. At gamma = 1 (where `s` is 0/0 and every y is the hard
    /// sphere) the row below is repeated.
    pub fn new(table: &CoordinateTable) -> Result<Coordinate, String> {
        let (ng, nt) = (table.gamma.len(), table.t.len());
        let increasing = |v: &[f64]| v.windows(2).all(|w| w[0] < w[1]);
        if ng < 2 || nt < 2 || !increasing(&table.gamma) || !increasing(&table.t) {
            return Err("the coordinate table's gamma and t must increase, at least 2 each".into());
        }
        if table.gamma[0] != 0.0
            || table.gamma[ng - 1] != 1.0
            || table.t[0] != 0.0
            || table.t[nt - 1] != 1.0
        {
            return Err("the coordinate table must span gamma and t from 0 to 1".into());
        }
        if table.omega.len() != ng || table.omega.iter().any(|r| r.len() != nt) {
            return Err("the coordinate table's omega must be gamma.len() rows of t.len()".into());
        }
        let mut s: Vec<Vec<f64>> = table
            .gamma
            .iter()
            .zip(&table.omega)
            .map(|(&g, row)| {
                row.iter()
                    .map(|&o| {
                        if g < 1.0 {
                            ((o - g) / (1.0 - g)).clamp(0.0, 1.0)
                        } else {
                            1.0
                        }
                    })
                    .collect()
            })
            .collect();
        s[ng - 1] = s[ng - 2].clone();
        let viscosity = if table.viscosity.is_empty() {
            None
        } else if table.viscosity.len() != ng || table.viscosity.iter().any(|r| r.len() != nt) {
            return Err(
                "the coordinate table's viscosity must be gamma.len() rows of t.len()".into(),
            );
        } else {
            Some(table.viscosity.clone())
        };
        let finite = |t: &[Vec<f64>]| t.iter().flatten().all(|v| v.is_finite());
        if !finite(&s) || !viscosity.as_deref().is_none_or(finite) {
            return Err("the coordinate table holds a non-finite value".into());
        }
        Ok(Coordinate {
            gamma: table.gamma.clone(),
            t: table.t.clone(),
            s,
            viscosity,
        })
    }

    /// `s(gamma, y)`; 1 for the hard sphere (gamma = 1 or y = inf).
    pub fn s(&self, gamma: f64, y: f64) -> f64 {
        if gamma >= 1.0 || y == f64::INFINITY {
            return 1.0;
        }
        self.read(&self.s, gamma, y)
    }

    /// `[eta] / (5/2)` at `(gamma, y)` (1 for the hard sphere), or `None` when the file has no
    /// viscosity table (before format 3).
    pub fn viscosity_ratio(&self, gamma: f64, y: f64) -> Option<f64> {
        let table = self.viscosity.as_ref()?;
        if gamma >= 1.0 || y == f64::INFINITY {
            return Some(1.0);
        }
        Some(self.read(table, gamma, y))
    }

    /// A table on the grid, read bilinearly in `gamma` and `t = y / (1 + y)`.
    fn read(&self, table: &[Vec<f64>], gamma: f64, y: f64) -> f64 {
        let t = y / (1.0 + y);
        let cell = |v: &[f64], x: f64| {
            let i = v.partition_point(|&a| a <= x).clamp(1, v.len() - 1) - 1;
            (i, ((x - v[i]) / (v[i + 1] - v[i])).clamp(0.0, 1.0))
        };
        let (i, a) = cell(&self.gamma, gamma);
        let (j, b) = cell(&self.t, t);
        (1.0 - a) * ((1.0 - b) * table[i][j] + b * table[i][j + 1])
            + a * ((1.0 - b) * table[i + 1][j] + b * table[i + 1][j + 1])
    }
}
