//! The generated OpenAPI document explains itself: every operation has a summary and a
//! description, every schema, property and parameter a description; the request limits are
//! the server's constants; and an independent validator (openapi-spec-validator, Python)
//! accepts it.

use std::process::Command;

use serde_json::Value;

fn doc() -> Value {
    csm_server::http::openapi::value()
}

fn visit_schemas<'a>(v: &'a Value, at: String, out: &mut Vec<(String, &'a Value)>) {
    let Some(map) = v.as_object() else { return };
    if let Some(props) = map.get("properties").and_then(Value::as_object) {
        for (k, p) in props {
            out.push((format!("{at}.{k}"), p));
            visit_schemas(p, format!("{at}.{k}"), out);
        }
    }
    if let Some(items) = map.get("items") {
        visit_schemas(items, format!("{at}[]"), out);
    }
}

#[test]
fn every_operation_schema_property_and_parameter_is_described() {
    let doc = doc();
    let mut missing = Vec::new();
    let schemas = doc["components"]["schemas"].as_object().unwrap();
    assert!(schemas.len() >= 30, "{} schemas", schemas.len());
    let mut properties = Vec::new();
    for (name, s) in schemas {
        if s["description"].as_str().is_none_or(str::is_empty) {
            missing.push(name.clone());
        }
        visit_schemas(s, name.clone(), &mut properties);
    }
    for (at, p) in &properties {
        if p["description"].as_str().is_none_or(str::is_empty) {
            missing.push(at.clone());
        }
    }
    let mut operations = 0;
    for (path, item) in doc["paths"].as_object().unwrap() {
        for (method, op) in item.as_object().unwrap() {
            operations += 1;
            for key in ["summary", "description", "operationId"] {
                if op[key].as_str().is_none_or(str::is_empty) {
                    missing.push(format!("{method} {path}: {key}"));
                }
            }
            for p in op["parameters"].as_array().into_iter().flatten() {
                if p["description"].as_str().is_none_or(str::is_empty) {
                    missing.push(format!("{method} {path}: parameter {}", p["name"]));
                }
            }
            for (code, r) in op["responses"].as_object().unwrap() {
                if r["description"].as_str().is_none_or(str::is_empty) {
                    missing.push(format!("{method} {path}: response {code}"));
                }
            }
        }
    }
    assert!(operations >= 16, "{operations} operations");
    assert!(properties.len() >= 140, "{} properties", properties.len());
    assert!(missing.is_empty(), "without a description: {missing:#?}");
}

#[test]
fn the_request_limits_are_the_servers_constants() {
    use csm_server::job::limits::*;
    let doc = doc();
    let s = &doc["components"]["schemas"];
    assert_eq!(s["LevelSpec"]["properties"]["n"]["minimum"], MIN_N);
    assert_eq!(s["LevelSpec"]["properties"]["n"]["maximum"], MAX_N);
    assert_eq!(s["LevelSpec"]["properties"]["order"]["maximum"], MAX_ORDER);
    assert_eq!(
        s["LevelSpec"]["properties"]["configs"]["maximum"],
        MAX_CONFIGS
    );
    assert_eq!(
        s["JobRequest"]["properties"]["target"]["minimum"],
        TARGET_RANGE.0
    );
    assert_eq!(
        s["JobRequest"]["properties"]["target"]["maximum"],
        TARGET_RANGE.1
    );
    assert_eq!(
        s["JobRequest"]["properties"]["plan"]["maxItems"],
        MAX_LEVELS
    );
    assert_eq!(
        s["JobRequest"]["properties"]["phi"]["maximum"],
        csm_configs::PHI_MAX
    );
    assert_eq!(s["JobRequest"]["properties"]["seed"]["maximum"], u64::MAX);
    assert_eq!(
        s["JobRequest"]["properties"]["max_cpu_seconds"]["minimum"],
        MAX_CPU_SECONDS_RANGE.0
    );
    assert_eq!(
        s["JobRequest"]["properties"]["max_cpu_seconds"]["maximum"],
        MAX_CPU_SECONDS_RANGE.1
    );
    assert_eq!(
        s["JobRequest"]["properties"]["batch_size"]["maximum"],
        MAX_BATCH_SIZE
    );
    // Request types refuse unknown fields, and say so.
    for name in [
        "JobRequest",
        "LevelSpec",
        "LeaseRequest",
        "HeartbeatBody",
        "ResultPost",
        "FailPost",
        "TokenBody",
        "ConfigObservables",
        "Partial",
        "Welford",
    ] {
        assert_eq!(s[name]["additionalProperties"], false, "{name}");
    }
    // Fields the server refuses `null` for are not nullable in the document.
    for (name, field) in [
        ("JobRequest", "target"),
        ("JobRequest", "plan"),
        ("JobRequest", "seed"),
        ("LevelSpec", "reference_order"),
        ("HeartbeatBody", "phase"),
    ] {
        let p = &s[name]["properties"][field];
        assert!(!p.to_string().contains("\"null\""), "{name}.{field}: {p}");
    }
    // The final statuses are named.
    assert!(
        s["JobStatus"]["description"]
            .as_str()
            .unwrap()
            .contains("final")
    );
    assert_eq!(doc["info"]["version"], csm_shared::CODE_VERSION);
}

