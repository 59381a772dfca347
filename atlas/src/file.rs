//! The atlas file (`atlas/data/atlas.json`, format 4): the nodes with the job that computed
//! each (its targets included: they differ with phi), and the tables of the single-particle
//! ratios the particle models are interpolated in and against. Written by `csm atlas build`,
//! read here; every number is in the units of the API (b = 1, eta0 = 1, coefficients
//! normalized as in the job results).

use std::collections::BTreeMap;

pub use csm_shared::seeds::SplitMix64;
use csm_shared::seeds::point_seed;
use csm_shared::service::{BuildInfo, LevelSpec};
use serde::{Deserialize, Serialize};

/// The format this crate writes. Format 1 held one set of targets for every node
/// (`AtlasFile::targets`); format 2 holds each node's own ([`Node::targets`]); format 3 adds
/// the intrinsic-viscosity table ([`CoordinateTable::viscosity`]); format 4 marks where the
/// dense band's nodes start ([`AtlasFile::dense_from`]). All four are read; `csm atlas build`
/// writes 4.
pub const FORMAT: u32 = 4;

/// The whole atlas file.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AtlasFile {
    /// [`FORMAT`].
    pub format: u32,
    /// Format 1 only: the per-coefficient targets every node's job was run at (relative
    /// total errors). Format 2 leaves it empty and records them per node.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub targets: BTreeMap<String, f64>,
    /// The cap on a node job's base-level configurations.
    pub max_configs: u32,
    /// Format 4: the first volume fraction of the dense band, whose nodes ran at looser
    /// targets than those below it; an answer at or below the densest layer before it never
    /// reads them (`None`: every layer is at the same targets, as in formats 1 to 3).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dense_from: Option<f64>,
    /// How the file was made: the command, and the server build the jobs ran under.
    pub made_by: MadeBy,
    /// The hydrodynamic-ratio table the particle coordinate is read from.
    pub coordinate: CoordinateTable,
    /// The nodes, in the order they were listed.
    pub nodes: Vec<Node>,
}

/// How an atlas file was made.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MadeBy {
    /// The command line, as it would be typed again.
    pub command: String,
    /// The server the node jobs ran on.
    pub server: String,
    /// The build of the server (`null` when it did not say).
    pub server_build: Option<BuildInfo>,
    /// When the file was written (UTC, RFC 3339).
    pub written_at: String,
}

/// `Omega_t(gamma, y) = D0t(hard sphere) / D0t`, the isolated particle's translational
/// friction relative to a hard sphere of radius b, on a grid in `gamma` and
/// `t = y / (1 + y)` (`t = 1`: y = inf). Tabulated once by `csm atlas build` from the exact
/// single-particle solution, because that solution costs about a millisecond at small y and
/// an answer must cost less; nodes and queries read the same table, so the table's own
/// interpolation error only bends the coordinate, the same way for both.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CoordinateTable {
    /// Increasing, from 0 to 1.
    pub gamma: Vec<f64>,
    /// Increasing, from 0 to 1.
    pub t: Vec<f64>,
    /// `omega[i][j]` at `gamma[i]`, `t[j]`.
    pub omega: Vec<Vec<f64>>,
    /// Format 3: `[eta] / (5/2)` on the same grid, the isolated particle's intrinsic viscosity
    /// relative to a hard sphere's (the dilute slope of `eta_inf/eta0` is `[eta]`), against
    /// which `eta_inf` is interpolated (`crate::baseline`). Empty in older files, which
    /// interpolate `eta_inf` against hard spheres at `Omega_t^3 phi` as they were built to.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub viscosity: Vec<Vec<f64>>,
}

