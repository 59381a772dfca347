//! The leave-out interpolation error of an atlas file, root mean square per volume fraction
//! and coefficient, relative to the nodes' values: the measure by which the baselines were
//! chosen (docs/atlas.md §2).
//!
//!     cargo run --release -p csm-atlas --example leave_out -- [ATLAS_FILE [ONLY_NODES_OF]]
//!
//! With a second file, only the nodes that file also holds are counted: an atlas with nodes
//! added is compared with the one before on the same nodes, since the added ones carry
//! leave-out errors of their own that the one before never measured.

use std::collections::BTreeMap;

use csm_atlas::{Atlas, AtlasFile};
use csm_shared::service::COEFFICIENTS;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "atlas/data/atlas.json".into());
    let read = |p: &str| -> Result<AtlasFile, Box<dyn std::error::Error>> {
        Ok(serde_json::from_str(&std::fs::read_to_string(p)?)?)
    };
    let atlas = Atlas::new(read(&path)?)?;
    let only: Option<Vec<(f64, f64, f64)>> = match std::env::args().nth(2) {
        Some(p) => Some(
            read(&p)?
                .nodes
                .iter()
                .map(|n| (n.gamma, n.y, n.phi))
                .collect(),
        ),
        None => None,
    };
    let mut sums: BTreeMap<(u64, &str), (f64, usize)> = BTreeMap::new();
    for (node, errors) in atlas.file().nodes.iter().zip(atlas.leave_out_errors()) {
        if node.source == "exact" || node.phi > atlas.info().phi_max {
            continue;
        }
        if let Some(only) = &only
            && !only.contains(&(node.gamma, node.y, node.phi))
        {
            continue;
        }
        for q in COEFFICIENTS {
            let (Some(e), Some(v)) = (errors.get(q), node.values.get(q)) else {
                continue;
            };
            let entry = sums.entry((node.phi.to_bits(), q)).or_default();
            entry.0 += (e / v.value).powi(2);
            entry.1 += 1;
        }
    }
    println!("{path}: K smoothed per layer (docs/atlas.md §2)");
    for l in atlas.smoothing() {
        println!(
            "{:>4}  phi {}: degree {}, chi2/dof {:.2}, leave-one-out rms {:.2} %, misfit {:.2} %",
            l.coefficient,
            l.phi,
            l.fit.degree,
            l.fit.chi2,
            100.0 * l.fit.leave_out_rms,
            100.0 * l.fit.misfit
        );
    }
    println!("{path}: rms leave-out interpolation error / value, per phi");
    for q in COEFFICIENTS {
        let row: Vec<String> = sums
            .iter()
            .filter(|((_, c), _)| *c == q)
            .map(|((phi, _), (sum, n))| {
                format!(
                    "{}: {:.2} %",
                    f64::from_bits(*phi),
                    100.0 * (sum / *n as f64).sqrt()
                )
            })
            .collect();
        println!("{q:>4}  {}", row.join("  "));
    }
    Ok(())
}
