//! `csm-lab fuzz`: a schema-driven fuzzer of the HTTP API, the in-Rust counterpart of
//! `scripts/fuzz.sh` (schemathesis). It reads the OpenAPI document from the live server
//! (`/v1/openapi.json`), and for `--requests` requests picks an operation in turn and builds a
//! request from its schemas: valid values (boundaries included) or a mutation of them (a
//! required field dropped, an unknown field added, a wrong type, a value out of range,
//! malformed or oversized JSON, a bad path id, a missing or wrong token). Every answer must be
//! below 500, have a status the document lists for the operation, carry an `ApiError` body when
//! it is an error, match the documented schema when it succeeded, be a 4xx when the request
//! was invalid and a 401 when the token was wrong. At the end every stored job is read back
//! and must be a valid, normalized spec. Without `--server` it starts its own server (with
//! tokens) on a temporary store. Findings are listed and make the command fail.

use std::collections::BTreeMap;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use csm_client::{Client, ClientError};
use csm_shared::service::{
    ConfigObservables, JobList, JobRequest, JobSpec, Lease, LevelSpec, Partial, ResultPost,
};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::Serialize;
use serde_json::{Map, Value, json};

#[derive(Args, Debug)]
pub struct FuzzArgs {
    /// Server to fuzz (default: start one on a temporary store).
    #[arg(long)]
    server: Option<String>,
    /// Client token of that server (or CSM_CLIENT_TOKEN).
    #[arg(long)]
    client_token: Option<String>,
    /// Worker token of that server (or CSM_WORKER_TOKEN).
    #[arg(long)]
    worker_token: Option<String>,
    /// Requests to send.
    #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u32).range(1..=10_000_000))]
    requests: u32,
    /// Seed of the generator (a run is reproducible against a fresh store).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize, Debug, Default)]
pub struct FuzzReport {
    pub requests: u64,
    pub valid_requests: u64,
    pub invalid_requests: u64,
    pub seconds: f64,
    /// Requests per operation id.
    pub operations: BTreeMap<String, u64>,
    /// Answers by status.
    pub statuses: BTreeMap<u16, u64>,
    pub jobs_stored: u64,
    pub results_merged: u64,
    pub findings: Vec<String>,
}

/// One operation of the document.
struct Op {
    id: String,
    method: String,
    path: String,
    params: Vec<Value>,
    body: Option<Value>,
    responses: Map<String, Value>,
    /// `clientToken`, `workerToken`, or none.
    security: Option<String>,
}

fn operations(doc: &Value) -> Vec<Op> {
    let mut ops = Vec::new();
    for (path, item) in doc["paths"].as_object().into_iter().flatten() {
        for (method, op) in item.as_object().into_iter().flatten() {
            let security = op["security"]
                .as_array()
                .and_then(|s| s.first())
                .and_then(|s| s.as_object())
                .and_then(|s| s.keys().next().cloned());
            ops.push(Op {
                id: op["operationId"].as_str().unwrap_or(path).to_string(),
                method: method.to_uppercase(),
                path: path.clone(),
                params: op["parameters"].as_array().cloned().unwrap_or_default(),
                body: op["requestBody"]["content"]["application/json"]["schema"]
                    .as_object()
                    .map(|_| op["requestBody"]["content"]["application/json"]["schema"].clone()),
                responses: op["responses"].as_object().cloned().unwrap_or_default(),
                security,
            });
        }
    }
    ops
}

/// Generates values from (a subset of) JSON Schema, as the document uses it.
struct Gen<'a> {
    doc: &'a Value,
    rng: StdRng,
}

