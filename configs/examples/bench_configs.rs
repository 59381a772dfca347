//! Benchmark and decorrelation measurement behind `schedule::TAU_TABLE`.
//!
//! `cargo run --release -p csm-configs --example bench_configs [-- --table]`
//!
//! Prints the wall time of one equilibrated N = 256, phi = 0.45 configuration (mean over a few
//! indices) and the integrated autocorrelation times that set its sweep count. With `--table`
//! it re-measures the whole table (N = 256, every tabulated phi; about a minute).
use std::time::Instant;

use csm_configs::decorrelation::measure_decorrelation;
use csm_configs::generate;
use csm_configs::schedule::{TAU_TABLE, equilibration_sweeps, tau_model};

fn main() {
    let table = std::env::args().any(|a| a == "--table");
    let (n, phi) = (256, 0.45);
    // Warm-up, then timed runs over several configuration indices.
    let _ = generate(1, 1000, n, phi).expect("generate");
    let runs = 10;
    let t0 = Instant::now();
    let mut report = None;
    for k in 0..runs {
        report = Some(generate(1, k, n, phi).expect("generate").report);
    }
    let per = t0.elapsed().as_secs_f64() / runs as f64;
    let r = report.unwrap();
    println!(
        "N = {n}, phi = {phi}: {:.1} ms per equilibrated configuration (mean of {runs})",
        per * 1e3
    );
    println!(
        "  sweeps: compression {}, tuning {}, equilibration {} (= 30 x tau_model {:.1}); step {:.4}, acceptance {:.3}",
        r.compression_sweeps,
        r.tuning_sweeps,
        r.equilibration_sweeps,
        r.tau_sweeps,
        r.step,
        r.acceptance
    );
    for &(n, phi) in &[(2000usize, 0.45), (2000, 0.55)] {
        let t0 = Instant::now();
        let g = generate(1, 0, n, phi).expect("generate");
        println!(
            "N = {n}, phi = {phi}: {:.2} s; sweeps: compression {}, equilibration {}",
            t0.elapsed().as_secs_f64(),
            g.report.compression_sweeps,
            g.report.equilibration_sweeps
        );
    }
    let phis: Vec<f64> = if table {
        TAU_TABLE.iter().map(|r| r.0).filter(|&p| p > 0.0).collect()
    } else {
        vec![0.45]
    };
    println!("decorrelation, N = 256 (integrated autocorrelation time, sweeps):");
    println!(
        "  phi    tau S(kmin)  tau S(kpeak)  tabulated tau  sweeps used  sweeps/tau_measured  step   acc"
    );
    for phi in phis {
        let sweeps = 40_000;
        let d = measure_decorrelation(7, 256, phi, sweeps).expect("measure");
        let f = |t: Option<f64>| t.map_or("n/a".to_string(), |t| format!("{t:.2}"));
        let used = equilibration_sweeps(256, phi);
        println!(
            "  {phi:.2}   {:>10}  {:>12}  {:>13.1}  {:>11}  {:>19}  {:.3}  {:.3}",
            f(d.tau_kmin),
            f(d.tau_kpeak),
            tau_model(256, phi),
            used,
            d.tau_max()
                .map_or("n/a".into(), |t| format!("{:.1}", used as f64 / t)),
            d.step,
            d.acceptance
        );
    }
}
