//! Checks of a worker's result post against its batch, before anything is merged.

use csm_shared::service::{Partial, ResultPost};

use super::error::Invalid;
use super::limits::MAX_NAME_BYTES;

/// A worker or host name: 1 to [`MAX_NAME_BYTES`] bytes.
pub fn check_name(field: &str, name: &str) -> Result<(), Invalid> {
    if name.is_empty() || name.len() > MAX_NAME_BYTES {
        return Err(Invalid::new(
            field,
            format!("{field} must be 1 to {MAX_NAME_BYTES} characters"),
        ));
    }
    Ok(())
}

/// `a` and `b` agree to `rel` relative (or both are below the smallest normal scale).
fn agree(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()).max(1e-300) || (a - b).abs() <= 1e-300
}

/// Checks a result post against its batch: every configuration once, in order, finite
/// values, `eta` present exactly when the order has stresslets, and partial sums that match
/// the values. Returns the partial sums recomputed here (the ones merged).
/// `stresslets`: whether eta and nu must be there
/// ([`csm_shared::service::LevelSpec::has_stresslets`]).
pub fn check_post(
    post: &ResultPost,
    first_index: u64,
    count: usize,
    stresslets: bool,
    hq: bool,
) -> Result<Partial, Invalid> {
    if post.configs.len() != count {
        return Err(Invalid::new(
            "configs",
            format!(
                "the batch has {count} configurations, the post {}",
                post.configs.len()
            ),
        ));
    }
    check_name("host", &post.host)?;
    for (i, c) in post.configs.iter().enumerate() {
        let field = |name: &str| format!("configs[{i}].{name}");
        if c.index != first_index + i as u64 {
            return Err(Invalid::new(
                field("index"),
                format!(
                    "expected configuration {}, got {}",
                    first_index + i as u64,
                    c.index
                ),
            ));
        }
        for (name, v) in [
            ("dt", c.dt),
            ("dr", c.dr),
            ("k", c.k),
            ("residual", c.residual),
            ("condition_estimate", c.condition_estimate),
            ("seconds", c.seconds),
        ] {
            if !v.is_finite() {
                return Err(Invalid::new(field(name), format!("{name} must be finite")));
            }
        }
        if c.seconds < 0.0 || c.residual < 0.0 {
            return Err(Invalid::new(
                field("seconds"),
                "seconds and residual must be non-negative",
            ));
        }
        if c.eta.is_some() != stresslets || c.nu.is_some() != stresslets {
            return Err(Invalid::new(
                field("eta"),
                if stresslets {
                    "eta and nu are required: every order of this level has stresslets"
                } else {
                    "eta and nu must be absent: an order of this level (order 1) has no stresslets"
                },
            ));
        }
        if c.eta.is_some_and(|v| !v.is_finite()) || c.nu.is_some_and(|v| !v.is_finite()) {
            return Err(Invalid::new(field("eta"), "eta and nu must be finite"));
        }
        match (&c.hq, hq) {
            (Some(v), true) => v.check().map_err(|why| Invalid::new(field("hq"), why))?,
            (None, false) => {}
            (None, true) => {
                return Err(Invalid::new(
                    field("hq"),
                    "hq is required: the job asked for H(q)",
                ));
            }
            (Some(_), false) => {
                return Err(Invalid::new(
                    field("hq"),
                    "hq must be absent: the job did not ask for H(q)",
                ));
            }
        }
        if let (Some(v), Some(first)) = (&c.hq, post.configs[0].hq.as_ref())
            && v.n2 != first.n2
        {
            return Err(Invalid::new(
                field("hq"),
                "every configuration of a batch has the same H(q) shells",
            ));
        }
    }
    let mine = Partial::of(&post.configs);
    let theirs = &post.partial;
    let pairs = [
        ("dt", Some(mine.dt), Some(theirs.dt)),
        ("dr", Some(mine.dr), Some(theirs.dr)),
        ("k", Some(mine.k), Some(theirs.k)),
        ("eta", mine.eta, theirs.eta),
    ];
    for (name, a, b) in pairs {
        let ok = match (a, b) {
            (None, None) => true,
            (Some(a), Some(b)) => {
                a.count == b.count
                    && agree(a.mean, b.mean, 1e-12)
                    && (agree(a.m2, b.m2, 1e-6) || (a.m2 - b.m2).abs() <= 1e-12 * a.mean * a.mean)
            }
            _ => false,
        };
        if !ok {
            return Err(Invalid::new(
                format!("partial.{name}"),
                format!("the partial sums of {name} do not match the configurations posted"),
            ));
        }
    }
    Ok(mine)
}
