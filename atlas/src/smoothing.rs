//! K's nodes smoothed across the particles of each layer before they are interpolated.
//!
//! K scatters from configuration to configuration several times more than the other
//! coefficients (about 7 % per configuration at N = 27), so its nodes carry statistical errors
//! of about 1 % while its dependence on the particle at fixed phi is gentle: a local
//! interpolation passes each node's noise on to the answers next to it undiminished. Instead,
//! at each covered volume fraction K is fitted by weighted least squares with a tensor
//! product of Chebyshev polynomials in `gamma` and `s` (docs/atlas.md §2) over all the layer's
//! nodes, the degree chosen by the fit's own leave-one-out error, and each node's K is
//! replaced by the fitted surface there, with an error that keeps what a fit cannot average
//! away: the node's systematic part (its total beyond its standard error; the finite-size
//! and truncation bounds, alike for neighbouring nodes) and the surface's misfit measured by
//! leaving each node out.

use faer::Mat;

use crate::file::NodeValue;

/// The coefficients smoothed before interpolation.
pub(crate) const SMOOTHED: [&str; 1] = ["k"];

/// The degrees tried in `gamma` and in `s` (the same in both).
const DEGREES: std::ops::RangeInclusive<usize> = 2..=6;

/// The error an exact node (the invisible particle, K = 1 exactly) is weighted with, and the
/// smallest a computed node is, as fractions of the layer's median standard error: the fit
/// passes through an exact node, and a node with a vanishing standard error cannot take the
/// whole fit.
const EXACT_WEIGHTING: f64 = 1e-3;
const FLOOR_WEIGHTING: f64 = 1e-2;

/// One node of a layer, as the fit sees it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LayerNode {
    pub gamma: f64,
    pub s: f64,
    pub value: NodeValue,
    pub exact: bool,
}

/// How a layer's fit was chosen and how well it holds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitQuality {
    /// Degree in `gamma` and in `s` of the Chebyshev tensor product.
    pub degree: usize,
    /// Weighted residual chi-squared per degree of freedom (on the nodes' standard errors).
    pub chi2: f64,
    /// Root mean square of the leave-one-out deviations of the nodes from the fit without
    /// them, relative to their values: what chose the degree.
    pub leave_out_rms: f64,
    /// The misfit added to every smoothed node's error, relative to its value: what the
    /// leave-one-out deviations hold beyond the nodes' and the predictions' statistical
    /// errors, root mean square relative to the nodes' values (as the degree is chosen).
    pub misfit: f64,
}

/// What the smoothing of one coefficient at one covered volume fraction took (`Atlas::smoothing`).
#[derive(Clone, Debug, PartialEq)]
pub struct LayerSmoothing {
    pub coefficient: &'static str,
    pub phi: f64,
    pub fit: FitQuality,
}

/// The fit chosen at one layer.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct LayerFit {
    pub quality: FitQuality,
    /// The smoothed value per node of the layer (same order as given).
    pub smoothed: Vec<NodeValue>,
}

/// Chebyshev polynomials `T_0 .. T_d` at `x` in [-1, 1].
fn chebyshev(x: f64, d: usize) -> Vec<f64> {
    let mut t = vec![1.0, x];
    while t.len() <= d {
        let k = t.len();
        t.push(2.0 * x * t[k - 1] - t[k - 2]);
    }
    t.truncate(d + 1);
    t
}

/// The tensor basis `T_i(2 gamma - 1) T_j(2 s - 1)`.
fn basis(gamma: f64, s: f64, d: usize) -> Vec<f64> {
    let tg = chebyshev(2.0 * gamma - 1.0, d);
    let ts = chebyshev(2.0 * s - 1.0, d);
    tg.iter()
        .flat_map(|a| ts.iter().map(move |b| a * b))
        .collect()
}

