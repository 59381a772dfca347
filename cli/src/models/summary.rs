//! The summary of `csm models`: per model and quantity the fractions within each band and
//! the regions, in words, where the model stays within it and where it fails.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::Path;

use csm_models::Quantity;

use super::compare::{BANDS, Comparison, Row, Rung, Verdict, rungs};
use super::data::{Key, Particle};
use super::heat_map::percent;

fn fmt_band(edge: f64) -> String {
    format!("{} %", 100.0 * edge)
}

/// The phrase for the contiguous range `values[i..=j]` of one axis, or `None` when it is the
/// whole axis.
fn range_phrase(name: &str, values: &[f64], i: usize, j: usize) -> Option<String> {
    let n = values.len();
    if i == 0 && j + 1 == n {
        None
    } else if i == j {
        Some(format!("{name} = {}", values[i]))
    } else if i == 0 {
        Some(format!("{name} <= {}", values[j]))
    } else if j + 1 == n {
        Some(format!("{name} >= {}", values[i]))
    } else {
        Some(format!("{} <= {name} <= {}", values[i], values[j]))
    }
}

/// Describes the subset `set` of the particles `all` in words, as a union of boxes
/// (a contiguous range of y times a contiguous range of gamma, as far as `all` goes), picked
/// greedily, largest first.
fn describe(set: &BTreeSet<Particle>, all: &BTreeSet<Particle>) -> String {
    if set == all {
        return "all particles".into();
    }
    let ys: Vec<f64> = all
        .iter()
        .map(|p| p.y)
        .collect::<BTreeSet<_>>()
        .into_iter()
        .map(|k| k.0)
        .collect();
    let gammas: Vec<f64> = all
        .iter()
        .map(|p| p.gamma)
        .collect::<BTreeSet<_>>()
        .into_iter()
        .map(|k| k.0)
        .collect();
    let mut boxes = Vec::new();
    for yi in 0..ys.len() {
        for yj in yi..ys.len() {
            for gi in 0..gammas.len() {
                for gj in gi..gammas.len() {
                    let members: BTreeSet<Particle> = all
                        .iter()
                        .copied()
                        .filter(|p| {
                            p.y() >= ys[yi]
                                && p.y() <= ys[yj]
                                && p.gamma() >= gammas[gi]
                                && p.gamma() <= gammas[gj]
                        })
                        .collect();
                    if !members.is_empty() && members.is_subset(set) {
                        let parts: Vec<String> = [
                            range_phrase("gamma", &gammas, gi, gj),
                            range_phrase("y", &ys, yi, yj),
                        ]
                        .into_iter()
                        .flatten()
                        .collect();
                        boxes.push((members, parts.join(", ")));
                    }
                }
            }
        }
    }
    let mut left = set.clone();
    let mut chosen: Vec<String> = Vec::new();
    while !left.is_empty() {
        let best = boxes
            .iter()
            .max_by(|a, b| {
                let (ca, cb) = (
                    a.0.intersection(&left).count(),
                    b.0.intersection(&left).count(),
                );
                ca.cmp(&cb)
                    .then(a.0.len().cmp(&b.0.len()))
                    .then(b.1.len().cmp(&a.1.len()))
            })
            .expect("every single particle of the set is a box");
        for p in &best.0 {
            left.remove(p);
        }
        chosen.push(best.1.clone());
    }
    if chosen.len() == 1 {
        chosen.remove(0)
    } else {
        chosen
            .iter()
            .map(|c| format!("({c})"))
            .collect::<Vec<_>>()
            .join(" or ")
    }
}

/// How far in phi a particle stays within a band.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Reach {
    /// Inside at every decided phi given.
    AllPhi,
    /// Inside up to this phi, outside at the next decided one.
    UpTo(Key),
    /// Outside already at the lowest decided phi.
    Nowhere,
    /// No decided phi at all.
    Undecided,
}

fn reach(cells: &[(f64, Verdict)]) -> Reach {
    let mut last_inside = None;
    for &(phi, v) in cells {
        match v {
            Verdict::Inside => last_inside = Some(phi),
            Verdict::Outside => {
                return last_inside.map_or(Reach::Nowhere, |p| Reach::UpTo(Key(p)));
            }
            Verdict::Undecided => {}
        }
    }
    if last_inside.is_some() {
        Reach::AllPhi
    } else {
        Reach::Undecided
    }
}

/// Where a particle first leaves the 5 % band, and whether it stays out at every larger
/// decided phi.
fn first_failure(cells: &[(f64, Verdict)]) -> Option<(Key, bool)> {
    let first = cells.iter().position(|c| c.1 == Verdict::Outside)?;
    let stays = cells[first..].iter().all(|c| c.1 != Verdict::Inside);
    Some((Key(cells[first].0), stays))
}

