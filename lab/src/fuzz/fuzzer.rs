//! The fuzzer itself: one request at a time, built from the operation's schemas (valid, or
//! with one defect), sent, and its answer judged against the document.

use csm_client::{Client, ClientError};
use csm_shared::service::{ConfigObservables, Lease, Partial, ResultPost};
use rand::Rng;
use rand::rngs::StdRng;
use serde_json::{Value, json};

use super::check::check;
use super::document::Op;
use super::generate::Gen;
use super::report::FuzzReport;

pub(super) struct Fuzzer<'a> {
    pub(super) doc: &'a Value,
    pub(super) schema: Gen<'a>,
    pub(super) clients: [Client; 4], // client token, worker token, none, wrong
    pub(super) jobs: Vec<i64>,
    pub(super) leases: Vec<Lease>,
    pub(super) report: FuzzReport,
}

/// One request being built.
struct Draft {
    /// Whether the request was drawn valid (a mutation drawn may still not apply).
    valid: bool,
    /// The path, with its id and query once filled in.
    path: String,
    /// The first defect of the request, if any.
    invalid_reason: Option<String>,
    /// Kept apart from `invalid_reason`, which names only the first defect of a request: an
    /// oversized body changes how the server may answer (see [`Fuzzer::send`]).
    oversized: bool,
}

impl Draft {
    /// The request as findings name it.
    fn label(&self, op: &Op, bad_token: bool) -> String {
        format!(
            "{} {} ({})",
            op.method,
            self.path.chars().take(120).collect::<String>(),
            self.invalid_reason
                .as_deref()
                .unwrap_or(if bad_token { "bad token" } else { "valid" })
        )
    }
}

/// The server's answer to one request.
struct Answer {
    status: u16,
    text: String,
    /// Why the error body is not an `ApiError`, where it is not.
    bad_error_body: Option<String>,
}

