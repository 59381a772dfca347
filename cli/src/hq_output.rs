//! `H(q)` of a finished job as the command line shows it: a summary, a CSV of every shell
//! and an SVG of `H(q)`, `S(q)` and `D(q)/D0` against `q b`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use csm_shared::service::{Estimate, HqResult};

use crate::figures::{Axes, Legend, Series, chart};

/// `value ± total error`; without an order series the systematic error is unknown (`null`),
/// and the standard error is shown alone, saying so.
fn pm(e: &Estimate) -> String {
    let se = e.stderr.unwrap_or(f64::NAN);
    match e.systematic {
        Some(sys) => format!("{:.4} ± {:.4}", e.value, se.hypot(sys)),
        None => format!("{:.4} ± {se:.4} (systematic unknown)", e.value),
    }
}

/// The summary lines of `csm run --hq`.
pub fn print(hq: &HqResult) {
    println!(
        "H(q) ({} shells, q b <= {}, box L = {:.3} b; finite-size term {:+.5} S(q) included):",
        hq.shells.len(),
        hq.q_max,
        hq.box_length,
        hq.finite_size
    );
    if let Some(p) = &hq.peak {
        println!(
            "  peak of S(q): q_m b = {:.3}, S(q_m) = {}, H(q_m) = {}, H_distinct(q_m) = {}",
            p.q,
            pm(&p.s),
            pm(&p.h),
            pm(&p.h_distinct)
        );
    }
    if let Some(dc) = &hq.dc {
        println!(
            "  Dc/D0t = K/S(0) = {} (Carnahan-Starling S(0) = {:.5})",
            pm(dc),
            hq.s0_carnahan_starling
        );
    }
    if let (Some(dc), Some(s0)) = (&hq.dc_measured_s0, &hq.s0_measured) {
        println!("  Dc/D0t with the measured S(0) = {}: {}", pm(s0), pm(dc));
    }
    if let Some(g) = &hq.gse {
        println!(
            "  generalized Stokes-Einstein ratio (Dt/D0t)(eta_inf/eta0) = {}",
            pm(g)
        );
    }
}

/// Writes `hq-JOB.csv` (one row per shell: value, standard error and systematic error of H,
/// H_distinct, S and D/D0) and `hq-JOB.svg` into `dir`; returns their paths.
pub fn write(hq: &HqResult, dir: &Path, job: i64) -> Result<(PathBuf, PathBuf)> {
    let csv_path = dir.join(format!("hq-{job}.csv"));
    let mut w = csv::Writer::from_path(&csv_path)
        .with_context(|| format!("writing {}", csv_path.display()))?;
    w.write_record([
        "n2",
        "q_b",
        "count",
        "H",
        "H_stderr",
        "H_systematic",
        "H_distinct",
        "H_distinct_stderr",
        "S",
        "S_stderr",
        "D_over_D0",
        "D_over_D0_stderr",
    ])?;
    let f = |x: f64| format!("{x:.8}");
    let opt = |x: Option<f64>| x.map_or(String::new(), f);
    for s in &hq.shells {
        w.write_record([
            s.n2.to_string(),
            f(s.q),
            s.count.to_string(),
            f(s.h.value),
            opt(s.h.stderr),
            opt(s.h.systematic),
            f(s.h_distinct.value),
            opt(s.h_distinct.stderr),
            f(s.s.value),
            opt(s.s.stderr),
            f(s.d_over_d0.value),
            opt(s.d_over_d0.stderr),
        ])?;
    }
    w.flush()?;
    let svg_path = dir.join(format!("hq-{job}.svg"));
    let series =
        |name: &str, colour: usize, pick: fn(&csm_shared::service::HqShellResult) -> &Estimate| {
            Series {
                name: name.to_string(),
                points: hq
                    .shells
                    .iter()
                    .map(|s| {
                        let e = pick(s);
                        (s.q, e.value, e.stderr.unwrap_or(0.0))
                    })
                    .collect(),
                filled: true,
                colour,
            }
        };
    chart(
        &svg_path,
        &format!("H(q), S(q) and D(q)/D0 of job {job} (shells of q = 2 pi n / L)"),
        "q b",
        "H(q), S(q), D(q)/D0",
        (Axes::Linear, Legend::UpperRight),
        &[
            series("H(q)", 0, |s| &s.h),
            series("S(q)", 1, |s| &s.s),
            series("D(q)/D0", 2, |s| &s.d_over_d0),
        ],
    )?;
    Ok((csv_path, svg_path))
}
