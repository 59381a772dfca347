//! A blocking HTTP client of the job service (ureq, plain HTTP: put TLS in a reverse proxy).
//! Used by the workers, by the `csm submit`, `status`, `wait` and `run` commands, and by
//! `csm-lab`.

use std::time::Duration;

use csm_shared::service::{
    ApiErrorBody, AtlasEstimate, BatchPhase, EstimateList, EstimateRequest, FailPost,
    HeartbeatBody, HeartbeatResponse, JobList, JobRequest, JobView, Lease, LeaseRequest,
    LevelConfigs, Recorded, Released, ResultAck, ResultPost, SubmitResponse, TokenBody, WorkerList,
};
use serde::Serialize;
use serde::de::DeserializeOwned;

/// Largest answer read: the batch list of a job with the most batches a plan allows, with room.
pub const MAX_ANSWER_BYTES: u64 = 64 << 20;

#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// The server could not be reached (down, restarting, network): worth retrying.
    #[error("cannot reach the server at {url}: {message}")]
    Transport { url: String, message: String },
    /// The server answered with an error.
    #[error("the server answered {status}: {}", .body.message)]
    Api { status: u16, body: ApiErrorBody },
    /// The server answered something that is not the expected JSON.
    #[error("unexpected answer from {url} (status {status}): {message}")]
    Decode {
        url: String,
        status: u16,
        message: String,
    },
}

impl ClientError {
    pub fn is_transport(&self) -> bool {
        matches!(self, ClientError::Transport { .. })
    }

    pub fn status(&self) -> Option<u16> {
        match self {
            ClientError::Api { status, .. } | ClientError::Decode { status, .. } => Some(*status),
            ClientError::Transport { .. } => None,
        }
    }
}

#[derive(Clone)]
pub struct Client {
    agent: ureq::Agent,
    base: String,
    token: Option<String>,
}

impl Client {
    /// A client of the server at `base` (`http://host:port`), sending `token` as bearer; each
    /// request may take at most 30 s in all.
    pub fn new(base: &str, token: Option<String>) -> Client {
        Client::build(base, token, Duration::from_secs(30), None)
    }

    /// A client like [`Client::new`] whose requests each give up after `request` in all
    /// (connecting, sending, waiting for and reading the answer: a server that accepts the
    /// connection but never answers costs at most that), and whose connection attempts give up
    /// after `connect` (at most `request`). A request that times out is a
    /// [`ClientError::Transport`], like any other unreachable server.
    pub fn with_timeouts(
        base: &str,
        token: Option<String>,
        request: Duration,
        connect: Duration,
    ) -> Client {
        Client::build(base, token, request, Some(connect.min(request)))
    }

    fn build(
        base: &str,
        token: Option<String>,
        request: Duration,
        connect: Option<Duration>,
    ) -> Client {
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .http_status_as_error(false)
            .timeout_global(Some(request))
            .timeout_connect(connect)
            .build()
            .into();
        Client {
            agent,
            base: base.trim_end_matches('/').to_string(),
            token,
        }
    }

    pub fn base(&self) -> &str {
        &self.base
    }

    /// One request; `Ok((status, body))` for any 2xx.
    pub fn raw(
        &self,
        method: &str,
        path: &str,
        body: Option<String>,
    ) -> Result<(u16, String), ClientError> {
        let url = format!("{}{path}", self.base);
        let transport = |e: ureq::Error| ClientError::Transport {
            url: url.clone(),
            message: e.to_string(),
        };
        let auth = self.token.as_ref().map(|t| format!("Bearer {t}"));
        let mut response = match method {
            "GET" => {
                let mut r = self.agent.get(&url);
                if let Some(a) = &auth {
                    r = r.header("authorization", a);
                }
                r.call().map_err(transport)?
            }
            _ => {
                let mut r = self
                    .agent
                    .post(&url)
                    .header("content-type", "application/json");
                if let Some(a) = &auth {
                    r = r.header("authorization", a);
                }
                r.send(body.unwrap_or_else(|| "{}".to_string()))
                    .map_err(transport)?
            }
        };
        let status = response.status().as_u16();
        // ureq reads at most 10 MB by default; the batch list of a job at the plan's limit
        // (100 000 batches, about 150 bytes each) is larger, so allow what the API can send.
        let text = response
            .body_mut()
            .with_config()
            .limit(MAX_ANSWER_BYTES)
            .read_to_string()
            .map_err(|e| ClientError::Transport {
                url: url.clone(),
                message: e.to_string(),
            })?;
        if (200..300).contains(&status) {
            return Ok((status, text));
        }
        match serde_json::from_str::<ApiErrorBody>(&text) {
            Ok(body) => Err(ClientError::Api { status, body }),
            Err(_) => Err(ClientError::Decode {
                url,
                status,
                message: text.chars().take(300).collect(),
            }),
        }
    }