impl Gen<'_> {
    fn resolve<'s>(&'s self, schema: &'s Value) -> &'s Value {
        match schema["$ref"]
            .as_str()
            .and_then(|r| r.strip_prefix("#/components/schemas/"))
        {
            Some(name) => &self.doc["components"]["schemas"][name],
            None => schema,
        }
    }

    fn string(&mut self, min: usize, max: usize) -> String {
        let len = if self.rng.random_bool(0.5) {
            self.rng.random_range(min..=min.max(max.min(12)))
        } else {
            self.rng.random_range(min..=max.min(300))
        };
        const ODD: [char; 8] = ['\'', '"', '\\', '%', '\u{0}', 'é', '😀', ';'];
        (0..len)
            .map(|_| {
                if self.rng.random_bool(0.1) {
                    ODD[self.rng.random_range(0..ODD.len())]
                } else {
                    self.rng.random_range('a'..='z')
                }
            })
            .collect()
    }

    fn integer(&mut self, s: &Value) -> Value {
        let min = s["minimum"].as_i64().unwrap_or(-1000);
        let max_u = s["maximum"].as_u64();
        let max = s["maximum"]
            .as_i64()
            .unwrap_or(if max_u.is_some() { i64::MAX } else { 1000 });
        match self.rng.random_range(0..6) {
            0 => json!(min),
            1 => max_u.map_or(json!(max), |m| json!(m)),
            // Small values are the ones the cross-field checks accept.
            2 | 3 => json!(min.saturating_add(self.rng.random_range(0..8)).min(max)),
            _ => json!(self.rng.random_range(min..=max)),
        }
    }

    fn number(&mut self, s: &Value) -> Value {
        let exclusive = s["exclusiveMinimum"].as_f64();
        let min = s["minimum"].as_f64().or(exclusive).unwrap_or(-1e6);
        let max = s["maximum"].as_f64().unwrap_or(1e6);
        let v = match self.rng.random_range(0..5) {
            0 if exclusive.is_none() => min,
            1 => max,
            _ => self.rng.random_range(min..=max),
        };
        let v = if exclusive == Some(v) {
            (v + max) / 2.0
        } else {
            v
        };
        json!(v)
    }

    /// A value valid against `schema`.
    fn valid(&mut self, schema: &Value, depth: usize) -> Value {
        let s = self.resolve(schema).clone();
        if let Some(c) = s.get("const") {
            return c.clone();
        }
        if let Some(e) = s["enum"].as_array() {
            return e[self.rng.random_range(0..e.len())].clone();
        }
        if let Some(alts) = s["oneOf"].as_array() {
            let pick = alts[self.rng.random_range(0..alts.len())].clone();
            return self.valid(&pick, depth);
        }
        match s["type"].as_str().unwrap_or("object") {
            "integer" => self.integer(&s),
            "number" => self.number(&s),
            "boolean" => json!(self.rng.random_bool(0.5)),
            "null" => Value::Null,
            "string" => {
                let min = s["minLength"].as_u64().unwrap_or(0) as usize;
                let max = s["maxLength"].as_u64().unwrap_or(40) as usize;
                json!(self.string(min, max))
            }
            "array" => {
                let min = s["minItems"].as_u64().unwrap_or(0) as usize;
                let max = (s["maxItems"].as_u64().unwrap_or(4) as usize).min(if depth > 2 {
                    min.max(1)
                } else {
                    6
                });
                let n = if self.rng.random_bool(0.6) {
                    min.max(1).min(max)
                } else {
                    self.rng.random_range(min..=max.max(min))
                };
                Value::Array((0..n).map(|_| self.valid(&s["items"], depth + 1)).collect())
            }
            _ => {
                let required: Vec<&str> = s["required"]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .filter_map(|v| v.as_str())
                    .collect();
                let mut out = Map::new();
                for (k, sub) in s["properties"].as_object().into_iter().flatten() {
                    if required.contains(&k.as_str()) || self.rng.random_bool(0.5) {
                        out.insert(k.clone(), self.valid(sub, depth + 1));
                    }
                }
                Value::Object(out)
            }
        }
    }

    /// A value of the wrong type for `schema`.
    fn wrong_type(&mut self, schema: &Value) -> Value {
        let s = self.resolve(schema);
        let t = s["type"]
            .as_str()
            .unwrap_or(if s.get("oneOf").is_some() {
                "number"
            } else {
                "object"
            })
            .to_string();
        let choices: Vec<Value> = [
            json!("text"),
            json!(1.5),
            json!(true),
            json!([1, 2]),
            json!({ "a": 1 }),
            json!(-7),
        ]
        .into_iter()
        .filter(|v| match t.as_str() {
            "integer" => !v.is_i64(),
            "number" => !v.is_number(),
            "string" => !v.is_string(),
            "boolean" => !v.is_boolean(),
            "array" => !v.is_array(),
            _ => !v.is_object(),
        })
        .collect();
        choices[self.rng.random_range(0..choices.len())].clone()
    }

    /// A number just outside `schema`'s range, if it has one.
    fn out_of_range(&mut self, schema: &Value) -> Option<Value> {
        let s = self.resolve(schema);
        let mut options = Vec::new();
        if let Some(m) = s["minimum"].as_f64() {
            options.push(if s["type"] == "integer" {
                json!(m as i64 - 1)
            } else {
                json!(m - 1e-9 - m.abs() * 1e-9)
            });
        }
        if let Some(m) = s["exclusiveMinimum"].as_f64() {
            options.push(json!(m));
        }
        if let Some(m) = s["maximum"].as_f64() {
            options.push(
                if s["maximum"].is_u64() && s["maximum"].as_u64() == Some(u64::MAX) {
                    Value::from(u64::MAX)
                } else if s["type"] == "integer" {
                    json!(m as i64 + 1)
                } else {
                    json!(m * (1.0 + 1e-9) + 1e-9)
                },
            );
        }
        if let Some(m) = s["maxLength"].as_u64() {
            options.push(json!("x".repeat(m as usize + 1)));
        }
        if let Some(m) = s["minLength"].as_u64().filter(|m| *m > 0) {
            options.push(json!("x".repeat(m as usize - 1)));
        }
        // u64::MAX is in range for an integer with that maximum: not a mutation.
        options.retain(|v| v.as_u64() != Some(u64::MAX));
        (!options.is_empty()).then(|| options[self.rng.random_range(0..options.len())].clone())
    }
}

