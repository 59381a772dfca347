//! The extrapolation beyond the densest nodes checked on the nodes themselves: the atlas
//! rebuilt without its densest layer extrapolates onto the layer left out (0.05 beyond its
//! own densest nodes on the atlas of record, the reach of the extrapolation), and its answers
//! are compared with those nodes: per coefficient the root mean square and largest deviation
//! relative to the node's value, the mean reported error, and how many nodes lie within the
//! combined error `sqrt(atlas total^2 + node total^2)` (docs/atlas.md §2).
//!
//!     cargo run --release -p csm-atlas --example extrapolation_check -- [ATLAS_FILE]

use csm_atlas::{Atlas, AtlasFile};
use csm_shared::service::COEFFICIENTS;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "atlas/data/atlas.json".into());
    let file: AtlasFile = serde_json::from_str(&std::fs::read_to_string(&path)?)?;
    let mut phis: Vec<f64> = file.nodes.iter().map(|n| n.phi).collect();
    phis.sort_by(f64::total_cmp);
    phis.dedup();
    let checked = *phis.last().ok_or("an atlas without nodes")?;
    println!("{path}: the layer phi = {checked} predicted by extrapolation from the layers below");
    let below = *phis.iter().rev().nth(1).ok_or("an atlas of one layer")?;
    let mut reduced = file.clone();
    reduced.nodes.retain(|n| n.phi <= below);
    let atlas = Atlas::new(reduced)?;
    println!(
        "from the nodes up to phi {below} (extrapolating {:.2} beyond them):",
        checked - below
    );
    for q in COEFFICIENTS {
        let (mut sq, mut largest, mut reported, mut within, mut n) = (0.0, 0.0f64, 0.0, 0, 0);
        for node in file.nodes.iter().filter(|n| n.phi == checked) {
            let Some(v) = node.values.get(q) else {
                continue;
            };
            if node.source == "exact" {
                continue;
            }
            let e = atlas.estimate(node.gamma, node.y, node.phi, None)?;
            let Some(a) = e.coefficients.get(q) else {
                continue;
            };
            let dev = (a.value - v.value) / v.value;
            sq += dev * dev;
            largest = largest.max(dev.abs());
            reported += a.total / v.value.abs();
            within += usize::from(a.agrees_with(v.value, v.total));
            n += 1;
        }
        if n == 0 {
            continue;
        }
        println!(
            "  {q:>3}: rms {:.2} %, largest {:.2} %, mean reported {:.2} %, within the combined error {within} of {n}",
            100.0 * (sq / n as f64).sqrt(),
            100.0 * largest,
            100.0 * reported / n as f64,
        );
    }
    Ok(())
}
