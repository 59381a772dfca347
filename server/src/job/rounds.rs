//! The rounds of a target job, as a pure function of its merged statistics: once every batch
//! of its plan is merged, [`next_round`] judges the estimate against the targets and says
//! whether the job stops, grows its levels, or escalates its order series. The store applies
//! the decision in the transaction that merged the last batch, so it is taken once.

use csm_shared::service::{Coefficients, Estimate, JobSpec, Partial, Plan, Welford};

use super::cost::estimated_seconds;
use super::limits::{
    ESCALATION_MAX_ORDER, MAX_DIMENSION, TARGET_DEFAULT_MAX_CONFIGS, TARGET_MARGIN,
    TARGET_MAX_GROWTH, dimension,
};

/// One coefficient against a relative total-error target: `(total, met)`.
/// An unknown systematic error (no order series) counts as zero in the total but never
/// meets a target.
pub fn judge(target: f64, e: &Estimate) -> (f64, bool) {
    let total = e
        .stderr
        .unwrap_or(f64::INFINITY)
        .hypot(e.systematic.unwrap_or(0.0));
    (
        total,
        e.systematic.is_some() && total <= target * e.value.abs(),
    )
}

/// What a target job does once every batch of its plan is merged.
#[derive(Clone, Debug, PartialEq)]
pub enum Round {
    /// Finished: why.
    Stop(String),
    /// Another round: the base level grows to `base` configurations and every
    /// order-difference level to `series`.
    Grow { base: u32, series: u32 },
    /// The truncation in L alone misses a target: add the difference to `order` on the
    /// order series' configurations, `series` of them.
    Escalate { order: u32, series: u32 },
}

impl Round {
    /// What the round would have done, for a job that stopped before it.
    pub fn describe(&self) -> String {
        match self {
            Round::Stop(why) => why.clone(),
            Round::Grow { base, series } => format!(
                "stopped before the target was met (the next round would have grown the levels to {base} and {series} configurations)"
            ),
            Round::Escalate { order, series } => format!(
                "stopped before the target was met (the next round would have added the order-{order} difference on {series} configurations)"
            ),
        }
    }
}

/// The plan's base level and order series with their counts and costs.
struct Levels<'a> {
    spec: &'a JobSpec,
    stats: &'a [(Partial, f64)],
    b: usize,
    /// In increasing order: the last is the highest, whose variance and cost the rules use.
    series: Vec<usize>,
    /// Configurations of the base level and of the order series.
    m: u32,
    md: u32,
    /// Modelled seconds per configuration of the base level and of the whole series (whose
    /// levels are solved together on the same configurations, the base order's values reused):
    /// the multilevel rule's costs. The model, not the measured seconds, so that a round's
    /// counts follow from the seed alone (measured seconds vary from run to run and machine
    /// to machine; only their ratio between levels enters the rule).
    c_base: f64,
    c_series: f64,
    /// Measured CPU seconds per configuration of the same, for a CPU cap alone.
    measured_base: f64,
    measured_series: f64,
    spent: f64,
}

impl Levels<'_> {
    /// The modelled seconds of one configuration of level `i`.
    fn model_cost(&self, i: usize) -> f64 {
        let level = &self.spec.plan[i];
        estimated_seconds(level.n, level.order)
    }

    /// The measured CPU seconds per configuration of level `i`.
    fn cost(&self, i: usize) -> f64 {
        let (p, seconds) = &self.stats[i];
        let done = p.dt.count.max(1) as f64;
        (seconds / done).max(1e-3)
    }

    /// Per-configuration variance of coefficient `q` on level `i` (0 below two values).
    fn variance(&self, i: usize, q: &str) -> f64 {
        let p = &self.stats[i].0;
        let w: Option<Welford> = match q {
            "dt" => Some(p.dt),
            "dr" => Some(p.dr),
            "k" => Some(p.k),
            _ => p.eta,
        };
        w.and_then(|w| w.std_dev()).map_or(0.0, |s| s * s)
    }
}

/// What the coefficients that miss their targets ask of the next round.
#[derive(Default)]
struct Wants {
    unmet: Vec<String>,
    unreachable: Vec<String>,
    escalate: bool,
    m: u32,
    md: u32,
}

