//! The short coverage study (`csm coverage`): the precision scheme on 30 independent seeds at
//! three state points, a base level of 16 configurations and an order-difference level on 4
//! of them with two-body corrections: the shape and the smallest counts of the service's
//! plans, at N = 27. Fails when the reported standard errors (with
//! their degrees of freedom) are too small for the seed-to-seed scatter of any coefficient:
//! chi-squared p below 0.001.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

/// Runs `csm coverage ARGS --out OUT`, printing its output; fails when it fails.
fn coverage(args: &[&str], out: &Path) {
    let run = Command::new(env!("CARGO_BIN_EXE_csm"))
        .arg("coverage")
        .args(args)
        .arg("--out")
        .arg(out)
        .env("RUST_LOG", "warn")
        .output()
        .expect("csm coverage runs");
    let stdout = String::from_utf8_lossy(&run.stdout);
    eprintln!("{stdout}{}", String::from_utf8_lossy(&run.stderr));
    assert!(run.status.success());
}

/// The rows of a CSV file, each by column name.
fn table(path: &Path) -> Vec<BTreeMap<String, String>> {
    let mut reader = csv::Reader::from_path(path).unwrap();
    let headers = reader.headers().unwrap().clone();
    reader
        .records()
        .map(|r| {
            let r = r.unwrap();
            headers
                .iter()
                .zip(r.iter())
                .map(|(h, v)| (h.to_string(), v.to_string()))
                .collect()
        })
        .collect()
}

#[test]
fn reported_standard_errors_cover_the_seed_to_seed_scatter() {
    let dir = tempfile::tempdir().unwrap();
    coverage(
        &[
            "--points",
            "1:inf:0.45,0.9:10:0.15,0:100:0.25",
            "--seeds",
            "30",
            "--n",
            "27",
            "--order",
            "2",
            "--high-order",
            "3",
            "--configs",
            "16",
            "--series-configs",
            "4",
        ],
        dir.path(),
    );
    let rows = table(&dir.path().join("coverage.csv"));
    for r in &rows {
        let p: f64 = r["p_t"].parse().unwrap();
        let s: f64 = r["scatter_over_reported"].parse().unwrap();
        assert!(
            p >= 1e-3,
            "{} at {}:{}:{}: the reported errors are too small (p = {p:.1e}, scatter {s:.2} times the reported error)",
            r["quantity"],
            r["gamma"],
            r["y"],
            r["phi"]
        );
    }
    assert_eq!(rows.len(), 12, "three points times four coefficients");
}

/// The coverage of what users get (`csm coverage --job-target`): the planner's target job
/// through an embedded service on 10 seeds, rounds and stopping included. Fails when its
/// reported standard errors are too small for the seeds' scatter (p below 0.001) or a job
/// misses its target.
#[test]
fn the_planner_s_job_errors_cover_their_scatter() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("jobs.sqlite");
    coverage(
        &[
            "--job-target",
            "0.05",
            "--points",
            "0.9:10:0.15",
            "--seeds",
            "10",
            "--threads",
            "2",
            "--db",
            db.to_str().unwrap(),
        ],
        dir.path(),
    );
    let rows = table(&dir.path().join("job-coverage.csv"));
    for r in &rows {
        let p: f64 = r["p_t"].parse().unwrap();
        assert!(p >= 1e-3, "{}: p = {p:.1e}", r["quantity"]);
        assert_eq!(r["seeds"], "10");
        assert_eq!(
            r["met"], "10",
            "{}: every job meets its target",
            r["quantity"]
        );
    }
    assert_eq!(rows.len(), 4);
    let seeds = table(&dir.path().join("job-seeds.csv"));
    assert_eq!(seeds.len(), 40, "ten seeds times four coefficients");
}
