//! The interpolation error, measured by leaving nodes out: each node is predicted from the
//! others in each direction where it is interior (in phi along its particle, in `s` along its
//! line, across the lines in gamma), and what the deviation holds beyond the nodes' own errors
//! is that node's interpolation error. Leaving a node out doubles the local spacing, so this
//! overstates the error of an answer between nodes; the held-out validation
//! (`csm atlas validate`) says by how much.

use std::collections::BTreeMap;

use csm_shared::service::COEFFICIENTS;

use crate::arranged::{Arranged, Rule, S_POINTS, Weights};
use crate::weights::local_weights;

/// Per node and coefficient, the measured interpolation error (absolute).
pub(crate) fn measure(atlas: &Arranged) -> Vec<BTreeMap<String, f64>> {
    let n_nodes = atlas.file.nodes.len();
    let mut out: Vec<Option<BTreeMap<String, f64>>> = vec![None; n_nodes];
    for (p, particle) in atlas.particles.iter().enumerate() {
        for (k, &n) in particle.at_phi.iter().enumerate() {
            let f = k + 1;
            if atlas.file.nodes[n].source == "exact" {
                out[n] = Some(COEFFICIENTS.iter().map(|q| (q.to_string(), 0.0)).collect());
                continue;
            }
            let mut predictions: Vec<Weights> = Vec::new();
            // In phi, along the particle.
            if atlas.phi_interior(f) {
                let w = atlas.phi_weights(atlas.phis[f], Some(f));
                predictions.push(w.into_iter().map(|(fi, w)| (p, fi, w)).collect());
            }
            if particle.gamma < 1.0 {
                // In s, along its line.
                let l = atlas
                    .lines
                    .iter()
                    .position(|l| l.gamma == particle.gamma)
                    .expect("a particle below gamma 1 is on its line");
                let line = &atlas.lines[l];
                let pos = line.members.iter().position(|&m| m == p).expect("member");
                if pos > 0 && pos + 1 < line.members.len() {
                    let others: Vec<usize> =
                        line.members.iter().copied().filter(|&m| m != p).collect();
                    let ss: Vec<f64> = others.iter().map(|&m| atlas.particles[m].s).collect();
                    predictions.push(
                        local_weights(&ss, particle.s, S_POINTS)
                            .into_iter()
                            .map(|(i, w)| (others[i], f, w))
                            .collect(),
                    );
                }
                // Across the lines.
                if l > 0 && l + 1 < atlas.lines.len() {
                    predictions.push(atlas.weights(
                        particle.gamma,
                        particle.s,
                        &[(f, 1.0)],
                        None,
                        Some(l),
                    ));
                }
            }
            if predictions.is_empty() {
                continue;
            }
            let mut errors = BTreeMap::new();
            for q in COEFFICIENTS {
                let Some(v) = atlas.values[n].get(q) else {
                    continue;
                };
                let mut excess = 0.0;
                for w in &predictions {
                    if let Some((pred, pred_err)) =
                        atlas.apply(w, q, atlas.ratios_of(p), atlas.phis[f], Rule::Interpolation)
                    {
                        let noise = v.total.powi(2) + pred_err.powi(2);
                        excess += ((pred - v.value).powi(2) - noise).max(0.0);
                    }
                }
                errors.insert(q.to_string(), excess.sqrt());
            }
            out[n] = Some(errors);
        }
    }
    // A line's first node (y = 0), interior in no direction of its own, takes the error of
    // its neighbour on the line at the same volume fraction: the gap between them is where
    // an answer near it is interpolated.
    for line in &atlas.lines {
        if let [first, second, ..] = line.members[..] {
            for (k, &n) in atlas.particles[first].at_phi.iter().enumerate() {
                if out[n].is_none() {
                    out[n] = out[atlas.particles[second].at_phi[k]].clone();
                }
            }
        }
    }
    // Any other node interior in no direction (the hard sphere; the densest phi of a line's
    // end) takes the root mean square of the measured ones at its volume fraction.
    let mut fallback: BTreeMap<(u64, String), (f64, usize)> = BTreeMap::new();
    for (n, e) in out.iter().enumerate() {
        if let Some(e) = e {
            if atlas.file.nodes[n].source == "exact" {
                continue;
            }
            for (q, v) in e {
                let entry = fallback
                    .entry((atlas.file.nodes[n].phi.to_bits(), q.clone()))
                    .or_insert((0.0, 0));
                entry.0 += v * v;
                entry.1 += 1;
            }
        }
    }
    out.into_iter()
        .enumerate()
        .map(|(n, e)| {
            e.unwrap_or_else(|| {
                let phi = atlas.file.nodes[n].phi.to_bits();
                COEFFICIENTS
                    .iter()
                    .filter_map(|q| {
                        let (sum, count) = fallback.get(&(phi, q.to_string()))?;
                        Some((q.to_string(), (sum / *count as f64).sqrt()))
                    })
                    .collect()
            })
        })
        .collect()
}