/// The errors the nodes are weighted with: their standard errors, floored at a fraction of the
/// layer's median; all 1 where no node has one (exact values), whose fit then has no
/// statistical error.
fn weighting(nodes: &[LayerNode]) -> (Vec<f64>, bool) {
    let mut positive: Vec<f64> = nodes
        .iter()
        .filter(|n| !n.exact && n.value.stderr > 0.0)
        .map(|n| n.value.stderr)
        .collect();
    if positive.is_empty() {
        let sig = nodes
            .iter()
            .map(|n| if n.exact { EXACT_WEIGHTING } else { 1.0 })
            .collect();
        return (sig, false);
    }
    positive.sort_by(f64::total_cmp);
    let median = positive[positive.len() / 2];
    let sig = nodes
        .iter()
        .map(|n| {
            if n.exact {
                EXACT_WEIGHTING * median
            } else {
                n.value.stderr.max(FLOOR_WEIGHTING * median)
            }
        })
        .collect();
    (sig, true)
}

/// The fit of degree `d`, or `None` where it has too few nodes or is rank-deficient.
fn fit_of_degree(nodes: &[LayerNode], d: usize) -> Option<LayerFit> {
    let m = (d + 1) * (d + 1);
    let computed = nodes.iter().filter(|n| !n.exact).count();
    // At least twice as many computed nodes as coefficients, so that leaving one out says
    // something about the others.
    if computed < 2 * m {
        return None;
    }
    let rows: Vec<Vec<f64>> = nodes.iter().map(|n| basis(n.gamma, n.s, d)).collect();
    let (sig, noisy) = weighting(nodes);
    let a = Mat::from_fn(nodes.len(), m, |i, j| rows[i][j] / sig[i]);
    let svd = a.thin_svd().ok()?;
    let (u, v, singular) = (svd.U(), svd.V(), svd.S().column_vector());
    let largest = (0..m).map(|j| singular[j]).fold(0.0, f64::max);
    if (0..m).any(|j| singular[j] <= 1e-12 * largest) {
        return None;
    }
    // c = V S^-1 U^T b, with b the values over their errors.
    let scaled: Vec<f64> = (0..m)
        .map(|j| {
            (0..nodes.len())
                .map(|i| u[(i, j)] * nodes[i].value.value / sig[i])
                .sum::<f64>()
                / singular[j]
        })
        .collect();
    let coeffs: Vec<f64> = (0..m)
        .map(|k| (0..m).map(|j| v[(k, j)] * scaled[j]).sum())
        .collect();
    // The leverages, and the fit and its residuals at the nodes.
    let leverage: Vec<f64> = (0..nodes.len())
        .map(|i| (0..m).map(|j| u[(i, j)].powi(2)).sum())
        .collect();
    let fitted: Vec<f64> = rows
        .iter()
        .map(|r| r.iter().zip(coeffs.iter()).map(|(x, c)| x * c).sum())
        .collect();
    let (mut chi2, mut rel2, mut excess) = (0.0, 0.0, 0.0);
    for (i, n) in nodes.iter().enumerate().filter(|(_, n)| !n.exact) {
        let r = n.value.value - fitted[i];
        let free = 1.0 - leverage[i];
        if free <= 1e-9 {
            return None;
        }
        // The deviation of the node from the fit without it, and that fit's variance there.
        let loo = r / free;
        let noise = if noisy { sig[i].powi(2) } else { 0.0 };
        let loo_var = noise * leverage[i] / free;
        let size = n.value.value.abs().max(f64::MIN_POSITIVE);
        chi2 += (r / sig[i]).powi(2);
        rel2 += (loo / size).powi(2);
        excess += (loo.powi(2) - noise - loo_var) / size.powi(2);
    }
    let count = computed as f64;
    let chi2 = chi2 / (count - m as f64);
    let misfit = (excess / count).max(0.0).sqrt();
    // A fit with chi-squared above 1 has its statistical error scaled up by it.
    let inflation = chi2.max(1.0);
    let smoothed = nodes
        .iter()
        .enumerate()
        .map(|(i, n)| {
            if n.exact {
                return n.value;
            }
            let statistical = if noisy {
                (leverage[i] * sig[i].powi(2) * inflation).sqrt()
            } else {
                0.0
            };
            let systematic = (n.value.total.powi(2) - n.value.stderr.powi(2))
                .max(0.0)
                .sqrt();
            NodeValue {
                value: fitted[i],
                total: statistical
                    .hypot(systematic)
                    .hypot(misfit * fitted[i].abs()),
                stderr: statistical,
            }
        })
        .collect();
    Some(LayerFit {
        quality: FitQuality {
            degree: d,
            chi2,
            leave_out_rms: (rel2 / count).sqrt(),
            misfit,
        },
        smoothed,
    })
}