impl CoordinateTable {
    /// The table of the atlas of record, 41 values of gamma by 81 of `t` (steps 1/40 and
    /// 1/80), filled by `ratios(gamma, y) = (Omega_t, [eta] / (5/2))` (y = inf at t = 1).
    pub fn tabulate<E>(
        ratios: impl Fn(f64, f64) -> Result<(f64, f64), E>,
    ) -> Result<CoordinateTable, E> {
        let gamma: Vec<f64> = (0..=40).map(|i| i as f64 / 40.0).collect();
        let t: Vec<f64> = (0..=80).map(|j| j as f64 / 80.0).collect();
        let y_of = |tj: f64| {
            if tj >= 1.0 {
                f64::INFINITY
            } else {
                tj / (1.0 - tj)
            }
        };
        let rows = gamma
            .iter()
            .map(|&g| t.iter().map(|&tj| ratios(g, y_of(tj))).collect())
            .collect::<Result<Vec<Vec<(f64, f64)>>, E>>()?;
        let pick = |f: fn(&(f64, f64)) -> f64| -> Vec<Vec<f64>> {
            rows.iter().map(|r| r.iter().map(f).collect()).collect()
        };
        Ok(CoordinateTable {
            omega: pick(|r| r.0),
            viscosity: pick(|r| r.1),
            gamma,
            t,
        })
    }
}

/// One node: a state point's coefficients from one job of the service.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Node {
    pub gamma: f64,
    /// `"inf"` for an impermeable shell.
    #[serde(with = "csm_shared::extended_f64")]
    pub y: f64,
    pub phi: f64,
    /// The job's seed ([`crate::node_seed`]).
    pub seed: u64,
    /// Per coefficient (`dt`, `dr`, `k`, `eta`): the job's value and errors.
    pub values: BTreeMap<String, NodeValue>,
    /// How it was obtained: `"job"` (a job of the service) or `"exact"` (a particle that does
    /// not disturb the flow: every coefficient is 1 with no error).
    pub source: String,
    /// The job's id on the server that ran it (absent for an exact node).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub job: Option<i64>,
    /// The per-coefficient targets the job was run at (relative total errors; absent for an
    /// exact node, and in format 1, where the file's `targets` hold them).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub targets: BTreeMap<String, f64>,
    /// The job's final plan (absent for an exact node).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub plan: Vec<LevelSpec>,
    /// Configurations solved, all levels together.
    #[serde(default)]
    pub configurations: u64,
    /// Solver seconds, summed over the configurations.
    #[serde(default)]
    pub solve_seconds: f64,
    /// The 12-character commit of the server build the result was computed under.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub commit: Option<String>,
    /// That build's numerics fingerprint.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub numerics: Option<String>,
}

/// One coefficient at a node.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct NodeValue {
    pub value: f64,
    /// The job's total error `sqrt(stderr^2 + systematic^2)` (absolute).
    pub total: f64,
    /// Its standard error, the part that differs from seed to seed.
    pub stderr: f64,
}

impl AtlasFile {
    /// A file read in format 1 moved to format 2: every job node names its targets. (Format 2
    /// lacks only the viscosity table, which a build tabulates again.)
    pub fn upgraded(mut self) -> AtlasFile {
        if self.format == 1 {
            let targets = std::mem::take(&mut self.targets);
            for n in self.nodes.iter_mut().filter(|n| n.source == "job") {
                n.targets = targets.clone();
            }
            self.format = 2;
        }
        self
    }

    /// Per coefficient, the loosest target a job of a node with `phi` in `range` was run at.
    pub fn loosest_targets(&self, range: impl std::ops::RangeBounds<f64>) -> BTreeMap<String, f64> {
        let mut out = self.targets.clone();
        let nodes = self.nodes.iter().filter(|n| range.contains(&n.phi));
        for (q, &t) in nodes.flat_map(|n| &n.targets) {
            let e = out.entry(q.clone()).or_insert(t);
            *e = e.max(t);
        }
        out
    }
}

/// The seed of a node's job: the service's default seed of its state point (stream `0`,
/// [`point_seed`]), so that a node is the job a user gets there without a seed; stream `1`
/// seeds the held-out validation points.
pub fn node_seed(gamma: f64, y: f64, phi: f64, stream: u64) -> u64 {
    point_seed(gamma, y, phi, stream)
}