    fn call<B: Serialize, R: DeserializeOwned>(
        &self,
        method: &str,
        path: &str,
        body: Option<&B>,
    ) -> Result<R, ClientError> {
        let body = body.map(|b| serde_json::to_string(b).expect("wire types serialize"));
        let (status, text) = self.raw(method, path, body)?;
        serde_json::from_str(&text).map_err(|e| ClientError::Decode {
            url: format!("{}{path}", self.base),
            status,
            message: e.to_string(),
        })
    }

    /// Leases a batch; `None` when there is nothing to do.
    pub fn lease(&self, request: &LeaseRequest) -> Result<Option<Lease>, ClientError> {
        let body = serde_json::to_string(request).expect("wire types serialize");
        let (status, text) = self.raw("POST", "/v1/batches/lease", Some(body))?;
        if status == 204 {
            return Ok(None);
        }
        serde_json::from_str(&text)
            .map(Some)
            .map_err(|e| ClientError::Decode {
                url: format!("{}/v1/batches/lease", self.base),
                status,
                message: e.to_string(),
            })
    }

    /// Keeps a lease; `phase` (when given) tells the server what the worker is doing.
    pub fn heartbeat(
        &self,
        batch_id: i64,
        token: &str,
        phase: Option<BatchPhase>,
    ) -> Result<HeartbeatResponse, ClientError> {
        self.call(
            "POST",
            &format!("/v1/batches/{batch_id}/heartbeat"),
            Some(&HeartbeatBody {
                token: token.to_string(),
                phase,
            }),
        )
    }

    pub fn post_result(&self, batch_id: i64, post: &ResultPost) -> Result<ResultAck, ClientError> {
        self.call(
            "POST",
            &format!("/v1/batches/{batch_id}/result"),
            Some(post),
        )
    }

    pub fn fail(&self, batch_id: i64, token: &str, error: &str) -> Result<Recorded, ClientError> {
        self.call(
            "POST",
            &format!("/v1/batches/{batch_id}/fail"),
            Some(&FailPost {
                token: token.to_string(),
                error: error.to_string(),
            }),
        )
    }

    pub fn release(&self, batch_id: i64, token: &str) -> Result<Released, ClientError> {
        self.call(
            "POST",
            &format!("/v1/batches/{batch_id}/release"),
            Some(&TokenBody {
                token: token.to_string(),
            }),
        )
    }

    pub fn submit(&self, request: &JobRequest) -> Result<SubmitResponse, ClientError> {
        self.call("POST", "/v1/jobs", Some(request))
    }

    pub fn job(&self, id: i64) -> Result<JobView, ClientError> {
        self.call::<(), _>("GET", &format!("/v1/jobs/{id}"), None)
    }

    pub fn jobs(&self, query: &str) -> Result<JobList, ClientError> {
        self.call::<(), _>("GET", &format!("/v1/jobs{query}"), None)
    }

    pub fn workers(&self) -> Result<WorkerList, ClientError> {
        self.call::<(), _>("GET", "/v1/workers", None)
    }

    pub fn level_configs(&self, id: i64, level: u32) -> Result<LevelConfigs, ClientError> {
        self.call::<(), _>("GET", &format!("/v1/jobs/{id}/configs?level={level}"), None)
    }

    pub fn cancel(&self, id: i64) -> Result<JobView, ClientError> {
        self.call::<(), _>("POST", &format!("/v1/jobs/{id}/cancel"), None)
    }

    /// The atlas's estimate at one state point (`GET /v1/estimate`; y = inf travels as
    /// `inf`).
    pub fn estimate(
        &self,
        gamma: f64,
        y: f64,
        phi: f64,
        target: Option<f64>,
    ) -> Result<AtlasEstimate, ClientError> {
        let y = if y == f64::INFINITY {
            "inf".to_string()
        } else {
            y.to_string()
        };
        let mut path = format!("/v1/estimate?gamma={gamma}&y={y}&phi={phi}");
        if let Some(t) = target {
            path += &format!("&target={t}");
        }
        self.call::<(), _>("GET", &path, None)
    }

    /// The atlas's estimates at many state points (`POST /v1/estimates`, at most 10 000).
    pub fn estimates(&self, request: &EstimateRequest) -> Result<EstimateList, ClientError> {
        self.call("POST", "/v1/estimates", Some(request))
    }
}
