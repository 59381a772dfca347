//! The statistics that travel: per-configuration values and the serializable twins of
//! `csm_observables::{Stats, CoStats}`, converted in one place ([`Partial::observables`],
//! [`Partial::from_observables`]) and merged by the precision scheme's one rule.

use csm_observables::{CoStats, Observables, Stats, merge_present};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// The observables of one configuration (as `csm solve` reports them).
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ConfigObservables {
    /// Configuration index in the job's stream.
    pub index: u64,
    /// Dt/D0t of this configuration: the mean self-mobility trace over the isolated
    /// particle's mobility.
    pub dt: f64,
    /// Dr/D0r of this configuration.
    pub dr: f64,
    /// K of this configuration.
    pub k: f64,
    /// eta_inf/eta0 of this configuration (`null` at order 1).
    pub eta: Option<f64>,
    /// Stresslet response nu per particle in an imposed strain, in units of an isolated hard
    /// sphere of radius b (`eta = 1 + (5/2) phi nu`; `null` at order 1).
    pub nu: Option<f64>,
    /// Relative residual of the linear solve.
    #[schema(minimum = 0)]
    pub residual: f64,
    /// Estimated condition number of the system matrix.
    pub condition_estimate: f64,
    /// Solver wall seconds for this configuration.
    #[schema(minimum = 0)]
    pub seconds: f64,
    /// For a job that asked for `H(q)`: this configuration's hydrodynamic function per shell
    /// of wave vectors (for an order-difference level the differences of `h` and
    /// `h_distinct`; `s` is the configuration's own `S(q)` at every level).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub hq: Option<HqValues>,
}

/// `H(q)` of one configuration: per shell of wave vectors `q = 2 pi n / L` of equal `|n|^2`
/// (`0 < |q| b <= hq_qmax`), in increasing `|n|^2`; the four lists have one entry per shell.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct HqValues {
    /// `|n|^2` of each shell.
    pub n2: Vec<u32>,
    /// `H(q)` averaged over the shell, relative to the isolated particle's translational
    /// mobility (its self part is `dt`).
    pub h: Vec<f64>,
    /// The distinct part (`i != j`) of `H(q)`.
    pub h_distinct: Vec<f64>,
    /// `S(q) = |sum_i exp(i q.R_i)|^2 / N` averaged over the shell.
    pub s: Vec<f64>,
}

impl HqValues {
    /// Whether the lists are consistent: equal lengths, increasing `n2`, finite values.
    pub fn check(&self) -> Result<(), &'static str> {
        let n = self.n2.len();
        if n == 0 || self.h.len() != n || self.h_distinct.len() != n || self.s.len() != n {
            return Err("hq needs one h, h_distinct and s per shell, and at least one shell");
        }
        if self.n2.windows(2).any(|w| w[0] >= w[1]) || self.n2[0] == 0 {
            return Err("hq.n2 must be positive and increasing");
        }
        if self
            .h
            .iter()
            .chain(&self.h_distinct)
            .chain(&self.s)
            .any(|v| !v.is_finite())
        {
            return Err("hq values must be finite");
        }
        Ok(())
    }

    /// The differences `self - reference` of `h` and `h_distinct` (same shells), `s` kept.
    pub fn difference(&self, reference: &HqValues) -> Option<HqValues> {
        (self.n2 == reference.n2).then(|| HqValues {
            n2: self.n2.clone(),
            h: self
                .h
                .iter()
                .zip(&reference.h)
                .map(|(a, b)| a - b)
                .collect(),
            h_distinct: self
                .h_distinct
                .iter()
                .zip(&reference.h_distinct)
                .map(|(a, b)| a - b)
                .collect(),
            s: self.s.clone(),
        })
    }
}

/// Running statistics of `H(q)` per shell over a set of configurations, merged exactly.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct HqPartial {
    /// `|n|^2` of each shell.
    pub n2: Vec<u32>,
    /// Statistics of `h` per shell.
    pub h: Vec<Welford>,
    /// Statistics of `h_distinct` per shell.
    pub h_distinct: Vec<Welford>,
    /// Statistics of `s` per shell.
    pub s: Vec<Welford>,
}

