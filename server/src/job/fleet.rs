//! Who computed a job: its leases grouped by worker into what each contributed, and the
//! compatibility rule a lease request is held to.

use std::collections::BTreeMap;

use csm_shared::service::{BuildInfo, WorkerContribution};

use super::Invalid;
use super::post::check_name;

/// One lease of a job's batch, as the store keeps it.
#[derive(Clone, Debug, PartialEq)]
pub struct LeaseRecord {
    /// The lease loop's name (`NAME/K` for the worker `NAME`'s loop K).
    pub worker: String,
    pub host: Option<String>,
    pub build: Option<BuildInfo>,
    /// `merged`, `released`, `failed`, `expired`, `canceled`, or `None` while it holds.
    pub outcome: Option<String>,
    pub configs: u64,
    pub solve_seconds: f64,
    pub stale_posts: u64,
}

/// Who contributed to a job: the hosts whose results were merged, and every worker with its
/// leases (the result's provenance).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Fleet {
    pub hosts: Vec<String>,
    pub workers: Vec<WorkerContribution>,
}

impl Fleet {
    /// The distinct builds whose results were merged, in a stable order.
    pub fn merged_builds(&self) -> Vec<BuildInfo> {
        let mut builds: Vec<BuildInfo> = self
            .workers
            .iter()
            .filter(|w| w.batches > 0)
            .filter_map(|w| w.build.clone())
            .collect();
        builds.sort_by(|a, b| {
            (&a.version, &a.commit, a.dirty).cmp(&(&b.version, &b.commit, b.dirty))
        });
        builds.dedup();
        builds
    }
}

/// The worker a lease loop belongs to: `NAME/K` (K digits) is worker `NAME`'s loop K.
pub fn worker_of(lease_loop: &str) -> &str {
    match lease_loop.rsplit_once('/') {
        Some((name, k))
            if !name.is_empty() && !k.is_empty() && k.bytes().all(|b| b.is_ascii_digit()) =>
        {
            name
        }
        _ => lease_loop,
    }
}

/// Every worker that leased one of the job's batches (grouped by name and build), sorted by
/// name.
pub fn contributions(leases: &[LeaseRecord]) -> Vec<WorkerContribution> {
    let mut by: BTreeMap<(String, Option<String>), WorkerContribution> = BTreeMap::new();
    for l in leases {
        let name = worker_of(&l.worker).to_string();
        let key = (name.clone(), l.build.as_ref().map(BuildInfo::describe));
        let w = by.entry(key).or_insert_with(|| WorkerContribution {
            worker: name,
            host: None,
            build: l.build.clone(),
            batches: 0,
            configurations: 0,
            solve_seconds: 0.0,
            retries: 0,
            released: 0,
            failed: 0,
            expired: 0,
            canceled: 0,
            stale_posts: 0,
        });
        if w.host.is_none() || l.outcome.as_deref() == Some("merged") {
            w.host = l.host.clone().or(w.host.take());
        }
        w.stale_posts += l.stale_posts;
        let counter = match l.outcome.as_deref() {
            Some("merged") => {
                w.batches += 1;
                w.configurations += l.configs;
                w.solve_seconds += l.solve_seconds;
                continue;
            }
            Some("released") => &mut w.released,
            Some("failed") => &mut w.failed,
            Some("expired") => &mut w.expired,
            Some("canceled") => &mut w.canceled,
            _ => continue,
        };
        *counter += 1;
        w.retries += 1;
    }
    by.into_values().collect()
}

/// Why a lease request is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LeaseRefusal {
    /// A malformed name, host or build (422).
    #[error(transparent)]
    Invalid(#[from] Invalid),
    /// A build the server may not lease to (409 `incompatible_worker`): the message names
    /// both builds.
    #[error("{0}")]
    Incompatible(String),
}

