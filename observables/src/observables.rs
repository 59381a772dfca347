//! The four observables of one configuration, or anything kept per observable.

use crate::stats::{CoStats, DimensionMismatch, JointStats, Stats};

/// Lowest multipole order with stresslets (and so `eta_inf`): order 1 carries forces and
/// torques only. The one statement of this fact; every layer asks [`has_stresslets`].
pub const STRESSLET_MIN_ORDER: usize = 2;

/// Whether a solve at multipole order `order` has stresslets (and so `eta_inf`).
pub const fn has_stresslets(order: usize) -> bool {
    order >= STRESSLET_MIN_ORDER
}

/// The four per-configuration observables (`Dt/D0t`, `Dr/D0r`, `K`, `eta_inf/eta0`), or
/// anything kept per observable. `eta` is `None` without stresslets.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Observables<T> {
    pub dt: T,
    pub dr: T,
    pub k: T,
    pub eta: Option<T>,
}

/// A value with `eta` added to statistics without it, or the other way round.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EtaMismatch;

impl std::fmt::Display for EtaMismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("eta present on one side only")
    }
}

impl std::error::Error for EtaMismatch {}

impl<T> Observables<T> {
    /// The observables with their names, `eta` last when present.
    pub fn named(&self) -> impl Iterator<Item = (&'static str, &T)> {
        [("Dt", &self.dt), ("Dr", &self.dr), ("K", &self.k)]
            .into_iter()
            .chain(self.eta.as_ref().map(|e| ("eta", e)))
    }

    /// The same function applied to every observable.
    pub fn map<U>(&self, f: impl Fn(&T) -> U) -> Observables<U> {
        Observables {
            dt: f(&self.dt),
            dr: f(&self.dr),
            k: f(&self.k),
            eta: self.eta.as_ref().map(f),
        }
    }
}

impl Observables<f64> {
    /// The order difference `X(L) - X(L_ref)` of one configuration (`self` at `L`), the one
    /// definition the tally and the service's order-difference levels share; `eta` only where
    /// both orders have it.
    pub fn difference(&self, other: &Observables<f64>) -> Observables<f64> {
        Observables {
            dt: self.dt - other.dt,
            dr: self.dr - other.dr,
            k: self.k - other.k,
            eta: self.eta.zip(other.eta).map(|(a, b)| a - b),
        }
    }
}

/// The one rule for merging what only some samples carry (`eta`, its co-moments, `H(q)`): an
/// empty sample is the identity of the merge; otherwise the merged sample carries it only
/// when both do (statistics over some of the configurations would pass for all of them).
pub fn merge_present<T>(
    (a, a_empty): (Option<&T>, bool),
    (b, b_empty): (Option<&T>, bool),
    merge: impl Fn(&T, &T) -> Option<T>,
) -> Option<T>
where
    T: Clone,
{
    match (a, b) {
        (Some(a), Some(b)) => merge(a, b),
        (a, None) if b_empty => a.cloned(),
        (None, b) if a_empty => b.cloned(),
        _ => None,
    }
}

impl Observables<Stats> {
    /// Empty statistics, with `eta` kept when `stresslets`.
    pub fn empty(stresslets: bool) -> Self {
        Observables {
            dt: Stats::default(),
            dr: Stats::default(),
            k: Stats::default(),
            eta: stresslets.then(Stats::default),
        }
    }

    /// Configurations summarized.
    pub fn count(&self) -> u64 {
        self.dt.count
    }

    /// Adds one configuration's values; `eta` must be there exactly when it is kept.
    pub fn push(&mut self, v: &Observables<f64>) -> Result<(), EtaMismatch> {
        match (&mut self.eta, v.eta) {
            (Some(s), Some(e)) => s.push(e),
            (None, None) => {}
            _ => return Err(EtaMismatch),
        }
        self.dt.push(v.dt);
        self.dr.push(v.dr);
        self.k.push(v.k);
        Ok(())
    }

    /// The exact union of two disjoint samples ([`merge_present`] for `eta`).
    pub fn merge(&self, other: &Observables<Stats>) -> Observables<Stats> {
        Observables {
            dt: self.dt.merge(&other.dt),
            dr: self.dr.merge(&other.dr),
            k: self.k.merge(&other.k),
            eta: merge_present(
                (self.eta.as_ref(), self.count() == 0),
                (other.eta.as_ref(), other.count() == 0),
                |a, b| Some(a.merge(b)),
            ),
        }
    }
}

