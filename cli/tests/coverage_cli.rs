//! The short coverage study (`csm coverage`): the precision scheme on 30 independent seeds at
//! three state points, a base level of 16 configurations and an order-difference level on 4
//! of them with two-body corrections: the shape and the smallest counts of the service's
//! plans, at N = 27. Fails when the reported standard errors (with
//! their degrees of freedom) are too small for the seed-to-seed scatter of any coefficient:
//! chi-squared p below 0.001.

use std::process::Command;

#[test]
fn reported_standard_errors_cover_the_seed_to_seed_scatter() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_csm"))
        .args([
            "coverage",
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
            "--out",
        ])
        .arg(dir.path())
        .env("RUST_LOG", "warn")
        .output()
        .expect("csm coverage runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    eprintln!("{stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success());
    let mut reader = csv::Reader::from_path(dir.path().join("coverage.csv")).unwrap();
    let headers = reader.headers().unwrap().clone();
    let col = |name: &str| headers.iter().position(|h| h == name).unwrap();
    let (q, p_t, scatter) = (col("quantity"), col("p_t"), col("scatter_over_reported"));
    let mut rows = 0;
    for record in reader.records() {
        let r = record.unwrap();
        rows += 1;
        let p: f64 = r[p_t].parse().unwrap();
        let s: f64 = r[scatter].parse().unwrap();
        assert!(
            p >= 1e-3,
            "{} at {}:{}:{}: the reported errors are too small (p = {p:.1e}, scatter {s:.2} times the reported error)",
            &r[q],
            &r[0],
            &r[1],
            &r[2]
        );
    }
    assert_eq!(rows, 12, "three points times four coefficients");
}
