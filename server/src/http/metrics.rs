//! `/metrics`: the store's counts and the counters since start-up, in the Prometheus text
//! format.

use std::sync::atomic::Ordering;

use axum::extract::State;
use axum::http::header;
use axum::response::{IntoResponse, Response};
use csm_shared::service::{ApiErrorBody, JobStatus};

use super::error::ApiError;
use super::state::{AppState, FleetCounters, FleetKey};
use crate::time::now_ms;

/// Service metrics.
///
/// Jobs and batches by status, leases, expiries, failures, results and configurations per
/// second, in the Prometheus text format.
#[utoipa::path(get, path = "/metrics", operation_id = "metrics", tag = "service", security(("clientToken" = [])),
    responses(
        (status = 200, description = "Prometheus text format.", content_type = "text/plain", body = String),
        (status = 401, description = "Missing or wrong client token.", body = ApiErrorBody)))]
pub(crate) async fn metrics(State(s): State<AppState>) -> Result<Response, ApiError> {
    use std::fmt::Write;
    let now = now_ms();
    let window_ms = 60_000.min((now - s.started_ms).max(1000));
    let counts = s.store.counts(now - window_ms).await?;
    let (jobs, batches, recent) = (counts.jobs, counts.batches, counts.recent_configurations);
    let m = &s.metrics;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# HELP csm_jobs Jobs in the store by status.\n# TYPE csm_jobs gauge"
    );
    for st in JobStatus::ALL {
        let c = jobs
            .iter()
            .find(|(s, _)| s == st.as_str())
            .map_or(0, |(_, c)| *c);
        let _ = writeln!(out, "csm_jobs{{status=\"{}\"}} {c}", st.as_str());
    }
    let _ = writeln!(
        out,
        "# HELP csm_batches Batches in the store by status.\n# TYPE csm_batches gauge"
    );
    for st in ["pending", "leased", "done", "failed", "canceled"] {
        let c = batches.iter().find(|(s, _)| s == st).map_or(0, |(_, c)| *c);
        let _ = writeln!(out, "csm_batches{{status=\"{st}\"}} {c}");
    }
    let counters = [
        (
            "csm_batches_leased_total",
            "Leases handed out since start-up.",
            &m.batches_leased,
        ),
        (
            "csm_batches_expired_total",
            "Leases that expired since start-up.",
            &m.batches_expired,
        ),
        (
            "csm_batches_failed_total",
            "Batches failed for good (3 failures or expiries, reported by workers or found by the upkeep) since start-up.",
            &m.batches_failed,
        ),
        (
            "csm_leases_refused_total",
            "Lease requests refused since start-up because the worker's build speaks another protocol or has another numerics fingerprint.",
            &m.leases_refused,
        ),
        (
            "csm_results_accepted_total",
            "Result posts merged since start-up.",
            &m.results_accepted,
        ),
        (
            "csm_results_duplicate_total",
            "Repeated result posts ignored since start-up.",
            &m.results_duplicate,
        ),
        (
            "csm_results_rejected_total",
            "Result posts refused (stale lease, bad values) since start-up.",
            &m.results_rejected,
        ),
        (
            "csm_configurations_total",
            "Configurations merged since start-up.",
            &m.configurations,
        ),
        (
            "csm_jobs_submitted_total",
            "New jobs since start-up.",
            &m.jobs_submitted,
        ),
        (
            "csm_http_server_errors_total",
            "Responses with a 5xx status since start-up.",
            &m.server_errors,
        ),
    ];
    for (name, help, c) in counters {
        let _ = writeln!(
            out,
            "# HELP {name} {help}\n# TYPE {name} counter\n{name} {}",
            c.load(Ordering::Relaxed)
        );
    }
    let _ = writeln!(
        out,
        "# HELP csm_configurations_per_second Configurations merged per second over the last minute.\n# TYPE csm_configurations_per_second gauge\ncsm_configurations_per_second {}",
        recent as f64 * 1000.0 / window_ms as f64
    );
    write_fleet(&mut out, &s.fleet_counters(), now);
    Ok(([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], out).into_response())
}

/// A label value in the text format: backslash, double quote and newline escaped.
fn label(v: &str) -> String {
    v.replace('\\', "\\\\")
        .replace('"', "\\\"")
        .replace('\n', "\\n")
}

/// The `csm_worker_*` families: per worker process and build (`worker`, `version`, `commit`
/// labels), what it did since start-up.
fn write_fleet(out: &mut String, fleet: &[(FleetKey, FleetCounters)], now: i64) {
    use std::fmt::Write;
    type Value = fn(&FleetCounters, i64) -> f64;
    let families: [(&str, &str, &str, Value); 5] = [
        (
            "csm_worker_leases_total",
            "counter",
            "Batches leased to the worker since start-up.",
            |c, _| c.leases as f64,
        ),
        (
            "csm_worker_batches_total",
            "counter",
            "The worker's batches merged since start-up.",
            |c, _| c.batches as f64,
        ),
        (
            "csm_worker_configurations_total",
            "counter",
            "Configurations of the worker's merged batches since start-up.",
            |c, _| c.configurations as f64,
        ),
        (
            "csm_worker_solve_seconds_total",
            "counter",
            "Solver seconds of those configurations (the worker's clock).",
            |c, _| c.solve_seconds,
        ),
        (
            "csm_worker_last_seen_seconds",
            "gauge",
            "Seconds since the worker last called.",
            |c, now| (now - c.last_seen_ms).max(0) as f64 / 1000.0,
        ),
    ];
    for (name, kind, help, value) in families {
        let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} {kind}");
        for (k, c) in fleet {
            let _ = writeln!(
                out,
                "{name}{{worker=\"{}\",version=\"{}\",commit=\"{}\"}} {}",
                label(&k.worker),
                label(&k.version),
                label(&k.commit),
                value(c, now)
            );
        }
    }
}