/// Rewrites OpenAPI 3.1's nullable form `"type": [T, "null"]` as `oneOf: [{type: T, ...},
/// {type: null}]`, the one form of alternatives the generator and checker read.
fn nullable_as_one_of(v: &mut Value) {
    match v {
        Value::Object(map) => {
            if let Some(Value::Array(types)) = map.get("type").cloned() {
                let mut single = map.clone();
                single.remove("description");
                let mut alts: Vec<Value> = Vec::new();
                for t in types {
                    if t == "null" {
                        alts.push(json!({ "type": "null" }));
                    } else {
                        single.insert("type".into(), t);
                        alts.push(Value::Object(single.clone()));
                    }
                }
                map.retain(|k, _| k == "description");
                map.insert("oneOf".into(), Value::Array(alts));
            }
            map.values_mut().for_each(nullable_as_one_of);
        }
        Value::Array(items) => items.iter_mut().for_each(nullable_as_one_of),
        _ => {}
    }
}

/// Whether `value` matches `schema` (types, required and closed properties, items, enums);
/// the first mismatch found.
fn check(doc: &Value, schema: &Value, value: &Value, at: &str) -> Result<(), String> {
    let s = match schema["$ref"]
        .as_str()
        .and_then(|r| r.strip_prefix("#/components/schemas/"))
    {
        Some(name) => &doc["components"]["schemas"][name],
        None => schema,
    };
    if let Some(c) = s.get("const") {
        return if c == value {
            Ok(())
        } else {
            Err(format!("{at}: {value} is not {c}"))
        };
    }
    if let Some(alts) = s["oneOf"].as_array() {
        return if alts.iter().any(|a| check(doc, a, value, at).is_ok()) {
            Ok(())
        } else {
            Err(format!("{at}: {value} matches no alternative"))
        };
    }
    if let Some(e) = s["enum"].as_array()
        && !e.contains(value)
    {
        return Err(format!("{at}: {value} is not one of {e:?}"));
    }
    let ok = match s["type"].as_str() {
        None => true,
        Some("integer") => value.is_i64() || value.is_u64(),
        Some("number") => value.is_number(),
        Some("string") => value.is_string(),
        Some("boolean") => value.is_boolean(),
        Some("null") => value.is_null(),
        Some("array") => {
            for (i, v) in value.as_array().into_iter().flatten().enumerate() {
                check(doc, &s["items"], v, &format!("{at}[{i}]"))?;
            }
            value.is_array()
        }
        Some(_) => {
            let Some(obj) = value.as_object() else {
                return Err(format!("{at}: {value} is not an object"));
            };
            for r in s["required"]
                .as_array()
                .into_iter()
                .flatten()
                .filter_map(|r| r.as_str())
            {
                if !obj.contains_key(r) {
                    return Err(format!("{at}: required {r} missing"));
                }
            }
            for (k, v) in obj {
                match s["properties"].get(k) {
                    Some(sub) => check(doc, sub, v, &format!("{at}.{k}"))?,
                    None if s["additionalProperties"] == false => {
                        return Err(format!("{at}: undocumented property {k}"));
                    }
                    None => {}
                }
            }
            true
        }
    };
    if ok {
        Ok(())
    } else {
        Err(format!("{at}: {value} is not of type {}", s["type"]))
    }
}

