//! Held-out draws already computed (`csm atlas validate`'s `validation.csv`, which stores each
//! job's value and total) judged again against the atlas of record as it answers now, without
//! running their jobs again: how a change of the interpolation moves the deviations of draws
//! made before it (docs/atlas.md §4). Points beyond `--phi-max` (0.45) are left out.
//!
//!     cargo run --release -p csm-atlas --example stored_draws -- FILE...

use std::collections::BTreeMap;

use csm_atlas::Atlas;
use csm_shared::service::held_out_bound;

/// Per coefficient: deviations relative to the job, and how many lay within the combined error.
#[derive(Default)]
struct Tally {
    deviations: Vec<f64>,
    within: usize,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let atlas = Atlas::embedded()?;
    let phi_max = 0.45;
    for path in std::env::args().skip(1) {
        let text = std::fs::read_to_string(&path)?;
        let mut lines = text.lines();
        let head: Vec<&str> = lines.next().ok_or("empty file")?.split(',').collect();
        let col = |name: &str| {
            head.iter()
                .position(|h| *h == name)
                .ok_or(format!("{path}: no column {name}"))
        };
        let (cg, cy, cp, cq) = (col("gamma")?, col("y")?, col("phi")?, col("quantity")?);
        let (cv, ct) = (col("job_value")?, col("job_total")?);
        let mut tallies: BTreeMap<String, Tally> = BTreeMap::new();
        for line in lines {
            let f: Vec<&str> = line.split(',').collect();
            let num = |i: usize| f[i].parse::<f64>();
            let (g, y, phi) = (num(cg)?, num(cy)?, num(cp)?);
            if phi > phi_max {
                continue;
            }
            let (job, job_total) = (num(cv)?, num(ct)?);
            let estimate = atlas.estimate(g, y, phi, None)?;
            let Some(v) = estimate.coefficients.get(f[cq]) else {
                continue;
            };
            let tally = tallies.entry(f[cq].to_string()).or_default();
            tally.deviations.push((v.value - job) / job);
            tally.within += usize::from(v.agrees_with(job, job_total));
        }
        println!("{path} (phi <= {phi_max}):");
        for (q, t) in &tallies {
            let n = t.deviations.len() as f64;
            let rms = (t.deviations.iter().map(|d| d * d).sum::<f64>() / n).sqrt();
            let mean = t.deviations.iter().sum::<f64>() / n;
            let largest = t.deviations.iter().fold(0.0_f64, |a, d| a.max(d.abs()));
            let bound = held_out_bound(q);
            let inside = t.deviations.iter().filter(|d| d.abs() <= bound).count();
            println!(
                "  {q:>4}: {} points, largest |deviation| {:.2} %, rms {:.2} %, mean {:+.2} %, within {} %: {inside}, within the combined error: {}",
                t.deviations.len(),
                100.0 * largest,
                100.0 * rms,
                100.0 * mean,
                100.0 * bound,
                t.within
            );
        }
    }
    Ok(())
}