/// The next round of a target job from its current estimate: for every coefficient that
/// misses the target, the counts that would meet it, by the multilevel Monte Carlo rule
/// (configurations of each level in proportion to `sqrt(variance / cost)` per configuration,
/// the cost from the cost model, the variance budget `(target |value|)^2 - systematic^2`), scaled by the ratio of the
/// reported variance to the levels' own (which carries the covariance and the finite-size
/// terms), with a margin, at most `TARGET_MAX_GROWTH` times the current counts, at most
/// `max_configs` and within what `max_cpu_seconds` leaves. When a systematic error alone
/// misses a target and its truncation part (the systematic error less the finite-size
/// residual) is what keeps it there, the order series is escalated one order (up to
/// `ESCALATION_MAX_ORDER`) before anything else. `levels`: per level of the plan its merged
/// statistics and solver seconds; the seconds count only against `max_cpu_seconds`, so that
/// without a CPU cap the rounds depend on the seed alone.
pub fn next_round(spec: &JobSpec, coefficients: &Coefficients, levels: &[(Partial, f64)]) -> Round {
    if !spec.is_target_job() {
        return Round::Stop("no target".into());
    }
    let Some(b) = spec.plan.base_level() else {
        return Round::Stop("the plan has no base level".into());
    };
    let series = spec.plan.series_of(b);
    let md = series
        .iter()
        .map(|&i| spec.plan[i].configs)
        .max()
        .unwrap_or(0);
    let mut l = Levels {
        spec,
        stats: levels,
        b,
        m: spec.plan[b].configs,
        md,
        c_base: 0.0,
        c_series: 0.0,
        measured_base: 0.0,
        measured_series: 0.0,
        spent: levels.iter().map(|(_, s)| s).sum(),
        series,
    };
    l.c_base = l.model_cost(b);
    l.c_series = l.series.iter().map(|&i| l.model_cost(i)).sum();
    l.measured_base = l.cost(b);
    l.measured_series = l.series.iter().map(|&i| l.cost(i)).sum();
    let mut wants = wants(&l, coefficients);
    let cpu_left = spec.max_cpu_seconds.map(|c| c - l.spent);
    if wants.escalate {
        match escalation(&l, cpu_left) {
            Ok(round) => return round,
            Err(why) => wants.unreachable.push(why),
        }
    }
    if wants.unmet.is_empty() {
        return Round::Stop(if wants.unreachable.is_empty() {
            "every coefficient asked for meets its target".to_string()
        } else {
            format!("target not met: {}", wants.unreachable.join("; "))
        });
    }
    grow(&l, wants, cpu_left)
}

/// Per judged coefficient that misses its target: what it needs, or why no count can help.
fn wants(l: &Levels, coefficients: &Coefficients) -> Wants {
    let mut w = Wants {
        m: l.m,
        md: l.md,
        ..Wants::default()
    };
    let named = [
        ("dt", Some(&coefficients.dt)),
        ("dr", Some(&coefficients.dr)),
        ("k", Some(&coefficients.k)),
        ("eta", coefficients.eta.as_ref()),
    ];
    for (q, e) in named {
        let (Some(e), Some(target)) = (e, l.spec.target_of(q)) else {
            continue;
        };
        let (total, met) = judge(target, e);
        if met {
            continue;
        }
        let allowed = target * e.value.abs();
        let Some(systematic) = e.systematic else {
            w.unreachable.push(format!(
                "{q}: no order series, so no systematic error to judge"
            ));
            continue;
        };
        if systematic >= 0.95 * allowed {
            let residual = e.finite_size_residual.unwrap_or(0.0);
            if residual < 0.8 * allowed {
                w.escalate = true;
            }
            w.unreachable.push(format!(
                "{q}: the systematic error {systematic:.2e} (of which the finite-size residual {residual:.2e}) alone exceeds the target {allowed:.2e}"
            ));
            continue;
        }
        w.unmet
            .push(format!("{q}: total {total:.2e} > {allowed:.2e}"));
        let budget = allowed * allowed - systematic * systematic;
        let v_base = l.variance(l.b, q);
        let v_series = l.series.last().map_or(0.0, |&i| l.variance(i, q));
        let own = v_base / l.m as f64
            + if l.md > 0 {
                v_series / l.md as f64
            } else {
                0.0
            };
        let reported = e.stderr.unwrap_or(0.0).powi(2);
        let scale = if own > 0.0 {
            (reported / own).max(1.0)
        } else {
            1.0
        };
        let spend = (v_base * l.c_base).sqrt() + (v_series * l.c_series).sqrt();
        let count =
            |v: f64, c: f64| (TARGET_MARGIN * scale * (v / c).sqrt() * spend / budget).ceil();
        w.m = w.m.max(count(v_base, l.c_base).min(u32::MAX as f64) as u32);
        if l.md > 0 {
            w.md =
                w.md.max(count(v_series, l.c_series).min(u32::MAX as f64) as u32);
        }
    }
    w
}

