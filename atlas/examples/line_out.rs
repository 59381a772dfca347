//! The interpolation across lines measured by leaving a whole line of constant gamma out: the
//! atlas without the line's nodes answers at each of them, and the relative deviation from the
//! node's value is summarized per volume fraction and coefficient (root mean square and
//! largest). The gap such an atlas bridges is that between the line's neighbours, so the
//! numbers bound from above what the atlas with the line errs between it and a neighbour
//! (docs/atlas.md §2).
//!
//!     cargo run --release -p csm-atlas --example line_out -- [ATLAS_FILE [GAMMA ...]]
//!
//! Without lines given, every line strictly inside (0, 1) is left out in turn.

use csm_atlas::{Atlas, AtlasFile};
use csm_shared::service::COEFFICIENTS;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = args
        .next()
        .unwrap_or_else(|| "atlas/data/atlas.json".into());
    let file: AtlasFile = serde_json::from_str(&std::fs::read_to_string(&path)?)?;
    let mut lines: Vec<f64> = args.map(|a| a.parse()).collect::<Result<_, _>>()?;
    if lines.is_empty() {
        lines = file
            .nodes
            .iter()
            .map(|n| n.gamma)
            .filter(|&g| 0.0 < g && g < 1.0)
            .collect();
        lines.sort_by(f64::total_cmp);
        lines.dedup();
    }
    let phi_max = Atlas::new(file.clone())?.info().phi_max;
    println!("| line left out | phi | coefficient | rms | largest | nodes |");
    println!("|---|---|---|---|---|---|");
    for line in lines {
        let mut without = file.clone();
        without.nodes.retain(|n| n.gamma != line);
        let atlas = Atlas::new(without)?;
        let on_line: Vec<_> = file
            .nodes
            .iter()
            .filter(|n| n.gamma == line && n.source == "job" && n.phi <= phi_max)
            .collect();
        let mut phis: Vec<f64> = on_line.iter().map(|n| n.phi).collect();
        phis.sort_by(f64::total_cmp);
        phis.dedup();
        for phi in phis {
            let nodes: Vec<_> = on_line.iter().filter(|n| n.phi == phi).collect();
            for q in COEFFICIENTS {
                let mut devs = Vec::new();
                for n in &nodes {
                    let (Some(mine), Ok(est)) =
                        (n.values.get(q), atlas.estimate(n.gamma, n.y, n.phi, None))
                    else {
                        continue;
                    };
                    if let Some(a) = est.coefficients.get(q) {
                        devs.push(a.value / mine.value - 1.0);
                    }
                }
                if devs.is_empty() {
                    continue;
                }
                let rms = (devs.iter().map(|d| d * d).sum::<f64>() / devs.len() as f64).sqrt();
                let largest = devs.iter().fold(0.0_f64, |m, d| m.max(d.abs()));
                println!(
                    "| {line} | {phi} | {q} | {:.2} % | {:.2} % | {} |",
                    100.0 * rms,
                    100.0 * largest,
                    devs.len()
                );
            }
        }
    }
    Ok(())
}