/// Co-moments of pairs of the four observables of the same configurations.
impl Observables<CoStats> {
    /// Empty co-moments (`eta` only with stresslets).
    pub fn empty(stresslets: bool) -> Self {
        Observables {
            dt: CoStats::default(),
            dr: CoStats::default(),
            k: CoStats::default(),
            eta: stresslets.then(CoStats::default),
        }
    }

    /// Adds one configuration's pairs `(x.q, y.q)` of every observable `q`.
    pub fn push_pair(&mut self, x: &Observables<f64>, y: &Observables<f64>) {
        self.dt.push(x.dt, y.dt);
        self.dr.push(x.dr, y.dr);
        self.k.push(x.k, y.k);
        if let (Some(c), Some(a), Some(b)) = (&mut self.eta, x.eta, y.eta) {
            c.push(a, b);
        }
    }

    /// The exact union of two disjoint samples ([`merge_present`] for `eta`).
    pub fn merge(&self, other: &Self) -> Self {
        Observables {
            dt: self.dt.merge(&other.dt),
            dr: self.dr.merge(&other.dr),
            k: self.k.merge(&other.k),
            eta: merge_present(
                (self.eta.as_ref(), self.dt.count == 0),
                (other.eta.as_ref(), other.dt.count == 0),
                |a, b| Some(a.merge(b)),
            ),
        }
    }
}

/// Joint co-moments of several values of each observable on the same configurations (for the
/// precision scheme: the base order and the order differences of one configuration).
impl Observables<JointStats> {
    /// Empty co-moments of vectors of `dim` values (`eta` only with stresslets).
    pub fn empty(stresslets: bool, dim: usize) -> Self {
        Observables {
            dt: JointStats::new(dim),
            dr: JointStats::new(dim),
            k: JointStats::new(dim),
            eta: stresslets.then(|| JointStats::new(dim)),
        }
    }

    /// Adds one configuration's values, one entry of `values` per component; `eta` is kept
    /// only when every entry has it.
    pub fn push(&mut self, values: &[Observables<f64>]) -> Result<(), DimensionMismatch> {
        let column = |f: fn(&Observables<f64>) -> f64| values.iter().map(f).collect::<Vec<_>>();
        self.dt.push(&column(|v| v.dt))?;
        self.dr.push(&column(|v| v.dr))?;
        self.k.push(&column(|v| v.k))?;
        if let Some(s) = &mut self.eta {
            match values.iter().map(|v| v.eta).collect::<Option<Vec<f64>>>() {
                Some(eta) => s.push(&eta)?,
                None => self.eta = None,
            }
        }
        Ok(())
    }

    /// The exact union of two disjoint samples; `None` when their dimensions differ.
    pub fn merge(&self, other: &Self) -> Option<Self> {
        Some(Observables {
            dt: self.dt.merge(&other.dt)?,
            dr: self.dr.merge(&other.dr)?,
            k: self.k.merge(&other.k)?,
            eta: merge_present(
                (self.eta.as_ref(), self.dt.count == 0),
                (other.eta.as_ref(), other.dt.count == 0),
                |a, b| a.merge(b),
            ),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn value(x: f64, eta: Option<f64>) -> Observables<f64> {
        Observables {
            dt: x,
            dr: 2.0 * x,
            k: -x,
            eta,
        }
    }

    /// An empty side is the identity; a side without `eta` drops it from the union.
    #[test]
    fn eta_is_merged_by_one_rule() {
        let mut with = Observables::<Stats>::empty(true);
        with.push(&value(1.0, Some(3.0))).unwrap();
        with.push(&value(2.0, Some(4.0))).unwrap();
        let mut without = Observables::<Stats>::empty(false);
        without.push(&value(5.0, None)).unwrap();
        assert_eq!(with.merge(&Observables::<Stats>::empty(false)), with);
        assert_eq!(Observables::<Stats>::empty(false).merge(&with), with);
        assert!(with.merge(&without).eta.is_none());
        assert_eq!(with.merge(&without).count(), 3);
        assert_eq!(without.push(&value(1.0, Some(1.0))), Err(EtaMismatch));
        assert_eq!(without.count(), 1, "a refused value changes nothing");
        assert!(has_stresslets(2) && !has_stresslets(1));
    }
}
