//! The short, CI-sized runs of `csm-lab` (the full ones are on demand, see docs/service.md
//! §8, "Reliability runs"): a load test, a chaos run against the `csm` binary's server and
//! workers, a schema-driven fuzz run, and a partition run (cut, delayed and half-open links
//! between in-process workers and the server, and a worker drained on a delayed link).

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

#[test]
fn partition_short() {
    let start = Instant::now();
    let r = report(&["partition"]);
    assert_eq!(r["violations"], serde_json::json!([]));
    assert!(
        r["max_relative_difference"].as_f64().unwrap() <= 1e-12,
        "{r}"
    );
    let scenarios = r["scenarios"].as_array().unwrap();
    let names: Vec<&str> = scenarios
        .iter()
        .map(|s| s["scenario"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "cut-expire",
            "cut-heal",
            "delay",
            "server-down",
            "half-open",
            "drain"
        ]
    );
    for s in scenarios {
        assert_eq!(s["passed"], true, "{s}");
        assert_eq!(s["violations"], serde_json::json!([]), "{s}");
        assert!(
            s["max_relative_difference"].as_f64().unwrap() <= 1e-12,
            "{s}"
        );
        // The server's record of the leases agrees with the driver's count.
        assert_eq!(s["fleet_retries"], s["extra_leases"], "{s}");
        assert_eq!(s["fleet_stale_posts"], s["stale_posts_refused"], "{s}");
        assert_eq!(s["fleet_released"], s["released"], "{s}");
        assert_eq!(s["fleet_batches"], r["batches"], "{s}");
        eprintln!(
            "  {:<11} {:>6.2} s ({:.1}x the fault-free run), retried batches {}, stale posts refused {}, released {}; server's record: retries {}, expired {}, released {}, stale posts {}",
            s["scenario"].as_str().unwrap(),
            s["seconds"].as_f64().unwrap(),
            s["slowdown"].as_f64().unwrap(),
            s["retried_batches"],
            s["stale_posts_refused"],
            s["released"],
            s["fleet_retries"],
            s["fleet_expired"],
            s["fleet_released"],
            s["fleet_stale_posts"]
        );
    }
    let by_name = |n: &str| scenarios.iter().find(|s| s["scenario"] == n).unwrap();
    // The late result of the worker cut past its lease is refused; the batch was recomputed.
    assert!(
        by_name("cut-expire")["stale_posts_refused"]
            .as_u64()
            .unwrap()
            >= 1
    );
    assert!(by_name("cut-expire")["retried_batches"].as_u64().unwrap() >= 1);
    // Healed in time: no second lease, nothing refused.
    assert_eq!(by_name("cut-heal")["retried_batches"], 0);
    assert_eq!(by_name("cut-heal")["stale_posts_refused"], 0);
    assert_eq!(by_name("delay")["retried_batches"], 0);
    assert!(by_name("half-open")["half_open_timeouts"].as_u64().unwrap() >= 1);
    // Drained: the batch released once (through the delayed link), leased again, no failure.
    let drain = by_name("drain");
    assert_eq!(drain["released"], 1, "{drain}");
    assert_eq!(drain["fleet_released"], 1, "{drain}");
    assert_eq!(drain["expiries"], 0, "{drain}");
    assert!(drain["retried_batches"].as_u64().unwrap() >= 1, "{drain}");
    let total = start.elapsed().as_secs_f64();
    eprintln!("partition_short: {total:.1} s in all");
    assert!(
        total < 60.0,
        "the partition run took {total:.1} s (want under 60 s)"
    );
}