struct Fuzzer<'a> {
    doc: &'a Value,
    schema: Gen<'a>,
    clients: [Client; 4], // client token, worker token, none, wrong
    jobs: Vec<i64>,
    leases: Vec<Lease>,
    report: FuzzReport,
}

impl Fuzzer<'_> {
    fn finding(&mut self, what: String) {
        if self.report.findings.len() < 200 {
            self.report.findings.push(what);
        }
    }

    fn one(&mut self, op: &Op) {
        let rng = &mut self.schema.rng;
        let valid = rng.random_bool(0.6);
        let mut invalid_reason: Option<String> = None;
        // Kept apart from `invalid_reason`, which names only the first defect of a request: an
        // oversized body changes how the server may answer (see the transport error below).
        let mut oversized = false;
        // Auth: the operation's own token, now and then none or a wrong one.
        let own = match op.security.as_deref() {
            Some("clientToken") => 0,
            Some("workerToken") => 1,
            _ => 2,
        };
        let who = if op.security.is_some() && !valid && rng.random_bool(0.15) {
            if rng.random_bool(0.5) { 2 } else { 3 }
        } else {
            own
        };
        let bad_token = who != own;
        // The path.
        let mut path = op.path.clone();
        if path.contains("{id}") {
            let known: Vec<i64> = if path.starts_with("/v1/batches") {
                self.leases.iter().map(|l| l.batch_id).collect()
            } else {
                self.jobs.clone()
            };
            let id = if !valid && rng.random_bool(0.3) {
                invalid_reason = Some("a malformed id".into());
                [
                    "abc",
                    "0",
                    "-1",
                    "99999999999999999999",
                    "1.5",
                    "%20",
                    "1%27%20OR%201=1",
                ][rng.random_range(0..7)]
                .to_string()
            } else if !known.is_empty() && rng.random_bool(0.8) {
                known[rng.random_range(0..known.len())].to_string()
            } else {
                rng.random_range(1..=5000).to_string()
            };
            path = path.replace("{id}", &id);
        }
        // The query.
        let mut query = Vec::new();
        for p in op.params.iter().filter(|p| p["in"] == "query") {
            let name = p["name"].as_str().unwrap_or("");
            if p["required"] == true || self.schema.rng.random_bool(0.6) {
                let v = self.schema.valid(&p["schema"], 0);
                let text = match v {
                    Value::String(s) => s,
                    other => other.to_string(),
                };
                query.push(format!("{name}={}", encode(&text)));
            }
        }
        if !valid
            && !op.params.iter().all(|p| p["in"] != "query")
            && self.schema.rng.random_bool(0.3)
        {
            match self.schema.rng.random_range(0..2) {
                0 => query.push("colour=red".into()),
                _ => query.push(format!(
                    "{}=not-a-number",
                    op.params
                        .iter()
                        .find(|p| p["in"] == "query" && p["schema"]["type"] != "string")
                        .and_then(|p| p["name"].as_str())
                        .unwrap_or("limit")
                )),
            }
            invalid_reason.get_or_insert("an unknown or mistyped query parameter".into());
        }
        if !query.is_empty() {
            path = format!("{path}?{}", query.join("&"));
        }
        // The body.
        let body = op.body.as_ref().map(|schema| {
            if valid
                && op.id == "postResult"
                && !self.leases.is_empty()
                && self.schema.rng.random_bool(0.5)
            {
                // A consistent result for a real lease (the server merges it).
                let l = self.leases[self.schema.rng.random_range(0..self.leases.len())].clone();
                return serde_json::to_string(&consistent_post(&l, &mut self.schema.rng))
                    .expect("serializes");
            }
            if valid
                && matches!(op.id.as_str(), "heartbeat" | "releaseBatch" | "failBatch")
                && !self.leases.is_empty()
                && self.schema.rng.random_bool(0.5)
            {
                let l = &self.leases[self.schema.rng.random_range(0..self.leases.len())];
                let mut v = self.schema.valid(schema, 0);
                v["token"] = json!(l.token);
                path = format!(
                    "/v1/batches/{}/{}",
                    l.batch_id,
                    op.path.rsplit('/').next().unwrap_or("")
                );
                return v.to_string();
            }
            let mut v = self.schema.valid(schema, 0);
            if valid {
                return v.to_string();
            }
            let resolved = self.schema.resolve(schema).clone();
            let props: Vec<String> = resolved["properties"]
                .as_object()
                .map(|m| m.keys().cloned().collect())
                .unwrap_or_default();
            let required: Vec<String> = resolved["required"]
                .as_array()
                .into_iter()
                .flatten()
                .filter_map(|v| v.as_str().map(str::to_string))
                .collect();
            match self.schema.rng.random_range(0..8) {
                0 if !required.is_empty() => {
                    let r = &required[self.schema.rng.random_range(0..required.len())];
                    v.as_object_mut().map(|o| o.remove(r));
                    invalid_reason.get_or_insert(format!("required {r} missing"));
                }
                1 => {
                    v["zz_unknown"] = json!(1);
                    invalid_reason.get_or_insert("an unknown field".into());
                }
                2 | 3 if !props.is_empty() => {
                    let k = props[self.schema.rng.random_range(0..props.len())].clone();
                    let sub = resolved["properties"][&k].clone();
                    let out = self.schema.out_of_range(&sub);
                    // A field may also be one of the document's nullable ones: null is then valid.
                    let w = match out {
                        Some(o) if self.schema.rng.random_bool(0.6) => o,
                        _ => self.schema.wrong_type(&sub),
                    };
                    v[&k] = w;
                    invalid_reason.get_or_insert(format!("{k} mistyped or out of range"));
                }
                4 => {
                    invalid_reason.get_or_insert("malformed JSON".into());
                    let text = v.to_string();
                    let mut cut = text.len() / 2;
                    while !text.is_char_boundary(cut) {
                        cut -= 1;
                    }
                    return text[..cut].to_string();
                }
                5 => {
                    invalid_reason.get_or_insert("a non-object body".into());
                    return ["[]", "null", "42", "\"x\"", ""][self.schema.rng.random_range(0..5)]
                        .to_string();
                }
                6 if self.schema.rng.random_bool(0.1) => {
                    invalid_reason.get_or_insert("an oversized body".into());
                    oversized = true;
                    return format!("{{\"pad\":\"{}\"}}", "x".repeat(crate_body_limit() + 10));
                }
                _ => {
                    // Numbers outside f64, a duplicated field.
                    let text = v.to_string();
                    invalid_reason
                        .get_or_insert("an unrepresentable number or duplicate field".into());
                    let present: Vec<String> = v
                        .as_object()
                        .map(|o| o.keys().cloned().collect())
                        .unwrap_or_default();
                    return match (present.first(), self.schema.rng.random_bool(0.5)) {
                        (Some(k), true) => {
                            format!("{{\"{k}\":1e999,{}", text.trim_start_matches('{'))
                        }
                        (Some(k), false) => format!("{{\"{k}\":1,{}", text.trim_start_matches('{')),
                        _ => text + " trailing",
                    };
                }
            }
            v.to_string()
        });
        if !valid && invalid_reason.is_none() && !bad_token {
            // The mutation drawn did not apply (no required field, no query): a valid request.
        }
        let expect_4xx = invalid_reason.is_some() || bad_token;
        if expect_4xx {
            self.report.invalid_requests += 1;
        } else {
            self.report.valid_requests += 1;
        }
        *self.report.operations.entry(op.id.clone()).or_default() += 1;
        self.report.requests += 1;
        let client = &self.clients[who];
        let answer = client.raw(
            &op.method,
            &path,
            if op.method == "POST" {
                Some(body.clone().unwrap_or_default())
            } else {
                None
            },
        );
        let (status, text, error_body) = match answer {
            Ok((s, t)) => (s, t, None),
            Err(ClientError::Api { status, body }) => (status, String::new(), Some(Ok(body))),
            Err(ClientError::Decode {
                status, message, ..
            }) => (status, message.clone(), Some(Err(message))),
            // The server answers 413 from Content-Length alone and closes the connection
            // while an oversized body is still being sent: the sender may see a broken pipe.
            Err(ClientError::Transport { .. }) if oversized => {
                *self.report.statuses.entry(413).or_default() += 1;
                return;
            }
            Err(e @ ClientError::Transport { .. }) => {
                self.finding(format!("{} {path}: no answer ({e})", op.method));
                return;
            }
        };
        *self.report.statuses.entry(status).or_default() += 1;
        let label = format!(
            "{} {} ({})",
            op.method,
            path.chars().take(120).collect::<String>(),
            invalid_reason
                .as_deref()
                .unwrap_or(if bad_token { "bad token" } else { "valid" })
        );
        if status >= 500 {
            self.finding(format!("{label}: {status} {text}"));
        }
        if !op.responses.contains_key(&status.to_string()) {
            self.finding(format!(
                "{label}: status {status} is not documented for {}",
                op.id
            ));
        }
        if bad_token && status != 401 {
            self.finding(format!("{label}: a wrong or missing token got {status}"));
        }
        if let Some(Err(m)) = &error_body {
            self.finding(format!("{label}: the error body is not an ApiError: {m}"));
        }
        if (200..300).contains(&status) {
            if expect_4xx {
                self.finding(format!(
                    "{label}: an invalid request was accepted ({status})"
                ));
            }
            let schema =
                &op.responses[&status.to_string()]["content"]["application/json"]["schema"];
            if schema.is_object() {
                match serde_json::from_str::<Value>(&text) {
                    Ok(v) => {
                        if let Err(e) = check(self.doc, schema, &v, "$") {
                            self.finding(format!(
                                "{label}: the answer does not match its schema: {e}"
                            ));
                        }
                        match op.id.as_str() {
                            "submitJob" => self.jobs.extend(v["id"].as_i64()),
                            "leaseBatch" => {
                                self.leases.extend(serde_json::from_value::<Lease>(v).ok())
                            }
                            "postResult" if v["accepted"] == true => {
                                self.report.results_merged += 1
                            }
                            _ => {}
                        }
                    }
                    Err(e) => self.finding(format!("{label}: the answer is not JSON: {e}")),
                }
            }
        }
    }
}

