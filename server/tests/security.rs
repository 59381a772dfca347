//! Security and durability properties of the server, checked rather than assumed: every
//! operation of the OpenAPI document refuses the other role's token and no token; SQL is only
//! ever a literal with bound parameters; hostile strings are stored verbatim; the store runs
//! in WAL with synchronous = NORMAL and all its files are owner-only.

use std::os::unix::fs::PermissionsExt;
use std::sync::Arc;

use axum::body::Body;
use axum::http::{Request, StatusCode};
use csm_server::http::router::router;
use csm_server::http::state::AppState;
use csm_server::{ServerConfig, Store};
use serde_json::{Value, json};
use tower::ServiceExt;

async fn call(
    app: &axum::Router,
    method: &str,
    path: &str,
    body: Option<String>,
    token: Option<&str>,
) -> (StatusCode, Value) {
    let mut req = Request::builder()
        .method(method)
        .uri(path)
        .header("content-type", "application/json");
    if let Some(t) = token {
        req = req.header("authorization", format!("Bearer {t}"));
    }
    let resp = app
        .clone()
        .oneshot(
            req.body(body.map(Body::from).unwrap_or_else(Body::empty))
                .unwrap(),
        )
        .await
        .unwrap();
    let status = resp.status();
    let bytes = axum::body::to_bytes(resp.into_body(), 1 << 24)
        .await
        .unwrap();
    (
        status,
        serde_json::from_slice(&bytes).unwrap_or(Value::Null),
    )
}

#[tokio::test]
async fn every_operation_refuses_the_other_role_and_no_token() {
    let dir = tempfile::tempdir().unwrap();
    let mut config = ServerConfig::new(
        "127.0.0.1:0".parse().unwrap(),
        dir.path().join("jobs.sqlite"),
    );
    config.client_token = Some("client-secret".into());
    config.worker_token = Some("worker-secret".into());
    let store = Store::open(&config.db).await.unwrap();
    let app = router(AppState::new(store, Arc::new(config)));
    let doc: Value = serde_json::from_str(&csm_server::http::openapi::document()).unwrap();
    let mut checked = 0;
    for (path, item) in doc["paths"].as_object().unwrap() {
        for (method, op) in item.as_object().unwrap() {
            let scheme = op["security"]
                .as_array()
                .and_then(|s| s.first())
                .and_then(|s| s.as_object())
                .and_then(|s| s.keys().next().cloned());
            let concrete = path.replace("{id}", "1");
            let body = (method == "post").then(|| "{}".to_string());
            let (own, other) = match scheme.as_deref() {
                Some("clientToken") => ("client-secret", "worker-secret"),
                Some("workerToken") => ("worker-secret", "client-secret"),
                None => {
                    // Public: answers without a token.
                    let (s, _) =
                        call(&app, &method.to_uppercase(), &concrete, body.clone(), None).await;
                    assert_ne!(s, StatusCode::UNAUTHORIZED, "{method} {path}");
                    continue;
                }
                Some(s) => panic!("unknown security scheme {s} on {method} {path}"),
            };
            for wrong in [
                None,
                Some(other),
                Some("client-secret-but-longer"),
                Some(""),
            ] {
                let (s, v) =
                    call(&app, &method.to_uppercase(), &concrete, body.clone(), wrong).await;
                assert_eq!(
                    s,
                    StatusCode::UNAUTHORIZED,
                    "{method} {path} with {wrong:?}: {v}"
                );
                assert_eq!(v["code"], "unauthorized");
            }
            let (s, _) = call(
                &app,
                &method.to_uppercase(),
                &concrete,
                body.clone(),
                Some(own),
            )
            .await;
            assert_ne!(
                s,
                StatusCode::UNAUTHORIZED,
                "{method} {path} with its own token"
            );
            checked += 1;
        }
    }
    // Clients: jobs, batches list, cancel, single-particle, metrics; workers: the five batch routes.
    assert!(
        checked >= 11,
        "only {checked} guarded operations in the document"
    );
    // The undocumented routes (the page) hold no client data.
    let (s, _) = call(&app, "GET", "/", None, None).await;
    assert_eq!(s, StatusCode::OK);
}

