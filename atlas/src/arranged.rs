//! The atlas's nodes arranged for interpolation: particles on lines of constant gamma, each
//! at every covered volume fraction, and the tensor-product weights over them (cubic in phi
//! through the exact phi = 0, linear in the particle coordinate `s` along each line, linear
//! across the lines in gamma: higher degrees there magnified the nodes' noise where nodes
//! lie close in `s`, docs/atlas.md §4), applied to the nodes' residuals over their baselines
//! (`baseline`), K's after its smoothing across each layer (`smoothing`). The estimate (`atlas`) and the leave-out error measure (`loo`) both build on
//! it. The dense band's layers (`AtlasFile::dense_from`), at looser targets, enter only the
//! windows of points beyond the layers below them, so that a point at or below the densest
//! precise layer is answered from precise nodes alone.

use std::collections::BTreeMap;

use csm_shared::service::COEFFICIENTS;

use crate::baseline::{Ratios, baseline, interpolated_as_ratio};
use crate::coordinate::Coordinate;
use crate::error::AtlasError;
use crate::file::{AtlasFile, FORMAT, NodeValue};
use crate::smoothing::{LayerFit, LayerNode, SMOOTHED, fit_layer};
use crate::weights::local_weights;

/// Interpolation degrees + 1: points per window in phi, in s, in gamma.
pub(crate) const PHI_POINTS: usize = 4;
pub(crate) const S_POINTS: usize = 2;
pub(crate) const GAMMA_POINTS: usize = 2;

/// One particle model of the atlas with its node at each covered volume fraction.
#[derive(Clone, Debug)]
pub(crate) struct Particle {
    pub gamma: f64,
    pub y: f64,
    pub s: f64,
    /// Index into the file's nodes, per covered volume fraction (`phis[1..]`).
    pub at_phi: Vec<usize>,
}

/// A line of constant gamma: its particles by increasing `s` (the hard sphere last).
#[derive(Clone, Debug)]
pub(crate) struct Line {
    pub gamma: f64,
    pub members: Vec<usize>,
}

/// How a set of weights is applied: to each coefficient's difference from its baseline, or
/// its ratio for those `interpolated_as_ratio` names (the interpolation), or, beyond the
/// densest nodes, to every coefficient's ratio (the extrapolation).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Rule {
    Interpolation,
    Extrapolation,
}

/// A weight on a particle at a volume fraction (index into `phis`; 0 is the exact phi = 0).
pub(crate) type Weights = Vec<(usize, usize, f64)>;

/// A particle's identity: every hard sphere (gamma = 1 or y = inf) is `(1, inf)`.
fn particle_key(gamma: f64, y: f64) -> (f64, f64) {
    if gamma >= 1.0 || y == f64::INFINITY {
        (1.0, f64::INFINITY)
    } else {
        (gamma, y)
    }
}

/// The single-particle ratios of the particle `(gamma, y)` on the coordinate tables (exactly 1
/// for the hard sphere); without a viscosity table (files before format 3) `[eta] / (5/2)` is
/// taken as `Omega_t^3`, the baseline those files were built with.
fn ratios_on(coordinate: &Coordinate, gamma: f64, y: f64) -> Ratios {
    ratios_at_s(coordinate, gamma, y, coordinate.s(gamma, y))
}

/// [`ratios_on`] for a caller that has read the particle's `s` already.
fn ratios_at_s(coordinate: &Coordinate, gamma: f64, y: f64, s: f64) -> Ratios {
    let (g, y) = particle_key(gamma, y);
    if g >= 1.0 {
        return Ratios {
            omega: 1.0,
            viscosity: 1.0,
        };
    }
    let omega = g + s * (1.0 - g);
    Ratios {
        omega,
        viscosity: coordinate.viscosity_ratio(g, y).unwrap_or(omega.powi(3)),
    }
}

/// The nodes arranged.
#[derive(Clone, Debug)]
pub(crate) struct Arranged {
    pub file: AtlasFile,
    pub coordinate: Coordinate,
    /// Covered volume fractions, 0 first.
    pub phis: Vec<f64>,
    /// The index in `phis` of the densest layer before the dense band (the last one when the
    /// file has no dense band).
    pub precise_top: usize,
    pub particles: Vec<Particle>,
    pub lines: Vec<Line>,
    /// Per node, each coefficient's baseline there (in `COEFFICIENTS` order), computed once.
    node_baselines: Vec<[f64; COEFFICIENTS.len()]>,
    /// Per node, the values interpolated: the file's, with the coefficients of [`SMOOTHED`]
    /// replaced by their layer's fitted surface (`smoothing`).
    pub values: Vec<BTreeMap<String, NodeValue>>,
    /// Per smoothed coefficient and covered volume fraction (`phis[1..]`), the fit taken
    /// (`None`: the layer's nodes are interpolated as they are).
    pub fits: BTreeMap<&'static str, Vec<Option<LayerFit>>>,
}

