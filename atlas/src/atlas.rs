//! The atlas: nodes arranged as particles on lines of constant gamma, each particle at every
//! volume fraction, and the estimate at any (gamma, y, phi) they cover.
//!
//! An estimate is a tensor product of local Lagrange interpolations: cubic in phi (through
//! the exact dilute limit, every coefficient 1 at phi = 0), linear in the particle coordinate
//! `s` along each line, linear across the lines in gamma (higher degrees there magnified the
//! nodes' noise where nodes lie close in `s`: docs/atlas.md §4), of each coefficient's
//! residual over a closed-form baseline taken at the particle's own `Omega_t` (`baseline`).
//! K's nodes are first smoothed across the particles of their layer (`smoothing`: its
//! nodes' statistical errors are several times the others', while it varies gently with the
//! particle). The value is linear in the nodes' values, so the nodes' errors are carried by
//! the weights (their statistical parts in quadrature, the nodes' seeds being independent,
//! their systematic parts as the weighted sum, alike for neighbouring nodes; linearly for K,
//! whose smoothed nodes share a fit); the interpolation error is measured by leaving nodes out
//! (`loo`). Beyond the densest nodes, up to `MAX_EXTRAPOLATION` more in phi (never beyond
//! the densest phi a job computes), it
//! extrapolates Dt, Dr and eta_inf along a straight line in phi instead, with the line's step
//! as its error (`extrapolation`), and says so.

use std::collections::BTreeMap;

use csm_shared::service::{AtlasEstimate, AtlasInfo, AtlasNodeWeight, AtlasValue, COEFFICIENTS};

use crate::arranged::{Arranged, Rule, Weights};
use crate::error::AtlasError;
use crate::extrapolation::{EXTRAPOLATED, PHI_LIMIT, extrapolates_to};
use crate::file::{AtlasFile, NodeValue};
use crate::smoothing::LayerSmoothing;

/// The atlas, ready to answer.
#[derive(Clone, Debug)]
pub struct Atlas {
    arranged: Arranged,
    /// Per node and coefficient: the interpolation error measured there (absolute).
    node_interp: Vec<BTreeMap<String, f64>>,
    info: AtlasInfo,
}

/// The commits the node jobs ran under, each once in the order of the nodes (an atlas built
/// over several sessions has several), comma-separated; `None` when no node records one.
fn node_commits(file: &AtlasFile) -> Option<String> {
    let mut commits: Vec<&str> = Vec::new();
    for c in file.nodes.iter().filter_map(|n| n.commit.as_deref()) {
        if !commits.contains(&c) {
            commits.push(c);
        }
    }
    (!commits.is_empty()).then(|| commits.join(", "))
}

static EMBEDDED: std::sync::OnceLock<Result<Atlas, AtlasError>> = std::sync::OnceLock::new();