/// Every `sqlx::query*` call in the server takes a string literal: values only ever travel as
/// bound parameters, never spliced into SQL text.
#[test]
fn sql_is_only_literals_with_bound_parameters() {
    let src = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = vec![];
    let mut dirs = vec![src];
    while let Some(dir) = dirs.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                dirs.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                files.push(path);
            }
        }
    }
    let mut calls = 0;
    for path in files {
        let text = std::fs::read_to_string(&path).unwrap();
        for (i, _) in text.match_indices("sqlx::query") {
            let rest = &text[i..];
            let open = rest.find('(').unwrap();
            let name = &rest[..open];
            assert!(
                ["sqlx::query", "sqlx::query_as", "sqlx::query_scalar"].contains(&name),
                "{}: unexpected {name}",
                path.display()
            );
            let arg = rest[open + 1..].trim_start();
            assert!(
                arg.starts_with('"'),
                "{}: {name} called with a non-literal: {}",
                path.display(),
                &arg[..arg.len().min(60)]
            );
            calls += 1;
        }
        assert!(
            !text.contains("format!(\"SELECT")
                && !text.contains("format!(\"UPDATE")
                && !text.contains("format!(\"INSERT"),
            "{}",
            path.display()
        );
    }
    assert!(
        calls >= 20,
        "found only {calls} queries: is the scan still looking at the store?"
    );
}