impl HqPartial {
    /// The statistics of some configurations' values; `None` unless every one has `H(q)` on
    /// the same shells.
    pub fn of(values: &[&HqValues]) -> Option<HqPartial> {
        let first = values.first()?;
        if values.iter().any(|v| v.n2 != first.n2) {
            return None;
        }
        let per = |f: fn(&HqValues) -> &Vec<f64>| -> Vec<Welford> {
            (0..first.n2.len())
                .map(|i| Welford::of(values.iter().map(|v| f(v)[i])))
                .collect()
        };
        Some(HqPartial {
            n2: first.n2.clone(),
            h: per(|v| &v.h),
            h_distinct: per(|v| &v.h_distinct),
            s: per(|v| &v.s),
        })
    }

    /// Exact merge of two disjoint samples of the same shells (`None` if they differ).
    pub fn merge(&self, other: &HqPartial) -> Option<HqPartial> {
        if self.n2 != other.n2 {
            return None;
        }
        let zip = |a: &[Welford], b: &[Welford]| -> Vec<Welford> {
            a.iter().zip(b).map(|(x, y)| x.merge(y)).collect()
        };
        Some(HqPartial {
            n2: self.n2.clone(),
            h: zip(&self.h, &other.h),
            h_distinct: zip(&self.h_distinct, &other.h_distinct),
            s: zip(&self.s, &other.s),
        })
    }
}

impl ConfigObservables {
    /// The four observables, as the precision scheme keeps them.
    pub fn observables(&self) -> Observables<f64> {
        Observables {
            dt: self.dt,
            dr: self.dr,
            k: self.k,
            eta: self.eta,
        }
    }
}

/// Running statistics `(count, mean, m2)`, `m2 = sum (x - mean)^2`.
#[derive(Serialize, Deserialize, ToSchema, Clone, Copy, Debug, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct Welford {
    /// Values summarized.
    pub count: u64,
    /// Their mean.
    pub mean: f64,
    /// Sum of squared deviations from the mean.
    pub m2: f64,
}

/// The statistics arithmetic lives in `csm_observables::Stats`; this is its
/// serializable counterpart on the wire.
impl From<Welford> for Stats {
    fn from(w: Welford) -> Stats {
        Stats {
            count: w.count,
            mean: w.mean,
            m2: w.m2,
        }
    }
}

impl From<Stats> for Welford {
    fn from(s: Stats) -> Welford {
        Welford {
            count: s.count,
            mean: s.mean,
            m2: s.m2,
        }
    }
}

impl Welford {
    /// Adds one value (Welford's update).
    pub fn push(&mut self, x: f64) {
        let mut s = Stats::from(*self);
        s.push(x);
        *self = s.into();
    }

    /// Statistics of a sample, in order.
    pub fn of(xs: impl IntoIterator<Item = f64>) -> Welford {
        let mut w = Welford::default();
        xs.into_iter().for_each(|x| w.push(x));
        w
    }

    /// Chan et al.'s exact combination of the statistics of two disjoint samples.
    pub fn merge(&self, other: &Welford) -> Welford {
        Stats::from(*self).merge(&Stats::from(*other)).into()
    }

    /// Sample standard deviation (`None` below two values).
    pub fn std_dev(&self) -> Option<f64> {
        (self.count >= 2).then(|| (self.m2.max(0.0) / (self.count - 1) as f64).sqrt())
    }

    /// Standard error of the mean (`None` below two values).
    pub fn stderr(&self) -> Option<f64> {
        self.std_dev().map(|s| s / (self.count as f64).sqrt())
    }
}

/// Partial sums of one batch, per observable.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct Partial {
    /// Statistics of `dt` over the batch.
    pub dt: Welford,
    /// Statistics of `dr` over the batch.
    pub dr: Welford,
    /// Statistics of `k` over the batch.
    pub k: Welford,
    /// Statistics of `eta` over the batch (`null` at order 1).
    pub eta: Option<Welford>,
    /// Co-moment of `(dt, eta)` over the batch, for the statistical error of the finite-size
    /// term (absent at order 1). The server recomputes it from `configs`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub dt_eta: Option<Comoment>,
    /// Co-moment of `(k, eta)` over the batch (absent at order 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub k_eta: Option<Comoment>,
    /// Statistics of `H(q)` per shell over the batch (jobs that asked for `H(q)` only). The
    /// server recomputes them from `configs`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(nullable = false)]
    pub hq: Option<HqPartial>,
}