fn crate_body_limit() -> usize {
    csm_server::job::limits::BODY_LIMIT
}

fn encode(s: &str) -> String {
    s.bytes()
        .map(|b| {
            if b.is_ascii_alphanumeric() || b"-._~,".contains(&b) {
                (b as char).to_string()
            } else {
                format!("%{b:02X}")
            }
        })
        .collect()
}

/// A result post the server must accept for a current lease (random but consistent values).
fn consistent_post(l: &Lease, rng: &mut StdRng) -> ResultPost {
    let configs: Vec<ConfigObservables> = (0..l.count as u64)
        .map(|i| {
            let eta = l.level.has_stresslets().then(|| rng.random_range(1.0..3.0));
            ConfigObservables {
                index: l.first_index + i,
                hq: None,
                dt: rng.random_range(0.1..1.0),
                dr: rng.random_range(0.1..1.0),
                k: rng.random_range(0.1..1.0),
                eta,
                nu: eta.map(|_| 1.0),
                residual: 1e-14,
                condition_estimate: 10.0,
                seconds: 0.01,
            }
        })
        .collect();
    ResultPost {
        token: l.token.clone(),
        host: "fuzz".into(),
        partial: Partial::of(&configs),
        configs,
    }
}

/// Every stored job must be a spec that normalizes to itself.
fn check_stored(client: &Client, report: &mut FuzzReport) -> Result<()> {
    let mut from: Option<i64> = None;
    loop {
        let q = match from {
            Some(f) => format!("?limit=100&from={f}"),
            None => "?limit=100".to_string(),
        };
        let list: JobList = client.jobs(&q).context("listing the stored jobs")?;
        for j in &list.results {
            report.jobs_stored += 1;
            let s = &j.spec;
            let request = JobRequest {
                hq_qmax: None,
                gamma: s.gamma,
                y: s.y,
                phi: s.phi,
                target: s.target,
                max_configs: s.max_configs,
                max_cpu_seconds: s.max_cpu_seconds,
                targets: (!s.targets.is_empty()).then(|| s.targets.clone()),
                quantities: (!s.targets.is_empty()).then(|| s.targets.keys().cloned().collect()),
                plan: if s.is_target_job() {
                    None
                } else {
                    Some(s.plan.clone())
                },
                seed: Some(s.seed),
                batch_size: Some(s.batch_size),
            };
            // A target job's plan grows in rounds: its levels keep their theory, their counts
            // only grow from the pilot's, and an escalation appends order-difference levels.
            let grown_from = |again: &JobSpec| {
                s.is_target_job()
                    && again.plan.len() <= s.plan.len()
                    && s.plan[again.plan.len()..]
                        .iter()
                        .all(|l| l.reference_order.is_some())
                    && again.plan.iter().zip(&s.plan).all(|(a, b)| {
                        LevelSpec {
                            configs: b.configs,
                            ..*a
                        } == *b
                            && a.configs <= b.configs
                    })
                    && JobSpec {
                        hq_qmax: None,
                        plan: s.plan.clone(),
                        ..again.clone()
                    } == *s
            };
            match csm_server::job::request::normalize(&request) {
                Ok(again) if &again == s || grown_from(&again) => {}
                Ok(again) => report.findings.push(format!(
                    "stored job {} does not normalize to itself: {again:?} vs {s:?}",
                    j.id
                )),
                Err(e) => report
                    .findings
                    .push(format!("stored job {} is invalid: {e}", j.id)),
            }
        }
        match list.next {
            Some(n) => from = Some(n),
            None => return Ok(()),
        }
    }
}

