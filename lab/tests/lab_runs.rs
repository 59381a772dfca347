//! The short, CI-sized runs of `csm-lab` (the full ones are on demand, see docs/service.md
//! §8, "Reliability runs"): a load test, a chaos run against the `csm` binary's server and
//! workers, and a schema-driven fuzz run.

use std::process::Command;
use std::time::Instant;

use serde_json::Value;

const LAB: &str = env!("CARGO_BIN_EXE_csm-lab");

/// Runs `csm-lab ARGS --json`, requires success, returns the JSON report.
fn report(args: &[&str]) -> Value {
    let start = Instant::now();
    let out = Command::new(LAB)
        .args(args)
        .arg("--json")
        .env("RUST_LOG", "error")
        .output()
        .expect("csm-lab runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    eprintln!(
        "csm-lab {} took {:.1} s\n{stdout}",
        args.join(" "),
        start.elapsed().as_secs_f64()
    );
    assert!(
        out.status.success(),
        "csm-lab {args:?} failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(&stdout).expect("a JSON report")
}

#[test]
fn load_test_short() {
    let r = report(&[
        "loadtest",
        "--workers",
        "20",
        "--batches",
        "1000",
        "--jobs",
        "4",
    ]);
    assert_eq!(r["violations"], serde_json::json!([]));
    assert_eq!(r["results_accepted"], 1000);
    assert_eq!(r["configurations_stored"], 1000);
    assert_eq!(
        (
            r["server_errors"].as_u64(),
            r["worker_warnings"].as_u64(),
            r["results_duplicate"].as_u64()
        ),
        (Some(0), Some(0), Some(0))
    );
    assert!(r["leases_granted"].as_u64().unwrap() >= 1000);
    assert!(
        r["lease_latency_p99_ms"].as_f64().unwrap()
            >= r["lease_latency_median_ms"].as_f64().unwrap()
    );
    assert!(r["batches_per_second"].as_f64().unwrap() > 0.0);
}

/// Needs the `csm` beside `csm-lab` built with its fault hooks:
/// `cargo test --workspace --release --features csm/fault-hooks,csm-lab/fault-hooks`.
#[test]
#[cfg_attr(
    not(feature = "fault-hooks"),
    ignore = "needs --features csm/fault-hooks,csm-lab/fault-hooks"
)]
fn chaos_short() {
    let csm =
        std::path::Path::new(LAB).with_file_name(format!("csm{}", std::env::consts::EXE_SUFFIX));
    assert!(
        csm.is_file(),
        "chaos needs the csm binary beside csm-lab ({}): run the workspace's tests with --features csm/fault-hooks,csm-lab/fault-hooks, or cargo build --release -p csm --features fault-hooks first",
        csm.display()
    );
    let csm = csm.to_string_lossy().into_owned();
    let r = report(&["chaos", "--faults", "8", "--configs", "48", "--csm", &csm]);
    assert_eq!(r["violations"], serde_json::json!([]));
    assert!(
        r["worker_kills"].as_u64().unwrap() >= 1 && r["server_kills"].as_u64().unwrap() >= 1,
        "{r}"
    );
    assert!(r["max_relative_difference"].as_f64().unwrap() <= 1e-12);
    let p = &r["poison"];
    assert_eq!(
        (
            p["status"].as_str(),
            p["attempts"].as_u64(),
            p["job_status"].as_str()
        ),
        (Some("failed"), Some(3), Some("failed")),
        "{p}"
    );
    assert_eq!(p["other_batches_done"], p["other_batches"]);
}

#[test]
fn fuzz_short() {
    let r = report(&["fuzz", "--requests", "1200", "--seed", "7"]);
    assert_eq!(r["findings"], serde_json::json!([]));
    assert_eq!(r["requests"], 1200);
    let statuses = r["statuses"].as_object().unwrap();
    for s in ["200", "400", "401", "404", "422"] {
        assert!(statuses.contains_key(s), "no {s} answer in {statuses:?}");
    }
    assert!(r["invalid_requests"].as_u64().unwrap() >= 200, "{r}");
    assert!(r["operations"].as_object().unwrap().len() >= 13);
}