/// The worker's name and host checked, and its build held to the server's.
pub fn check_lease_request(
    worker: &str,
    host: Option<&str>,
    build: Option<&BuildInfo>,
    server: &BuildInfo,
) -> Result<(), LeaseRefusal> {
    check_name("worker", worker)?;
    if let Some(h) = host {
        check_name("host", h)?;
    }
    let Some(build) = build else {
        return Err(LeaseRefusal::Incompatible(format!(
            "the worker {worker:?} sent no build: it is older than the build handshake (protocol {}); server build {}. Run a worker built from the server's commit",
            csm_shared::service::PROTOCOL_VERSION,
            server.describe()
        )));
    };
    for (field, v) in [
        ("build.version", &build.version),
        ("build.commit", &build.commit),
        ("build.numerics", &build.numerics),
    ] {
        if v.is_empty() || v.len() > 64 {
            return Err(Invalid::new(field, format!("{field} must be 1 to 64 bytes")).into());
        }
    }
    match server.incompatibility(build) {
        Some(why) => Err(LeaseRefusal::Incompatible(why)),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn build(numerics: &str) -> BuildInfo {
        BuildInfo {
            version: "0.1.0".into(),
            commit: "c".repeat(40),
            dirty: false,
            numerics: numerics.into(),
            protocol: csm_shared::service::PROTOCOL_VERSION,
        }
    }

    fn lease(worker: &str, outcome: Option<&str>, configs: u64) -> LeaseRecord {
        LeaseRecord {
            worker: worker.into(),
            host: Some("h1".into()),
            build: Some(build("aa")),
            outcome: outcome.map(str::to_string),
            configs,
            solve_seconds: configs as f64 * 0.5,
            stale_posts: 0,
        }
    }

    #[test]
    fn loops_of_one_worker_count_together() {
        assert_eq!(worker_of("node1:42/3"), "node1:42");
        assert_eq!(worker_of("slurm-7_2@node1/0"), "slurm-7_2@node1");
        assert_eq!(worker_of("plain"), "plain");
        assert_eq!(worker_of("a/b"), "a/b");
        assert_eq!(worker_of("/1"), "/1");
        let leases = [
            lease("w:1/0", Some("merged"), 2),
            lease("w:1/1", Some("merged"), 3),
            lease("w:1/0", Some("expired"), 0),
            lease("w:1/1", Some("released"), 0),
            lease("v:2/0", Some("failed"), 0),
            lease("v:2/0", None, 0),
        ];
        let c = contributions(&leases);
        assert_eq!(c.len(), 2);
        let (v, w) = (&c[0], &c[1]);
        assert_eq!(
            (v.worker.as_str(), v.batches, v.retries, v.failed),
            ("v:2", 0, 1, 1)
        );
        assert_eq!(
            (
                w.worker.as_str(),
                w.batches,
                w.configurations,
                w.retries,
                w.expired,
                w.released
            ),
            ("w:1", 2, 5, 2, 1, 1)
        );
        assert_eq!(w.solve_seconds, 2.5);
        let fleet = Fleet {
            hosts: vec![],
            workers: c,
        };
        assert_eq!(fleet.merged_builds(), vec![build("aa")]);
    }

    #[test]
    fn a_lease_request_of_another_build_is_refused_naming_both() {
        let server = build("aa");
        assert_eq!(
            check_lease_request("w", None, Some(&server), &server),
            Ok(())
        );
        let incompatible = |r| match r {
            Err(LeaseRefusal::Incompatible(why)) => why,
            other => panic!("{other:?}"),
        };
        let why = incompatible(check_lease_request(
            "w",
            Some("h"),
            Some(&build("bb")),
            &server,
        ));
        assert!(
            why.contains("numerics bb") && why.contains("numerics aa"),
            "{why}"
        );
        let old = incompatible(check_lease_request("w", None, None, &server));
        assert!(
            old.contains("sent no build") && old.contains("numerics aa"),
            "{old}"
        );
        assert!(matches!(
            check_lease_request("", None, Some(&server), &server),
            Err(LeaseRefusal::Invalid(_))
        ));
        let long = BuildInfo {
            commit: "x".repeat(65),
            ..server.clone()
        };
        match check_lease_request("w", None, Some(&long), &server) {
            Err(LeaseRefusal::Invalid(i)) => assert_eq!(i.field, "build.commit"),
            other => panic!("{other:?}"),
        }
    }
}