impl Fuzzer<'_> {
    fn finding(&mut self, what: String) {
        if self.report.findings.len() < 200 {
            self.report.findings.push(what);
        }
    }

    /// Builds, sends and judges one request for `op`.
    pub(super) fn one(&mut self, op: &Op) {
        let valid = self.schema.rng.random_bool(0.6);
        let (who, bad_token) = self.pick_client(op, valid);
        let mut draft = Draft {
            valid,
            path: op.path.clone(),
            invalid_reason: None,
            oversized: false,
        };
        self.fill_id(&mut draft);
        self.add_query(op, &mut draft);
        let body = op
            .body
            .as_ref()
            .map(|schema| self.body(op, schema, &mut draft));
        // Where the mutation drawn did not apply (no required field, no query), the request
        // is a valid one.
        let expect_4xx = draft.invalid_reason.is_some() || bad_token;
        self.count(op, expect_4xx);
        let Some(answer) = self.send(op, who, &draft, body) else {
            return;
        };
        let label = draft.label(op, bad_token);
        self.judge(op, &label, &answer, expect_4xx, bad_token);
    }

    /// The client to send with: the operation's own token, now and then (invalid requests
    /// only) none or a wrong one; and whether it is not the operation's own.
    fn pick_client(&mut self, op: &Op, valid: bool) -> (usize, bool) {
        let rng = &mut self.schema.rng;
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
        (who, who != own)
    }

    /// Fills the path's `{id}`: a known job or batch, a random id, or (invalid requests) a
    /// malformed one.
    fn fill_id(&mut self, draft: &mut Draft) {
        if !draft.path.contains("{id}") {
            return;
        }
        let known: Vec<i64> = if draft.path.starts_with("/v1/batches") {
            self.leases.iter().map(|l| l.batch_id).collect()
        } else {
            self.jobs.clone()
        };
        let rng = &mut self.schema.rng;
        let id = if !draft.valid && rng.random_bool(0.3) {
            draft.invalid_reason = Some("a malformed id".into());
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
        draft.path = draft.path.replace("{id}", &id);
    }

    /// Appends the query: the required parameters and some optional ones, and (invalid
    /// requests) now and then an unknown or mistyped one.
    fn add_query(&mut self, op: &Op, draft: &mut Draft) {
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
        if !draft.valid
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
            draft
                .invalid_reason
                .get_or_insert("an unknown or mistyped query parameter".into());
        }
        if !query.is_empty() {
            draft.path = format!("{}?{}", draft.path, query.join("&"));
        }
    }

    /// The body for `schema`: one for a real lease, a valid one, or a mutation of a valid one.
    fn body(&mut self, op: &Op, schema: &Value, draft: &mut Draft) -> String {
        if let Some(body) = self.lease_body(op, schema, draft) {
            return body;
        }
        let v = self.schema.valid(schema, 0);
        if draft.valid {
            return v.to_string();
        }
        self.mutated_body(schema, v, draft)
    }

    /// Now and then, for a valid request on a batch while leases are held: a consistent
    /// result for a real lease (the server merges it), or a body with a lease's token and the
    /// path of its batch.
    fn lease_body(&mut self, op: &Op, schema: &Value, draft: &mut Draft) -> Option<String> {
        if draft.valid
            && op.id == "postResult"
            && !self.leases.is_empty()
            && self.schema.rng.random_bool(0.5)
        {
            let l = self.leases[self.schema.rng.random_range(0..self.leases.len())].clone();
            return Some(
                serde_json::to_string(&consistent_post(&l, &mut self.schema.rng))
                    .expect("serializes"),
            );
        }
        if draft.valid
            && matches!(op.id.as_str(), "heartbeat" | "releaseBatch" | "failBatch")
            && !self.leases.is_empty()
            && self.schema.rng.random_bool(0.5)
        {
            let l = &self.leases[self.schema.rng.random_range(0..self.leases.len())];
            let mut v = self.schema.valid(schema, 0);
            v["token"] = json!(l.token);
            draft.path = format!(
                "/v1/batches/{}/{}",
                l.batch_id,
                op.path.rsplit('/').next().unwrap_or("")
            );
            return Some(v.to_string());
        }
        None
    }

    /// A mutation of the valid body `v`: a required field dropped, an unknown field, a value
    /// mistyped or out of range, malformed or oversized JSON, a non-object, an unrepresentable
    /// number or a duplicate field.
    fn mutated_body(&mut self, schema: &Value, mut v: Value, draft: &mut Draft) -> String {
        let invalid_reason = &mut draft.invalid_reason;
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
                draft.oversized = true;
                return format!("{{\"pad\":\"{}\"}}", "x".repeat(crate_body_limit() + 10));
            }
            _ => {
                invalid_reason.get_or_insert("an unrepresentable number or duplicate field".into());
                return self.unrepresentable(&v);
            }
        }
        v.to_string()
    }

    /// `v` with a number outside f64 or a duplicated field, or trailing text.
    fn unrepresentable(&mut self, v: &Value) -> String {
        let text = v.to_string();
        let present: Vec<String> = v
            .as_object()
            .map(|o| o.keys().cloned().collect())
            .unwrap_or_default();
        match (present.first(), self.schema.rng.random_bool(0.5)) {
            (Some(k), true) => {
                format!("{{\"{k}\":1e999,{}", text.trim_start_matches('{'))
            }
            (Some(k), false) => format!("{{\"{k}\":1,{}", text.trim_start_matches('{')),
            _ => text + " trailing",
        }
    }

    /// Counts the request.
    fn count(&mut self, op: &Op, expect_4xx: bool) {
        if expect_4xx {
            self.report.invalid_requests += 1;
        } else {
            self.report.valid_requests += 1;
        }
        *self.report.operations.entry(op.id.clone()).or_default() += 1;
        self.report.requests += 1;
    }

    /// Sends the request with client `who` and counts its answer's status; `None` where no
    /// answer came (a finding unless the body was oversized).
    fn send(&mut self, op: &Op, who: usize, draft: &Draft, body: Option<String>) -> Option<Answer> {
        let client = &self.clients[who];
        let answer = client.raw(
            &op.method,
            &draft.path,
            if op.method == "POST" {
                Some(body.unwrap_or_default())
            } else {
                None
            },
        );
        let answer = match answer {
            Ok((status, text)) => Answer {
                status,
                text,
                bad_error_body: None,
            },
            Err(ClientError::Api { status, .. }) => Answer {
                status,
                text: String::new(),
                bad_error_body: None,
            },
            Err(ClientError::Decode {
                status, message, ..
            }) => Answer {
                status,
                text: message.clone(),
                bad_error_body: Some(message),
            },
            // The server answers 413 from Content-Length alone and closes the connection
            // while an oversized body is still being sent: the sender may see a broken pipe.
            Err(ClientError::Transport { .. }) if draft.oversized => {
                *self.report.statuses.entry(413).or_default() += 1;
                return None;
            }
            Err(e @ ClientError::Transport { .. }) => {
                self.finding(format!("{} {}: no answer ({e})", op.method, draft.path));
                return None;
            }
        };
        *self.report.statuses.entry(answer.status).or_default() += 1;
        Some(answer)
    }

    /// Judges an answer: below 500, documented, 401 for a bad token, an `ApiError` body for
    /// an error, and for a success [`Fuzzer::judge_success`].
    fn judge(&mut self, op: &Op, label: &str, answer: &Answer, expect_4xx: bool, bad_token: bool) {
        let status = answer.status;
        if status >= 500 {
            self.finding(format!("{label}: {status} {}", answer.text));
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
        if let Some(m) = &answer.bad_error_body {
            self.finding(format!("{label}: the error body is not an ApiError: {m}"));
        }
        if (200..300).contains(&status) {
            self.judge_success(op, label, answer, expect_4xx);
        }
    }

    /// Judges a 2xx answer: the request was valid and the body matches its documented
    /// schema; keeps the jobs and leases it names and counts merged results.
    fn judge_success(&mut self, op: &Op, label: &str, answer: &Answer, expect_4xx: bool) {
        let status = answer.status;
        if expect_4xx {
            self.finding(format!(
                "{label}: an invalid request was accepted ({status})"
            ));
        }
        let schema = &op.responses[&status.to_string()]["content"]["application/json"]["schema"];
        if !schema.is_object() {
            return;
        }
        match serde_json::from_str::<Value>(&answer.text) {
            Ok(v) => {
                if let Err(e) = check(self.doc, schema, &v, "$") {
                    self.finding(format!(
                        "{label}: the answer does not match its schema: {e}"
                    ));
                }
                self.keep(op, v);
            }
            Err(e) => self.finding(format!("{label}: the answer is not JSON: {e}")),
        }
    }

    /// Keeps what a successful answer names: a submitted job, a lease, a merged result.
    fn keep(&mut self, op: &Op, v: Value) {
        match op.id.as_str() {
            "submitJob" => self.jobs.extend(v["id"].as_i64()),
            "leaseBatch" => self.leases.extend(serde_json::from_value::<Lease>(v).ok()),
            "postResult" if v["accepted"] == true => self.report.results_merged += 1,
            _ => {}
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