pub(super) fn summary(comparison: &Comparison, input: &Path) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Closed-form models{} against our precise values\n",
        if comparison.atlas.is_some() {
            " and the atlas"
        } else {
            ""
        }
    );
    let _ = writeln!(
        s,
        "Input: `{}`. Relative error = (model − ours)/ours. A verdict at band edge e is \
undecided where the model lies within twice our relative total error of the edge. Models and formulas: docs/models.md.\n",
        input.display()
    );
    let _ = writeln!(
        s,
        "Hydrodynamic radius ratio gamma_h = Omega_t of the particles:\n"
    );
    let _ = writeln!(s, "| gamma | y | gamma_h |\n|---|---|---|");
    for (p, g) in &comparison.gamma_h {
        let _ = writeln!(s, "| {} | {} | {g:.6} |", p.gamma(), p.y());
    }
    let _ = writeln!(s);
    match &comparison.atlas {
        Some(a) => {
            let _ = writeln!(
                s,
                "The atlas: {} nodes, phi <= {}, written {} (docs/atlas.md). Where a point of \
the input is one of its nodes, the atlas answers with that node's own job (its own seed and \
plan, not the input's), so the deviation there is two independent computations apart and says \
what `csm estimate` gives at that point; the interpolation between nodes is measured by the \
held-out validation (results/atlas). `within_model_and_our_error`: |atlas - ours| <= \
sqrt(atlas total^2 + our total^2).\n",
                a.nodes, a.phi_max, a.written_at
            );
        }
        None => {
            let _ = writeln!(s, "No atlas compared.\n");
        }
    }
    for rung in rungs() {
        if rung == Rung::Atlas && comparison.atlas.is_none() {
            continue;
        }
        for &quantity in rung.quantities() {
            section(&mut s, comparison, rung, quantity);
        }
    }
    let _ = writeln!(
        s,
        "No closed form here predicts Dr/D0r; {}",
        if comparison.atlas.is_some() {
            "only the atlas's Dr rows are compared."
        } else {
            "the Dr rows of the input are not compared."
        }
    );
    s
}

/// The section of one (rung, quantity); nothing where the input has none of its points.
fn section(s: &mut String, comparison: &Comparison, rung: Rung, quantity: Quantity) {
    let rows: Vec<&Row> = comparison
        .rows
        .iter()
        .filter(|r| r.rung == rung && r.quantity == quantity)
        .collect();
    let n_undefined = comparison
        .undefined
        .iter()
        .filter(|u| u.0 == rung && u.1 == quantity)
        .count();
    if rows.is_empty() && n_undefined == 0 {
        return;
    }
    let _ = writeln!(s, "## {}: {}\n", rung.title(), quantity.long_name());
    let n = rows.len();
    let _ = write!(s, "{n} points compared");
    if n_undefined > 0 {
        let _ = write!(s, "; {n_undefined} more where {}", rung.no_value());
    }
    let _ = writeln!(s, ".\n");
    if n == 0 {
        return;
    }
    let all: BTreeSet<Particle> = rows.iter().map(|r| r.particle).collect();
    let mut by_particle: BTreeMap<Particle, Vec<&Row>> = BTreeMap::new();
    for r in &rows {
        by_particle.entry(r.particle).or_default().push(r);
    }
    for list in by_particle.values_mut() {
        list.sort_by(|a, b| a.phi.total_cmp(&b.phi));
    }
    counts(s, &rows);
    let stated: Vec<bool> = rows.iter().filter_map(|r| r.agrees()).collect();
    if !stated.is_empty() {
        let k = stated.iter().filter(|&&w| w).count();
        let _ = writeln!(
            s,
            "- within its own total error combined with ours: {k} of {} ({:.0} %)",
            stated.len(),
            100.0 * k as f64 / stated.len() as f64
        );
    }
    regions(s, &by_particle, &all);
    failures(s, &by_particle, &all);
    let _ = writeln!(s);
}