impl Arranged {
    /// Arranges a file's nodes. Volume fractions at which some particle has no node are left
    /// out (a build in progress); a particle is a line's member when its gamma is the line's.
    pub fn new(file: AtlasFile) -> Result<Arranged, AtlasError> {
        if !(1..=FORMAT).contains(&file.format) {
            return Err(AtlasError::Invalid(format!(
                "format {} (this build reads 1 to {FORMAT})",
                file.format
            )));
        }
        let file = file.upgraded();
        let coordinate = Coordinate::new(&file.coordinate).map_err(AtlasError::Invalid)?;
        for n in &file.nodes {
            let ok = (0.0..=1.0).contains(&n.gamma)
                && n.y >= 0.0
                && n.phi > 0.0
                && n.phi < 1.0
                && n.values
                    .values()
                    .all(|v| v.value.is_finite() && v.total.is_finite() && v.total >= 0.0);
            if !ok {
                return Err(AtlasError::Invalid(format!(
                    "node gamma {}, y {}, phi {} is out of range or not finite",
                    n.gamma, n.y, n.phi
                )));
            }
        }
        // Particles, the hard sphere once (gamma = 1 or y = inf: one particle, `particle_key`).
        let mut keys: Vec<(f64, f64)> = Vec::new();
        for n in &file.nodes {
            let key = particle_key(n.gamma, n.y);
            if !keys.contains(&key) {
                keys.push(key);
            }
        }
        let mut all_phis: Vec<f64> = file.nodes.iter().map(|n| n.phi).collect();
        all_phis.sort_by(f64::total_cmp);
        all_phis.dedup();
        let node_at = |key: (f64, f64), phi: f64| {
            file.nodes
                .iter()
                .position(|n| particle_key(n.gamma, n.y) == key && n.phi == phi)
        };
        let covered: Vec<f64> = all_phis
            .into_iter()
            .filter(|&p| keys.iter().all(|&k| node_at(k, p).is_some()))
            .collect();
        // A volume fraction that some particle lacks (a layer still being built) is left out
        // for every particle, so the interpolation in phi runs over the same fractions
        // everywhere and bridges the missing layer.
        let mut phis = vec![0.0];
        for p in covered {
            phis.push(p);
        }
        let precise_top = match file.dense_from {
            Some(from) => phis.iter().rposition(|&p| p < from).unwrap_or(0),
            None => phis.len() - 1,
        };
        let particles: Vec<Particle> = keys
            .iter()
            .map(|&(g, y)| Particle {
                gamma: g,
                y,
                s: coordinate.s(g, y),
                at_phi: phis[1..]
                    .iter()
                    .map(|&p| node_at((g, y), p).expect("covered"))
                    .collect(),
            })
            .collect();
        let hs = keys.iter().position(|&(g, _)| g >= 1.0);
        let mut gammas: Vec<f64> = keys.iter().map(|k| k.0).filter(|&g| g < 1.0).collect();
        gammas.sort_by(f64::total_cmp);
        gammas.dedup();
        let mut lines: Vec<Line> = gammas
            .iter()
            .map(|&g| {
                let mut members: Vec<usize> = (0..particles.len())
                    .filter(|&i| particles[i].gamma == g)
                    .collect();
                members.extend(hs);
                members.sort_by(|&a, &b| particles[a].s.total_cmp(&particles[b].s));
                members.dedup_by(|a, b| particles[*a].s == particles[*b].s);
                Line { gamma: g, members }
            })
            .collect();
        if let Some(h) = hs {
            lines.push(Line {
                gamma: 1.0,
                members: vec![h],
            });
        }
        let node_baselines = file
            .nodes
            .iter()
            .map(|n| {
                let ratios = ratios_on(&coordinate, n.gamma, n.y);
                COEFFICIENTS.map(|q| baseline(q, ratios, n.phi))
            })
            .collect();
        let mut values: Vec<BTreeMap<String, NodeValue>> =
            file.nodes.iter().map(|n| n.values.clone()).collect();
        let mut fits = BTreeMap::new();
        for q in SMOOTHED {
            let layers = (0..phis.len() - 1)
                .map(|k| {
                    let members: Option<Vec<(usize, LayerNode)>> = particles
                        .iter()
                        .map(|p| {
                            let n = p.at_phi[k];
                            let node = &file.nodes[n];
                            Some((
                                n,
                                LayerNode {
                                    gamma: p.gamma,
                                    s: p.s,
                                    value: *node.values.get(q)?,
                                    exact: node.source == "exact",
                                },
                            ))
                        })
                        .collect();
                    let members = members?;
                    let layer: Vec<LayerNode> = members.iter().map(|m| m.1).collect();
                    let fit = fit_layer(&layer)?;
                    for ((n, _), v) in members.iter().zip(&fit.smoothed) {
                        values[*n].insert(q.to_string(), *v);
                    }
                    Some(fit)
                })
                .collect();
            fits.insert(q, layers);
        }
        Ok(Arranged {
            file,
            coordinate,
            phis,
            precise_top,
            particles,
            lines,
            node_baselines,
            values,
            fits,
        })
    }