impl Atlas {
    /// The atlas of record, embedded from `atlas/data/atlas.json` (parsed once).
    pub fn embedded() -> Result<&'static Atlas, AtlasError> {
        EMBEDDED
            .get_or_init(|| {
                let file: AtlasFile = serde_json::from_str(include_str!("../data/atlas.json"))
                    .map_err(|e| AtlasError::Invalid(e.to_string()))?;
                Atlas::new(file)
            })
            .as_ref()
            .map_err(Clone::clone)
    }

    /// Arranges a file's nodes (volume fractions at which some particle has no node are left
    /// out: a build in progress) and measures the interpolation error at each.
    pub fn new(file: AtlasFile) -> Result<Atlas, AtlasError> {
        let arranged = Arranged::new(file)?;
        let node_interp = crate::loo::measure(&arranged);
        let file = &arranged.file;
        let phi_max = *arranged.phis.last().expect("phi 0");
        // Without a dense band every node lies below it (the file is upgraded: no format-1
        // targets of its own to seed either set).
        let dense_from = file.dense_from.unwrap_or(f64::INFINITY);
        let info = AtlasInfo {
            nodes: file.nodes.len(),
            phi_max,
            extrapolates_to: extrapolates_to(phi_max, arranged.phis.len() - 1),
            node_targets: file.loosest_targets(..dense_from),
            dense_from: file.dense_from,
            dense_node_targets: file.loosest_targets(dense_from..),
            commit: node_commits(file),
            written_at: file.made_by.written_at.clone(),
        };
        Ok(Atlas {
            arranged,
            node_interp,
            info,
        })
    }

    /// What the atlas covers: `[0, phi_max]` in phi (every gamma and y), and up to
    /// `extrapolates_to` by extrapolation.
    pub fn info(&self) -> &AtlasInfo {
        &self.info
    }

    /// The file it was built from.
    pub fn file(&self) -> &AtlasFile {
        &self.arranged.file
    }

    /// Per node of [`Atlas::file`] (same order) and coefficient, the interpolation error
    /// measured by leaving it out (absolute; docs/atlas.md §3).
    pub fn leave_out_errors(&self) -> &[BTreeMap<String, f64>] {
        &self.node_interp
    }

    /// Per node of [`Atlas::file`] (same order), the values the interpolation takes: the
    /// file's, but K's replaced by its layer's fitted surface (docs/atlas.md §2).
    pub fn interpolated_values(&self) -> &[BTreeMap<String, NodeValue>] {
        &self.arranged.values
    }

    /// Per smoothed coefficient and covered volume fraction, the fit its nodes were smoothed
    /// with (layers too small for one, a build in progress, are absent).
    pub fn smoothing(&self) -> Vec<LayerSmoothing> {
        let mut out = Vec::new();
        for (q, layers) in &self.arranged.fits {
            for (k, fit) in layers.iter().enumerate() {
                if let Some(fit) = fit {
                    out.push(LayerSmoothing {
                        coefficient: q,
                        phi: self.arranged.phis[k + 1],
                        fit: fit.quality,
                    });
                }
            }
        }
        out
    }

    /// Validated state point: gamma in [0, 1], y in [0, inf], phi in [0, extrapolates_to].
    fn check(&self, gamma: f64, y: f64, phi: f64) -> Result<(), AtlasError> {
        if !(0.0..=1.0).contains(&gamma) {
            return Err(AtlasError::OutOfRange {
                name: "gamma",
                value: gamma,
                range: "[0, 1]".into(),
            });
        }
        if y.is_nan() || y < 0.0 {
            return Err(AtlasError::OutOfRange {
                name: "y",
                value: y,
                range: "[0, inf]".into(),
            });
        }
        let phi_to = self.info.extrapolates_to;
        if !(0.0..=phi_to).contains(&phi) || self.arranged.phis.len() < 2 {
            let beyond = if phi_to < PHI_LIMIT {
                "a job computes points beyond it"
            } else {
                "the densest volume fraction a job computes"
            };
            return Err(AtlasError::OutOfRange {
                name: "phi",
                value: phi,
                range: format!("[0, {phi_to}]: {beyond}"),
            });
        }
        Ok(())
    }

    /// The atlas's estimate at `(gamma, y, phi)`; with `target`, whether a job is needed.
    pub fn estimate(
        &self,
        gamma: f64,
        y: f64,
        phi: f64,
        target: Option<f64>,
    ) -> Result<AtlasEstimate, AtlasError> {
        self.check(gamma, y, phi)?;
        let (s, ratios) = self.arranged.coordinates(gamma, y);
        let top = self.arranged.phis.len() - 1;
        let beyond = phi - self.info.phi_max;
        let (rule, phi_weights) = if beyond > 0.0 {
            (Rule::Extrapolation, self.arranged.line_weights(phi, top))
        } else {
            (Rule::Interpolation, self.arranged.phi_weights(phi, None))
        };
        let weights = self.arranged.weights(gamma, s, &phi_weights, None, None);
        // Beyond the nodes: the particles' weights at the densest layer, what the line starts
        // from.
        let on_particles = (rule == Rule::Extrapolation)
            .then(|| self.arranged.weights(gamma, s, &[(top, 1.0)], None, None));
        let mut coefficients = BTreeMap::new();
        let norm_of = |w: &Weights| w.iter().map(|w| w.2.abs()).sum::<f64>();
        let norm = norm_of(&weights);
        // The interpolation error vanishes at a node and is what leaving nodes out measured
        // from half-way between two nodes on (the weights other than the largest summing to
        // 1/2 in magnitude). Beyond the nodes the line in phi is the extrapolation's to answer
        // for: the shape is that of the weights across particles alone, 0 on a node's particle.
        let shape_of = |w: &Weights| {
            let largest = w.iter().map(|w| w.2.abs()).fold(0.0, f64::max);
            (2.0 * (norm_of(w) - largest)).clamp(0.0, 1.0)
        };
        let shape = shape_of(on_particles.as_ref().unwrap_or(&weights));
        for q in COEFFICIENTS {
            if rule == Rule::Extrapolation && !EXTRAPOLATED.contains(&q) {
                continue;
            }
            let Some((value, node_error)) = self.arranged.apply(&weights, q, ratios, phi, rule)
            else {
                continue;
            };
            let interp2: f64 = weights
                .iter()
                .filter_map(|&(p, f, w)| {
                    let n = self.arranged.node_of(p, f)?;
                    Some(w.abs() * self.node_interp[n].get(q).copied().unwrap_or(0.0).powi(2))
                })
                .sum::<f64>()
                / norm.max(f64::MIN_POSITIVE);
            let interpolation_error = interp2.sqrt() * shape;
            // The line's step: its answer against the ratio held at the densest layer.
            let extrapolation_error = match &on_particles {
                Some(on) => {
                    let Some((held, _)) = self.arranged.apply(on, q, ratios, phi, rule) else {
                        continue;
                    };
                    Some((value - held).abs())
                }
                None => None,
            };
            let total = node_error
                .hypot(interpolation_error)
                .hypot(extrapolation_error.unwrap_or(0.0));
            coefficients.insert(
                q.to_string(),
                AtlasValue {
                    value,
                    total,
                    node_error,
                    interpolation_error,
                    extrapolation_error,
                    target,
                    met: target.map(|t| total <= t * value.abs()),
                },
            );
        }
        let extrapolated = rule == Rule::Extrapolation;
        let job_needed =
            target.map(|_| extrapolated || coefficients.values().any(|v| v.met == Some(false)));
        let mut nodes: Vec<AtlasNodeWeight> = weights
            .iter()
            .map(|&(p, f, w)| AtlasNodeWeight {
                gamma: self.arranged.particles[p].gamma,
                y: self.arranged.particles[p].y,
                phi: self.arranged.phis[f],
                weight: w,
            })
            .collect();
        nodes.sort_by(|a, b| b.weight.abs().total_cmp(&a.weight.abs()));
        Ok(AtlasEstimate {
            gamma,
            y,
            phi,
            coefficients,
            extrapolated,
            job_needed,
            nodes,
            atlas: self.info.clone(),
        })
    }
}
