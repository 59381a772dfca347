//! Accuracy on demand end to end: `csm run --target 0.05` through the planner, the rounds and
//! the precision scheme, against the published tables (Abade et al. 2012, Tables I-II;
//! tests/data/published-transport-coefficients.csv). Every coefficient must meet the target
//! as reported, and lie within the published accuracy (0.5 %, K 1 %) plus twice its total
//! error of the published value. The planner must take the cheap N = 27 level where its
//! error table allows it (gamma 0.9, y 10, phi 0.25), and rule it out where the table shows
//! its systematic error is over the target (hard spheres at phi 0.45, where K is 4.5 % of its
//! dilute value and N = 27 misses by its finite-size residual and truncation error).

use std::process::Command;

use csm_shared::service::{Estimate, JobView};

const CSM: &str = env!("CARGO_BIN_EXE_csm");

fn published(quantity: &str, gamma: f64, y: f64, phi: f64) -> f64 {
    let data = include_str!("../../tests/data/published-transport-coefficients.csv");
    // The table lists hard spheres once, under y = 0.
    let y = if gamma == 1.0 { 0.0 } else { y };
    data.lines()
        .filter(|l| !l.starts_with('#'))
        .skip(1)
        .find_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let num = |i: usize| f[i].parse::<f64>().unwrap();
            (f[0] == quantity
                && (num(1) - y).abs() < 1e-9
                && (num(2) - gamma).abs() < 1e-9
                && (num(3) - phi).abs() < 1e-9)
                .then(|| num(4))
        })
        .unwrap_or_else(|| panic!("no published {quantity} at {gamma} {y} {phi}"))
}