    /// Whether the nodes' errors of `q` are carried linearly rather than in quadrature: a
    /// smoothed coefficient's nodes share their fit, so their errors are not independent.
    fn correlated(q: &str) -> bool {
        SMOOTHED.contains(&q)
    }

    /// The interpolation weights at `(gamma, s)` and the phi weights `phi_w`, leaving out
    /// particle `skip_particle` and line `skip_line`.
    pub(crate) fn weights(
        &self,
        gamma: f64,
        s: f64,
        phi_w: &[(usize, f64)],
        skip_particle: Option<usize>,
        skip_line: Option<usize>,
    ) -> Weights {
        let lines: Vec<usize> = (0..self.lines.len())
            .filter(|&l| Some(l) != skip_line)
            .collect();
        let line_gammas: Vec<f64> = lines.iter().map(|&l| self.lines[l].gamma).collect();
        let mut out: Weights = Vec::new();
        for (li, wg) in local_weights(&line_gammas, gamma, GAMMA_POINTS) {
            let line = &self.lines[lines[li]];
            let members: Vec<usize> = line
                .members
                .iter()
                .copied()
                .filter(|&p| Some(p) != skip_particle)
                .collect();
            let ss: Vec<f64> = members.iter().map(|&p| self.particles[p].s).collect();
            for (pi, ws) in local_weights(&ss, s, S_POINTS) {
                for &(fi, wf) in phi_w {
                    let w = wg * ws * wf;
                    let p = members[pi];
                    match out.iter_mut().find(|e| e.0 == p && e.1 == fi) {
                        Some(e) => e.2 += w,
                        None => out.push((p, fi, w)),
                    }
                }
            }
        }
        out
    }

    /// The densest layer (index into `phis`) whose nodes answer at `phi`: the densest precise
    /// one up to it, the densest of all beyond.
    fn window_top(&self, phi: f64) -> usize {
        if phi <= self.phis[self.precise_top] {
            self.precise_top
        } else {
            self.phis.len() - 1
        }
    }

    /// Whether the layer `f` (index into `phis`) has layers of its own window on both sides,
    /// so that leaving it out interpolates rather than extrapolates.
    pub(crate) fn phi_interior(&self, f: usize) -> bool {
        f < self.window_top(self.phis[f])
    }

    /// The phi weights at `phi`, leaving out covered fraction `skip` (an index into `phis`).
    pub(crate) fn phi_weights(&self, phi: f64, skip: Option<usize>) -> Vec<(usize, f64)> {
        let idx: Vec<usize> = (0..=self.window_top(phi))
            .filter(|&i| Some(i) != skip)
            .collect();
        let xs: Vec<f64> = idx.iter().map(|&i| self.phis[i]).collect();
        local_weights(&xs, phi, PHI_POINTS)
            .into_iter()
            .map(|(i, w)| (idx[i], w))
            .collect()
    }

    /// The weights of the straight line in phi through the covered fractions `upper - 1` and
    /// `upper` (indices into `phis`), at `phi`: how the atlas extrapolates beyond its densest
    /// nodes (`extrapolation`).
    pub(crate) fn line_weights(&self, phi: f64, upper: usize) -> Vec<(usize, f64)> {
        let (lo, hi) = (self.phis[upper - 1], self.phis[upper]);
        let t = (phi - lo) / (hi - lo);
        vec![(upper - 1, 1.0 - t), (upper, t)]
    }

    /// The node behind a weight (`None`: the exact dilute limit).
    pub(crate) fn node_of(&self, particle: usize, phi_index: usize) -> Option<usize> {
        phi_index
            .checked_sub(1)
            .map(|i| self.particles[particle].at_phi[i])
    }