#[tokio::test]
async fn hostile_strings_are_stored_verbatim() {
    let dir = tempfile::tempdir().unwrap();
    let config = ServerConfig::new(
        "127.0.0.1:0".parse().unwrap(),
        dir.path().join("jobs.sqlite"),
    );
    let store = Store::open(&config.db).await.unwrap();
    let app = router(AppState::new(store.clone(), Arc::new(config)));
    let evil = "w'); DROP TABLE jobs; -- \u{0} é";
    let job = json!({ "gamma": 0.9, "y": 10, "phi": 0.2, "plan": [{ "n": 8, "order": 2, "configs": 1 }], "batch_size": 1 });
    let (s, _) = call(&app, "POST", "/v1/jobs", Some(job.to_string()), None).await;
    assert_eq!(s, StatusCode::CREATED);
    let (s, lease) = call(
        &app,
        "POST",
        "/v1/batches/lease",
        Some(
            json!({ "worker": evil, "host": evil, "build": csm_provenance::this_build() })
                .to_string(),
        ),
        None,
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    let (s, _) = call(
        &app,
        "POST",
        &format!("/v1/batches/{}/fail", lease["batch_id"]),
        Some(json!({ "token": lease["token"], "error": evil }).to_string()),
        None,
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    let (_, batches) = call(&app, "GET", "/v1/jobs/1/batches", None, None).await;
    assert_eq!(batches[0]["last_error"], evil);
    // A token that is SQL matches nothing.
    let (s, _) = call(
        &app,
        "POST",
        "/v1/batches/1/heartbeat",
        Some(json!({ "token": "' OR '1'='1" }).to_string()),
        None,
    )
    .await;
    assert_eq!(s, StatusCode::CONFLICT);
    let (_, list) = call(&app, "GET", "/v1/jobs", None, None).await;
    assert_eq!(list["total"], 1);
}

#[tokio::test]
async fn the_store_is_wal_normal_and_owner_only() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("jobs.sqlite");
    let store = Store::open(&db).await.unwrap();
    assert_eq!(
        store.settings().await.unwrap(),
        ("wal".to_string(), 1),
        "journal_mode and synchronous (1 = NORMAL)"
    );
    let spec = csm_shared::service::JobSpec {
        hq_qmax: None,
        max_cpu_seconds: None,
        planner: None,
        gamma: 0.9,
        y: 10.0,
        phi: 0.2,
        seed: 1,
        target: None,
        max_configs: None,
        targets: Default::default(),
        plan: vec![csm_shared::service::LevelSpec {
            n: 8,
            order: 2,
            configs: 2,
            two_body: false,
            reference_order: None,
        }],
        batch_size: 1,
        ewald_tolerance: 1e-10,
        answered_by: None,
    };
    store.submit(&spec, 0).await.unwrap();
    // The WAL and shared-memory files exist while the store is open, and are owner-only too.
    for suffix in ["", "-wal", "-shm"] {
        let p = dir.path().join(format!("jobs.sqlite{suffix}"));
        let mode = std::fs::metadata(&p)
            .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
            .permissions()
            .mode()
            & 0o777;
        assert_eq!(mode, 0o600, "{}", p.display());
    }
    store.close().await;
}

/// Bodies past the limit are refused on the worker routes too, and every request type refuses
/// unknown fields, naming them.
#[tokio::test]
async fn body_limit_and_unknown_fields_on_every_request_type() {
    let dir = tempfile::tempdir().unwrap();
    let config = ServerConfig::new(
        "127.0.0.1:0".parse().unwrap(),
        dir.path().join("jobs.sqlite"),
    );
    let store = Store::open(&config.db).await.unwrap();
    let app = router(AppState::new(store, Arc::new(config)));
    let big = format!(
        "{{\"token\":\"{}\"}}",
        "x".repeat(csm_server::job::limits::BODY_LIMIT)
    );
    for path in [
        "/v1/jobs",
        "/v1/batches/lease",
        "/v1/batches/1/heartbeat",
        "/v1/batches/1/result",
        "/v1/batches/1/fail",
        "/v1/batches/1/release",
    ] {
        let (s, v) = call(&app, "POST", path, Some(big.clone()), None).await;
        assert_eq!(s, StatusCode::PAYLOAD_TOO_LARGE, "{path}: {v}");
        assert_eq!(v["code"], "payload_too_large");
    }
    let partial = json!({ "dt": { "count": 0, "mean": 0, "m2": 0 }, "dr": { "count": 0, "mean": 0, "m2": 0 }, "k": { "count": 0, "mean": 0, "m2": 0, "extra": 1 } });
    for (path, body, field) in [
        (
            "/v1/batches/lease",
            json!({ "worker": "w", "extra": 1 }),
            "extra",
        ),
        (
            "/v1/batches/1/heartbeat",
            json!({ "token": "t", "extra": 1 }),
            "extra",
        ),
        (
            "/v1/batches/1/release",
            json!({ "token": "t", "extra": 1 }),
            "extra",
        ),
        (
            "/v1/batches/1/fail",
            json!({ "token": "t", "error": "e", "extra": 1 }),
            "extra",
        ),
        (
            "/v1/batches/1/result",
            json!({ "token": "t", "host": "h", "configs": [], "partial": partial }),
            "partial.k.extra",
        ),
    ] {
        let (s, v) = call(&app, "POST", path, Some(body.to_string()), None).await;
        assert_eq!(
            (s, v["code"].clone(), v["field"].clone()),
            (
                StatusCode::BAD_REQUEST,
                json!("unknown_field"),
                json!(field)
            ),
            "{path}: {v}"
        );
    }
    // A repeated key is named too (it used to be reported without a field).
    let (s, v) = call(
        &app,
        "POST",
        "/v1/jobs",
        Some(r#"{"gamma":0.5,"gamma":0.6,"y":1,"phi":0.1,"target":0.01}"#.into()),
        None,
    )
    .await;
    assert_eq!(
        (s, v["field"].clone()),
        (StatusCode::BAD_REQUEST, json!("gamma")),
        "{v}"
    );
}