/// The order series one order higher, or why it cannot be.
fn escalation(l: &Levels, cpu_left: Option<f64>) -> Result<Round, String> {
    let base_level = l.spec.plan[l.b];
    let high = l
        .series
        .iter()
        .map(|&i| l.spec.plan[i].order)
        .max()
        .unwrap_or(base_level.order);
    let order = high + 1;
    let dimension = dimension(base_level.n, order);
    let last_cost = l.series.last().map_or(l.measured_base, |&i| l.cost(i));
    let predicted = l.md as f64 * last_cost * estimated_seconds(base_level.n, order)
        / estimated_seconds(base_level.n, high);
    let fits_cpu = cpu_left.is_none_or(|left| predicted <= left);
    if !l.series.is_empty()
        && order <= ESCALATION_MAX_ORDER
        && dimension <= MAX_DIMENSION
        && fits_cpu
    {
        return Ok(Round::Escalate {
            order,
            series: l.md,
        });
    }
    Err(if order > ESCALATION_MAX_ORDER || l.series.is_empty() {
        format!("no escalation left (the order series already reaches L = {high})")
    } else if dimension > MAX_DIMENSION {
        format!(
            "no escalation left (N = {} at L = {order} is a system of dimension {dimension}, beyond the {MAX_DIMENSION} this service solves)",
            base_level.n
        )
    } else {
        format!("escalating to L = {order} would not fit the CPU cap")
    })
}

/// The grown counts within the growth limit and the caps, or the stop when no count can
/// grow.
fn grow(l: &Levels, wants: Wants, cpu_left: Option<f64>) -> Round {
    let (m, md) = (l.m, l.md);
    let cap = l.spec.max_configs.unwrap_or(TARGET_DEFAULT_MAX_CONFIGS);
    let limited = |now: u32, want: u32| {
        let most = ((now as f64) * TARGET_MAX_GROWTH).min(u32::MAX as f64) as u32;
        want.min(most).max(now)
    };
    let mut base = limited(m, wants.m).min(cap.max(m));
    let mut series_count = limited(md, wants.md).min(base).max(md);
    let mut cut_by_cpu = false;
    if let Some(left) = cpu_left {
        let extra =
            (base - m) as f64 * l.measured_base + (series_count - md) as f64 * l.measured_series;
        if extra > left {
            let f = (left / extra).max(0.0);
            base = m + ((base - m) as f64 * f).floor() as u32;
            series_count = (md + ((series_count - md) as f64 * f).floor() as u32).min(base);
            cut_by_cpu = true;
        }
    }
    if base == m && series_count == md {
        let why = if cut_by_cpu {
            format!(
                "target not met at the cap of {:.0} CPU s ({:.0} s spent): {}",
                l.spec.max_cpu_seconds.unwrap_or(0.0),
                l.spent,
                wants.unmet.join("; ")
            )
        } else {
            format!(
                "target not met at the cap of {cap} configurations: {}",
                wants.unmet.join("; ")
            )
        };
        let mut why = vec![why];
        why.extend(wants.unreachable);
        return Round::Stop(why.join("; "));
    }
    Round::Grow {
        base,
        series: series_count,
    }
}