pub fn run(args: FuzzArgs) -> Result<()> {
    let _ = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "off".into()),
        )
        .with_writer(std::io::stderr)
        .try_init();
    let report = fuzz(&args)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "fuzz: {} requests ({} valid, {} invalid) in {:.1} s over {} operations",
            report.requests,
            report.valid_requests,
            report.invalid_requests,
            report.seconds,
            report.operations.len()
        );
        println!("  statuses: {:?}", report.statuses);
        println!(
            "  {} jobs stored (all valid unless listed below), {} results merged",
            report.jobs_stored, report.results_merged
        );
    }
    if !report.findings.is_empty() {
        bail!(
            "the fuzzer found {} problem(s):\n  {}",
            report.findings.len(),
            report.findings.join("\n  ")
        );
    }
    if !args.json {
        println!(
            "  no 5xx, every status documented, every invalid request refused, no invalid job stored"
        );
    }
    Ok(())
}

fn fuzz(args: &FuzzArgs) -> Result<FuzzReport> {
    let env = |flag: &Option<String>, var: &str| {
        flag.clone()
            .or_else(|| std::env::var(var).ok())
            .filter(|s| !s.is_empty())
    };
    let (mut client_token, mut worker_token) = (
        env(&args.client_token, "CSM_CLIENT_TOKEN"),
        env(&args.worker_token, "CSM_WORKER_TOKEN"),
    );
    let mut own = None;
    let url = match &args.server {
        Some(u) => u.clone(),
        None => {
            let dir = tempfile::tempdir()?;
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()?;
            let mut config = csm_server::ServerConfig::new(
                "127.0.0.1:0".parse().expect("literal address"),
                dir.path().join("fuzz.sqlite"),
            );
            client_token = Some(format!("client-{:x}", rand::random::<u64>()));
            worker_token = Some(format!("worker-{:x}", rand::random::<u64>()));
            config.client_token = client_token.clone();
            config.worker_token = worker_token.clone();
            let running = rt
                .block_on(csm_server::start(config))
                .context("starting the server")?;
            let url = format!("http://{}", running.addr);
            own = Some((rt, running, dir));
            url
        }
    };
    let anon = Client::new(&url, None);
    let (_, text) = anon
        .raw("GET", "/v1/openapi.json", None)
        .context("reading the OpenAPI document")?;
    let mut doc: Value = serde_json::from_str(&text).context("parsing the OpenAPI document")?;
    nullable_as_one_of(&mut doc);
    let ops = operations(&doc);
    if ops.is_empty() {
        bail!("the document lists no operations");
    }
    let clients = [
        Client::new(&url, client_token.clone()),
        Client::new(&url, worker_token.clone()),
        Client::new(&url, None),
        Client::new(&url, Some("wrong-token".into())),
    ];
    let mut f = Fuzzer {
        doc: &doc,
        schema: Gen {
            doc: &doc,
            rng: StdRng::seed_from_u64(args.seed),
        },
        clients,
        jobs: Vec::new(),
        leases: Vec::new(),
        report: FuzzReport::default(),
    };
    let start = Instant::now();
    for i in 0..args.requests as usize {
        f.one(&ops[i % ops.len()]);
    }
    f.report.seconds = start.elapsed().as_secs_f64();
    let mut report = f.report;
    check_stored(&Client::new(&url, client_token.clone()), &mut report)?;
    if let Ok((_, page)) = Client::new(&url, client_token).raw("GET", "/metrics", None)
        && let Some(n) =
            crate::loadtest::metric(&page, "csm_http_server_errors_total").filter(|n| *n > 0.0)
    {
        report
            .findings
            .push(format!("the server counted {n} 5xx answers"));
    }
    if let Some((rt, running, _dir)) = own {
        let _ = rt.block_on(running.shutdown());
    }
    Ok(report)
}