fn run(gamma: f64, y: &str, phi: f64, target: f64, dir: &std::path::Path) -> (JobView, String) {
    let out = Command::new(CSM)
        .args(["run", "--gamma", &gamma.to_string(), "--y", y])
        .args(["--phi", &phi.to_string(), "--target", &target.to_string()])
        // The planner's choice is what is tested: never an answer from the atlas.
        .arg("--compute")
        .arg("--db")
        .arg(dir.join("jobs.sqlite"))
        .arg("--out")
        .arg(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let job =
        serde_json::from_str(&std::fs::read_to_string(dir.join("job-1.json")).unwrap()).unwrap();
    (job, String::from_utf8_lossy(&out.stdout).into_owned())
}

fn check(job: &JobView, gamma: f64, y: f64, phi: f64, target: f64) {
    let c = job.result.coefficients.as_ref().expect("coefficients");
    let named: [(&str, &Estimate, f64); 4] = [
        ("Dt", &c.dt, 0.005),
        ("Dr", &c.dr, 0.005),
        ("K", &c.k, 0.01),
        ("eta", c.eta.as_ref().expect("eta"), 0.005),
    ];
    for (q, e, accuracy) in named {
        let total = e.total.expect("a target job reports the total error");
        assert_eq!(e.met, Some(true), "{q}: {e:?}");
        assert!(total <= target * e.value.abs(), "{q}: {e:?}");
        assert!(
            e.finite_size_residual.is_some_and(|r| r > 0.0),
            "{q}: {e:?}"
        );
        let p = published(q, gamma, y, phi);
        assert!(
            (e.value - p).abs() <= accuracy * p + 2.0 * total,
            "{q} at {gamma} {y} {phi}: {} vs published {p} (total {total})",
            e.value
        );
    }
}

#[test]
fn loose_targets_take_the_cheap_level_where_the_error_table_allows_it() {
    let dir = tempfile::tempdir().unwrap();
    let (job, printed) = run(0.9, "10", 0.25, 0.05, dir.path());
    let planner = job.spec.planner.as_ref().expect("the planner's choice");
    let chosen = &planner.alternatives[planner.chosen];
    assert_eq!(chosen.n, 27, "{planner:?}");
    assert!(chosen.meets_target);
    assert_eq!(job.spec.plan[0].n, 27);
    assert!(printed.contains("plan: "), "{printed}");
    check(&job, 0.9, 10.0, 0.25, 0.05);
}

#[test]
fn the_cheap_level_is_ruled_out_where_its_systematic_error_is_over_the_target() {
    let dir = tempfile::tempdir().unwrap();
    let (job, _) = run(1.0, "inf", 0.45, 0.05, dir.path());
    let planner = job.spec.planner.as_ref().expect("the planner's choice");
    let cheap = &planner.alternatives[0];
    assert_eq!(cheap.n, 27);
    assert!(!cheap.meets_target, "{planner:?}");
    assert!(
        cheap.note.contains("k: predicted systematic error"),
        "{}",
        cheap.note
    );
    assert!(planner.alternatives[planner.chosen].n > 27, "{planner:?}");
    check(&job, 1.0, f64::INFINITY, 0.45, 0.05);
}

/// `planner.csv` of `csm bench planner` as maps from column name to field.
fn bench_rows(
    dir: &std::path::Path,
    extra: &[&str],
) -> Vec<std::collections::BTreeMap<String, String>> {
    let out = dir.join("bench");
    let run = Command::new(CSM)
        .args([
            "bench",
            "planner",
            "--scenes",
            "0.9:10:0.25",
            "--targets",
            "0.2",
        ])
        .args(extra)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("running csm bench planner");
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let mut reader = csv::Reader::from_path(out.join("planner.csv")).unwrap();
    let header = reader.headers().unwrap().clone();
    reader
        .records()
        .map(|r| {
            let r = r.unwrap();
            header
                .iter()
                .map(String::from)
                .zip(r.iter().map(String::from))
                .collect()
        })
        .collect()
}

#[test]
fn the_planner_bench_starts_at_the_atlas_rung() {
    let dir = tempfile::tempdir().unwrap();
    let rows = bench_rows(dir.path(), &[]);
    // The atlas's answer first, then the run of target 0.2, which the atlas meets: answered
    // from it with no configuration, the same values.
    assert_eq!(rows.len(), 8, "{rows:?}");
    let (rung, run) = rows.split_at(4);
    for (a, r) in rung.iter().zip(run) {
        assert_eq!(
            (a["plan"].as_str(), a["source"].as_str()),
            ("atlas", "atlas")
        );
        assert!(a["target"].is_empty() && a["met"].is_empty());
        assert_eq!(
            (r["plan"].as_str(), r["source"].as_str()),
            ("planner", "atlas")
        );
        assert_eq!((r["base_configs"].as_str(), r["n"].as_str()), ("0", "0"));
        assert_eq!(a["quantity"], r["quantity"]);
        assert_eq!(a["value"], r["value"]);
        let published = published(&a["quantity"], 0.9, 10.0, 0.25);
        assert_eq!(a["published"].parse::<f64>().unwrap(), published);
    }
    // The chart is drawn from the CSV: --replot, running nothing, draws the same one.
    let svg = dir.path().join("bench/planner.svg");
    let drawn = std::fs::read_to_string(&svg).unwrap();
    assert!(
        drawn.contains("0.9:10:0.25"),
        "the scene's line is labelled"
    );
    std::fs::remove_file(&svg).unwrap();
    let replot = Command::new(CSM)
        .args(["bench", "planner", "--replot", "--out"])
        .arg(dir.path().join("bench"))
        .output()
        .unwrap();
    assert!(
        replot.status.success(),
        "{}",
        String::from_utf8_lossy(&replot.stderr)
    );
    assert_eq!(std::fs::read_to_string(&svg).unwrap(), drawn);
    // With --compute the same target is computed: the planner's N = 27 level.
    let rows = bench_rows(dir.path(), &["--compute"]);
    assert_eq!(rows.len(), 8, "{rows:?}");
    for r in &rows[4..] {
        assert_eq!(
            (r["plan"].as_str(), r["source"].as_str()),
            ("planner", "job")
        );
        assert_eq!(r["n"], "27");
        assert!(r["base_configs"].parse::<u32>().unwrap() >= 16);
        assert_eq!(r["met"], "1");
    }
}