/// The verdict counts at each band edge and the largest error, over the rows (not empty) of
/// one section.
fn counts(s: &mut String, rows: &[&Row]) {
    let n = rows.len();
    let Some(worst) = rows.iter().max_by(|a, b| {
        a.relative_error()
            .abs()
            .total_cmp(&b.relative_error().abs())
    }) else {
        return;
    };
    for edge in BANDS {
        let count = |v: Verdict| rows.iter().filter(|r| r.verdict(edge) == v).count();
        let (inside, outside, undecided) = (
            count(Verdict::Inside),
            count(Verdict::Outside),
            count(Verdict::Undecided),
        );
        let _ = writeln!(
            s,
            "- within {}: {inside} of {n} ({:.0} %); outside: {outside}; undecided: {undecided}",
            fmt_band(edge),
            100.0 * inside as f64 / n as f64
        );
    }
    let _ = writeln!(
        s,
        "- largest |error|: {} at gamma = {}, y = {}, phi = {}",
        percent(worst.relative_error()),
        worst.particle.gamma(),
        worst.particle.y(),
        worst.phi
    );
}

/// Per band edge, the particles grouped by how far in phi they stay within it.
fn regions(s: &mut String, by_particle: &BTreeMap<Particle, Vec<&Row>>, all: &BTreeSet<Particle>) {
    for edge in BANDS {
        // Particles by reach, with the number of their undecided cells.
        let mut groups: BTreeMap<Reach, (BTreeSet<Particle>, usize)> = BTreeMap::new();
        for (p, list) in by_particle {
            let cells: Vec<(f64, Verdict)> =
                list.iter().map(|r| (r.phi, r.verdict(edge))).collect();
            let undecided = cells.iter().filter(|c| c.1 == Verdict::Undecided).count();
            let group = groups.entry(reach(&cells)).or_default();
            group.0.insert(*p);
            group.1 += undecided;
        }
        let phrases: Vec<String> = groups
            .iter()
            .map(|(reach, (set, undecided))| {
                let who = describe(set, all);
                match reach {
                    Reach::AllPhi if *undecided > 0 => format!(
                        "at every decided phi for {who} ({undecided} undecided cell{})",
                        if *undecided == 1 { "" } else { "s" }
                    ),
                    Reach::AllPhi => format!("at every phi given for {who}"),
                    Reach::UpTo(phi) => format!("up to phi = {} for {who}", phi.0),
                    Reach::Nowhere => format!("not even at the lowest phi for {who}"),
                    Reach::Undecided => format!("undecided at every phi for {who}"),
                }
            })
            .collect();
        let _ = writeln!(
            s,
            "- region within {}: {}",
            fmt_band(edge),
            phrases.join("; ")
        );
    }
}

/// Where the particles first leave the 5 % band, grouped by that phi.
fn failures(s: &mut String, by_particle: &BTreeMap<Particle, Vec<&Row>>, all: &BTreeSet<Particle>) {
    let mut failures: BTreeMap<(Key, bool), BTreeSet<Particle>> = BTreeMap::new();
    for (p, list) in by_particle {
        let cells: Vec<(f64, Verdict)> =
            list.iter().map(|r| (r.phi, r.verdict(BANDS[1]))).collect();
        if let Some(f) = first_failure(&cells) {
            failures.entry(f).or_default().insert(*p);
        }
    }
    if failures.is_empty() {
        let _ = writeln!(s, "- fails (> 5 %): nowhere among the decided points");
    } else {
        let phrases: Vec<String> = failures
            .iter()
            .map(|((phi, stays), set)| {
                let who = describe(set, all);
                if *stays {
                    format!("for phi >= {} at {who}", phi.0)
                } else {
                    format!(
                        "first at phi = {} (not at every larger phi) at {who}",
                        phi.0
                    )
                }
            })
            .collect();
        let _ = writeln!(s, "- fails (> 5 %): {}", phrases.join("; "));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn describe_finds_ranges() {
        let p = |gamma: f64, y: f64| Particle {
            y: Key(y),
            gamma: Key(gamma),
        };
        let all: BTreeSet<Particle> = [
            p(0.0, 10.0),
            p(0.8, 10.0),
            p(1.0, 10.0),
            p(0.0, 100.0),
            p(0.8, 100.0),
        ]
        .into_iter()
        .collect();
        let set: BTreeSet<Particle> = [p(0.0, 100.0), p(0.8, 100.0)].into_iter().collect();
        assert_eq!(describe(&set, &all), "y = 100");
        let set: BTreeSet<Particle> = [p(0.0, 10.0), p(0.0, 100.0)].into_iter().collect();
        assert_eq!(describe(&set, &all), "gamma = 0");
        let set: BTreeSet<Particle> = [p(0.0, 10.0), p(0.8, 10.0), p(0.0, 100.0)]
            .into_iter()
            .collect();
        assert_eq!(
            describe(&set, &all),
            "(gamma = 0) or (gamma <= 0.8, y = 10)"
        );
        assert_eq!(describe(&all, &all), "all particles");
    }
}
