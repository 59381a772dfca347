//! What a fuzz run found: request counts, answers by status, findings.

use std::collections::BTreeMap;

use serde::Serialize;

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