    /// The particle coordinate `s` of `(gamma, y)` and its single-particle ratios (exactly 1
    /// for the hard sphere), the coordinate table read once for both.
    pub(crate) fn coordinates(&self, gamma: f64, y: f64) -> (f64, Ratios) {
        let s = self.coordinate.s(gamma, y);
        (s, ratios_at_s(&self.coordinate, gamma, y, s))
    }

    /// The single-particle ratios of particle `p` (at its stored `s`).
    pub(crate) fn ratios_of(&self, p: usize) -> Ratios {
        let particle = &self.particles[p];
        ratios_at_s(&self.coordinate, particle.gamma, particle.y, particle.s)
    }

    /// Value and node error of coefficient `q` under `weights` (`None` when a node used
    /// lacks it) at a point of single-particle ratios `ratios` and volume fraction `phi`: the nodes'
    /// values interpolated, plus the change of the coefficient's baseline from them to the
    /// point (`baseline`), so that what is interpolated is the residual over the baseline. At
    /// a node the change is exactly 0. Under [`Rule::Extrapolation`], and for a coefficient
    /// interpolated as its ratio, the nodes' ratios to their baselines are what the weights
    /// combine, times the baseline at the point.
    pub(crate) fn apply(
        &self,
        weights: &Weights,
        q: &str,
        ratios: Ratios,
        phi: f64,
        rule: Rule,
    ) -> Option<(f64, f64)> {
        if weights.iter().all(|w| w.1 == 0) {
            // phi = 0: exactly 1, whatever the particle.
            return Some((1.0, 0.0));
        }
        let qi = COEFFICIENTS.iter().position(|&c| c == q)?;
        let mut errors = Carried::new(Self::correlated(q));
        if rule == Rule::Extrapolation || interpolated_as_ratio(q) {
            // The ratio to the baseline: X(P) = B(P) sum_i w_i X_i / B_i.
            // Each node scaled by B(P) / B_i, which is exactly 1 at the node itself, so that a
            // node is answered by its own value to the bit.
            let at_point = baseline(q, ratios, phi);
            let mut value = 0.0;
            for &(p, f, w) in weights {
                let (x, stderr, total, b) = match self.node_of(p, f) {
                    None => (1.0, 0.0, 0.0, 1.0),
                    Some(n) => {
                        let v = self.values[n].get(q)?;
                        (v.value, v.stderr, v.total, self.node_baselines[n][qi])
                    }
                };
                let scale = at_point / b;
                value += w * x * scale;
                errors.add(w * scale, stderr, total);
            }
            return Some((value, errors.total()));
        }
        let (mut value, mut nodes_baseline) = (0.0, 0.0);
        for &(p, f, w) in weights {
            match self.node_of(p, f) {
                // The exact dilute limit: value and baseline 1.
                None => {
                    value += w;
                    nodes_baseline += w;
                }
                Some(n) => {
                    let v = self.values[n].get(q)?;
                    value += w * v.value;
                    errors.add(w, v.stderr, v.total);
                    nodes_baseline += w * self.node_baselines[n][qi];
                }
            }
        }
        value += baseline(q, ratios, phi) - nodes_baseline;
        Some((value, errors.total()))
    }
}

/// The nodes' errors carried through the weights. A node's statistical error (its seed's) is
/// independent of every other node's and adds in quadrature; its systematic part
/// `sqrt(total^2 - stderr^2)` (the truncation in L and the finite-size bound) is a smooth
/// function of the particle and phi, alike for neighbouring nodes computed by the same method,
/// so no weighted average shrinks it: it is interpolated like the values, `|sum w_i sys_i|`
/// (the errors taken as fully correlated). The nodes of a shared fit (a smoothed coefficient)
/// carry their whole totals as `sum |w_i| total_i`, the bound for any correlation.
struct Carried {
    linear: bool,
    statistical2: f64,
    systematic: f64,
}

impl Carried {
    fn new(linear: bool) -> Carried {
        Carried {
            linear,
            statistical2: 0.0,
            systematic: 0.0,
        }
    }

    /// A node's errors (absolute) under its weight `w`.
    fn add(&mut self, w: f64, stderr: f64, total: f64) {
        if self.linear {
            self.systematic += (w * total).abs();
        } else {
            let systematic = (total * total - stderr * stderr).max(0.0).sqrt();
            self.statistical2 += (w * stderr).powi(2);
            self.systematic += w * systematic;
        }
    }

    fn total(&self) -> f64 {
        self.statistical2.sqrt().hypot(self.systematic.abs())
    }
}
