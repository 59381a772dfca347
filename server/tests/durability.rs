//! Durability of the job store: owner-only files and consistent online backups.

use std::os::unix::fs::PermissionsExt;

use csm_server::Store;
use csm_shared::service::{JobSpec, LevelSpec};

fn spec(seed: u64) -> JobSpec {
    JobSpec {
        hq_qmax: None,
        max_cpu_seconds: None,
        planner: None,
        gamma: 0.9,
        y: 10.0,
        phi: 0.2,
        seed,
        target: None,
        max_configs: None,
        targets: Default::default(),
        plan: vec![LevelSpec {
            n: 8,
            order: 2,
            configs: 4,
            two_body: false,
            reference_order: None,
        }],
        batch_size: 2,
        ewald_tolerance: 1e-10,
        answered_by: None,
    }
}

#[tokio::test]
async fn store_is_owner_only_and_backup_is_a_consistent_copy() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("jobs.sqlite");
    let store = Store::open(&db).await.unwrap();
    assert_eq!(
        std::fs::metadata(&db).unwrap().permissions().mode() & 0o777,
        0o600
    );
    let (a, _, created_a) = store.submit(&spec(1), 1_000).await.unwrap();
    let (b, _, created_b) = store.submit(&spec(2), 2_000).await.unwrap();
    assert!(created_a && created_b && a != b);

    // Online: the source store stays open and usable while it is copied.
    let copy = dir.path().join("backup.sqlite");
    store.backup(&copy).await.unwrap();
    assert_eq!(
        std::fs::metadata(&copy).unwrap().permissions().mode() & 0o777,
        0o600
    );
    assert!(
        store.backup(&copy).await.is_err(),
        "an existing destination must not be overwritten"
    );
    let (c, _, _) = store.submit(&spec(3), 3_000).await.unwrap();

    // The copy opens as a store and holds exactly the jobs that existed at backup time;
    // resubmitting one of them is recognized as a duplicate there.
    let restored = Store::open(&copy).await.unwrap();
    assert!(restored.job(a).await.unwrap().is_some());
    assert!(restored.job(b).await.unwrap().is_some());
    assert!(restored.job(c).await.unwrap().is_none());
    let (again, _, created) = restored.submit(&spec(1), 4_000).await.unwrap();
    assert_eq!((again, created), (a, false));
    store.close().await;
    restored.close().await;
}