/// `openapi-spec-validator` (PyPI) is installed by `.ci/run`, which sets
/// `CSM_REQUIRE_TOOLS=1` so that a missing validator fails the test there; elsewhere it is
/// skipped with a note.
#[test]
fn openapi_spec_validator_accepts_the_document() {
    let have = Command::new("python3")
        .args(["-c", "import openapi_spec_validator"])
        .status()
        .is_ok_and(|s| s.success());
    if !have {
        assert!(
            std::env::var("CSM_REQUIRE_TOOLS").is_err(),
            "openapi-spec-validator is required (pip install openapi-spec-validator)"
        );
        eprintln!(
            "skipped: openapi-spec-validator not installed (pip install openapi-spec-validator)"
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("openapi.json");
    std::fs::write(&path, csm_server::http::openapi::document()).unwrap();
    let out = Command::new("python3")
        .args(["-m", "openapi_spec_validator"])
        .arg(&path)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success() && text.contains("OK"), "{text}");
}

/// Every error code the server can answer is in the document (the `ErrorCode` schema, which
/// `ApiError.code` refers to) and in the table of docs/api.md, and neither names another.
#[test]
fn every_error_code_is_documented() {
    use csm_shared::service::ErrorCode;
    let doc = doc();
    let schema = &doc["components"]["schemas"]["ErrorCode"];
    let mut in_document: Vec<String> = Vec::new();
    let mut stack = vec![schema];
    while let Some(v) = stack.pop() {
        if let Some(values) = v.get("enum").and_then(Value::as_array) {
            in_document.extend(values.iter().filter_map(|x| x.as_str().map(str::to_string)));
        }
        for key in ["oneOf", "anyOf"] {
            if let Some(alts) = v.get(key).and_then(Value::as_array) {
                stack.extend(alts);
            }
        }
    }
    let api_md = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/api.md"),
    )
    .unwrap();
    let errors = api_md
        .split("## 5. Errors")
        .nth(1)
        .and_then(|s| s.split("\n## ").next())
        .expect("docs/api.md has its section 5, Errors");
    let in_table: Vec<String> = errors
        .lines()
        .filter_map(|l| l.strip_prefix("| `"))
        .filter_map(|l| l.split('`').next())
        .filter(|c| c.chars().all(|ch| ch.is_ascii_lowercase() || ch == '_'))
        .map(str::to_string)
        .collect();
    let mut codes: Vec<String> = ErrorCode::ALL
        .iter()
        .map(|c| c.as_str().to_string())
        .collect();
    codes.sort();
    in_document.sort();
    let mut table = in_table.clone();
    table.sort();
    assert_eq!(in_document, codes, "the document's ErrorCode schema");
    assert_eq!(table, codes, "the table of docs/api.md §5");
    let body = &doc["components"]["schemas"]["ApiError"]["properties"]["code"];
    assert!(
        body.to_string().contains("ErrorCode"),
        "ApiError.code refers to ErrorCode: {body}"
    );
}