/// The fit of a layer of the degree whose leave-one-out error is smallest; `None` where no
/// degree can be fitted (too few nodes: a build in progress), and the layer's nodes are then
/// interpolated as they are.
pub(crate) fn fit_layer(nodes: &[LayerNode]) -> Option<LayerFit> {
    DEGREES
        .filter_map(|d| fit_of_degree(nodes, d))
        .min_by(|a, b| a.quality.leave_out_rms.total_cmp(&b.quality.leave_out_rms))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node(gamma: f64, s: f64, value: f64, stderr: f64, total: f64) -> LayerNode {
        LayerNode {
            gamma,
            s,
            value: NodeValue {
                value,
                total,
                stderr,
            },
            exact: false,
        }
    }

    /// A smooth surface sampled with noise comes back closer to the truth than the nodes, with
    /// a chi-squared near 1, and the systematic part of a node's total is kept whole.
    #[test]
    fn noisy_nodes_of_a_smooth_surface_are_brought_towards_it() {
        let truth = |g: f64, s: f64| 0.4 + 0.3 * (1.0 - s) * (1.0 - g * g) + 0.02 * g * s;
        let mut rng = csm_shared::seeds::SplitMix64::new(7);
        let mut nodes = Vec::new();
        for i in 0..10 {
            for j in 0..8 {
                let (g, s) = (i as f64 / 9.0, j as f64 / 7.0);
                // A normal deviate from twelve uniforms.
                let z: f64 = (0..12).map(|_| rng.uniform()).sum::<f64>() - 6.0;
                nodes.push(node(g, s, truth(g, s) + 0.004 * z, 0.004, 0.005));
            }
        }
        let fit = fit_layer(&nodes).expect("fitted");
        assert!(
            (0.6..1.6).contains(&fit.quality.chi2),
            "chi2 {}",
            fit.quality.chi2
        );
        let rms = |f: &dyn Fn(usize) -> f64| {
            ((0..nodes.len()).map(|i| f(i).powi(2)).sum::<f64>() / nodes.len() as f64).sqrt()
        };
        let raw = rms(&|i| nodes[i].value.value - truth(nodes[i].gamma, nodes[i].s));
        let smooth = rms(&|i| fit.smoothed[i].value - truth(nodes[i].gamma, nodes[i].s));
        assert!(smooth < 0.5 * raw, "smoothed {smooth} against raw {raw}");
        for v in &fit.smoothed {
            assert!(
                v.total >= 0.003 - 1e-12,
                "systematic part kept: {}",
                v.total
            );
            assert!(v.stderr < 0.004);
        }
    }

    /// An exact node stays exact, and too few nodes for any degree leave the layer unfitted.
    #[test]
    fn exact_nodes_are_kept_and_small_layers_are_not_fitted() {
        let mut nodes: Vec<LayerNode> = (0..60)
            .map(|i| {
                let (g, s) = ((i % 10) as f64 / 9.0, (i / 10) as f64 / 5.0);
                node(g, s, 1.0 - 0.5 * s * (1.0 + g), 0.002, 0.002)
            })
            .collect();
        nodes.push(LayerNode {
            exact: true,
            ..node(0.0, 0.0, 1.0, 0.0, 0.0)
        });
        let fit = fit_layer(&nodes).expect("fitted");
        assert_eq!(fit.smoothed.last().expect("node").value, 1.0);
        assert_eq!(fit.smoothed.last().expect("node").total, 0.0);
        assert!(fit_layer(&nodes[..10]).is_none());
    }
}