/// Running co-moment of two observables of the same configurations: `count`, their means and
/// `c = sum (x - mean_x)(y - mean_y)`; merged exactly like [`Welford`].
#[derive(Serialize, Deserialize, ToSchema, Clone, Copy, Debug, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct Comoment {
    /// Pairs summarized.
    pub count: u64,
    /// Mean of the first observable.
    pub mean_x: f64,
    /// Mean of the second observable.
    pub mean_y: f64,
    /// Sum of the products of the deviations from the means.
    pub c: f64,
}

impl From<Comoment> for CoStats {
    fn from(m: Comoment) -> CoStats {
        CoStats {
            count: m.count,
            mean_x: m.mean_x,
            mean_y: m.mean_y,
            c: m.c,
        }
    }
}

impl From<CoStats> for Comoment {
    fn from(s: CoStats) -> Comoment {
        Comoment {
            count: s.count,
            mean_x: s.mean_x,
            mean_y: s.mean_y,
            c: s.c,
        }
    }
}

impl Partial {
    /// The partial sums of a list of configurations, in order (`eta` and its co-moments when
    /// every configuration has it).
    pub fn of(configs: &[ConfigObservables]) -> Partial {
        let stresslets = configs.iter().all(|c| c.eta.is_some()) && !configs.is_empty();
        let mut sums = Observables::<Stats>::empty(stresslets);
        let mut co = stresslets.then(|| (CoStats::default(), CoStats::default()));
        for c in configs {
            let v = Observables {
                eta: c.eta.filter(|_| stresslets),
                ..c.observables()
            };
            // Cannot be refused: `eta` is kept exactly when every value has it.
            let _ = sums.push(&v);
            if let (Some((dt_eta, k_eta)), Some(eta)) = (&mut co, v.eta) {
                dt_eta.push(v.dt, eta);
                k_eta.push(v.k, eta);
            }
        }
        let mut p = Partial::from_observables(&sums);
        p.dt_eta = co.map(|(dt_eta, _)| dt_eta.into());
        p.k_eta = co.map(|(_, k_eta)| k_eta.into());
        p.hq = configs
            .iter()
            .map(|c| c.hq.as_ref())
            .collect::<Option<Vec<_>>>()
            .and_then(|v| HqPartial::of(&v));
        p
    }

    /// The four statistics as the precision scheme keeps them: the one conversion from the
    /// wire (`m2` exact, as merged).
    pub fn observables(&self) -> Observables<Stats> {
        Observables {
            dt: self.dt.into(),
            dr: self.dr.into(),
            k: self.k.into(),
            eta: self.eta.map(Into::into),
        }
    }

    /// The wire form of the four statistics (no co-moments, no `H(q)`).
    pub fn from_observables(o: &Observables<Stats>) -> Partial {
        Partial {
            dt: o.dt.into(),
            dr: o.dr.into(),
            k: o.k.into(),
            eta: o.eta.map(Into::into),
            dt_eta: None,
            k_eta: None,
            hq: None,
        }
    }

    /// Exact merge of two disjoint samples, by the rule of the precision scheme
    /// ([`csm_observables::merge_present`]: an empty side is the identity, otherwise what
    /// one side lacks the union lacks).
    pub fn merge(&self, other: &Partial) -> Partial {
        let (left, right) = (self.dt.count == 0, other.dt.count == 0);
        let co = |a: Option<&Comoment>, b: Option<&Comoment>| {
            merge_present((a, left), (b, right), |a, b| {
                Some(CoStats::from(*a).merge(&CoStats::from(*b)).into())
            })
        };
        Partial {
            dt_eta: co(self.dt_eta.as_ref(), other.dt_eta.as_ref()),
            k_eta: co(self.k_eta.as_ref(), other.k_eta.as_ref()),
            hq: merge_present(
                (self.hq.as_ref(), left),
                (other.hq.as_ref(), right),
                HqPartial::merge,
            ),
            ..Partial::from_observables(&self.observables().merge(&other.observables()))
        }
    }
}
