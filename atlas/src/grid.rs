//! Which state points are nodes of the atlas of record: lines of constant gamma, each with
//! its own values of y, every particle at the same volume fractions.
//!
//! The published grid of Abade et al. (J. Chem. Phys. 136, 104902, 2012; Tables I-II:
//! gamma in {0, 0.6, 0.8, 0.9, 0.95, 0.97, 1}, y in {0, 10, 20, 50, 100}) leaves the
//! strongest variation of a particle with y, between y = 0 and y = 10, and with gamma,
//! between 0 and 0.6, without a node; the extra nodes at y = 1, 3 and 6 and the lines
//! gamma = 0.15, 0.3 and 0.45 are there for it (y = 1 and 6 on the lines of smallest gamma,
//! where eta_inf and Dr bend most between y = 0 and 10 and held-out points found the atlas up
//! to 3 % off with nodes at y = 0, 3 and 10 only; the lines at 0.15 and 0.45 with every y of
//! their neighbours, because lines that lacked y >= 50 made points between them worse, not
//! better). The layer at phi = 0.40 halves the widest step in phi where the coefficients
//! curve most: without it every held-out miss lay between phi 0.38 and 0.43. The line at
//! gamma = 0.99 is there because the coefficients turn to the hard sphere's within the last
//! percent of gamma (held-out points at gamma 0.98 to 0.99 found the atlas 1 % off without
//! it). The line at gamma = 0.85 halves the step from 0.8 to 0.9, where the interpolation
//! across lines errs most at phi >= 0.40 (the atlas without the line gamma = 0.9 missed its
//! nodes at phi 0.45 by 2.2 % rms in eta_inf, and a held-out point at gamma 0.82, y 31,
//! phi 0.44 found eta_inf 1.02 % off). The dense layer at phi = 0.50, its nodes at looser
//! targets, carries the atlas into the dense band without reaching the answers below it
//! (`AtlasFile::dense_from`).

/// A particle model: `(gamma, y)`.
pub type Particle = (f64, f64);

/// The node plan: particle models and volume fractions.
#[derive(Clone, Debug, PartialEq)]
pub struct NodeGrid {
    /// Lines of constant gamma below 1, each with its values of y (y = inf is the hard
    /// sphere, one node shared by every line).
    pub lines: Vec<(f64, Vec<f64>)>,
    /// Volume fractions of every particle at the nodes' full targets (phi = 0 is not listed:
    /// it is exact).
    pub phis: Vec<f64>,
    /// Denser volume fractions of every particle, whose nodes run at the dense band's looser
    /// targets; they start beyond the last of `phis`.
    pub dense_phis: Vec<f64>,
}

impl NodeGrid {
    /// The atlas of record's nodes.
    pub fn of_record() -> NodeGrid {
        let published_y = vec![0.0, 3.0, 10.0, 20.0, 50.0, 100.0];
        let small_y = [1.0, 6.0];
        let with_small_y = |ys: &[f64]| {
            let mut ys: Vec<f64> = ys.iter().chain(&small_y).copied().collect();
            ys.sort_by(f64::total_cmp);
            ys
        };
        let mut lines: Vec<(f64, Vec<f64>)> = [0.0, 0.15, 0.3, 0.45, 0.6]
            .into_iter()
            .map(|gamma| (gamma, with_small_y(&published_y)))
            .collect();
        for gamma in [0.8, 0.85, 0.9, 0.95, 0.97, 0.99] {
            lines.push((gamma, published_y.clone()));
        }
        NodeGrid {
            lines,
            phis: vec![0.05, 0.15, 0.25, 0.35, 0.4, 0.45],
            dense_phis: vec![0.5],
        }
    }

    /// Every particle model of the grid: the lines' particles, then the hard sphere
    /// `(1, inf)`.
    pub fn particles(&self) -> Vec<Particle> {
        let mut out: Vec<Particle> = self
            .lines
            .iter()
            .flat_map(|(g, ys)| ys.iter().map(move |&y| (*g, y)))
            .collect();
        out.push((1.0, f64::INFINITY));
        out
    }

    /// Every node, volume fraction by volume fraction (the dilute ones first, so that an
    /// interrupted build has covered the dilute range of every particle, and the dense band
    /// last).
    pub fn points(&self) -> Vec<(f64, f64, f64)> {
        let particles = self.particles();
        self.phis
            .iter()
            .chain(&self.dense_phis)
            .flat_map(|&phi| particles.iter().map(move |&(g, y)| (g, y, phi)))
            .collect()
    }

    /// Where the dense band's nodes start (`None`: the plan has none).
    pub fn dense_from(&self) -> Option<f64> {
        self.dense_phis.first().copied()
    }
}
