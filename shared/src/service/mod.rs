//! Wire types of the job service (`/v1`): what clients submit and read back, and the batch
//! protocol between the server and its workers. The server and the workers own no JSON types of
//! their own; everything that crosses the wire is here.
//!
//! Every request type rejects unknown fields, so a misspelt field is an error naming it rather
//! than a silently ignored option.
//!
//! Statistics travel as [`Welford`] triples `(count, mean, m2)` (`m2` = sum of squared
//! deviations from the mean), merged exactly by Chan's formula: merging the partial sums of
//! any split of a sample gives the statistics of the whole sample up to rounding.

mod batches;
mod errors;
mod estimate;
mod fleet;
mod plan;
mod results;
mod stats;
mod views;

pub use batches::*;
pub use errors::*;
pub use estimate::*;
pub use fleet::*;
pub use plan::*;
pub use results::*;
pub use stats::*;
pub use views::*;

#[cfg(test)]
mod tests {
    use super::*;

    /// The code's wire form is its serde form, for every code.
    #[test]
    fn error_codes_travel_as_their_names() {
        for code in ErrorCode::ALL {
            let json = serde_json::to_string(&code).unwrap();
            assert_eq!(json, format!("\"{}\"", code.as_str()));
            assert_eq!(serde_json::from_str::<ErrorCode>(&json).unwrap(), code);
        }
    }

    #[test]
    fn chan_merge_equals_the_whole_sample() {
        let xs: Vec<f64> = (0..37)
            .map(|i| ((i * 7919) % 101) as f64 * 0.013 + 1.0)
            .collect();
        let whole = Welford::of(xs.iter().copied());
        for split in [0, 1, 5, 36, 37] {
            let a = Welford::of(xs[..split].iter().copied());
            let b = Welford::of(xs[split..].iter().copied());
            let m = a.merge(&b);
            assert_eq!(m.count, whole.count);
            assert!((m.mean - whole.mean).abs() <= 1e-15 * whole.mean.abs());
            assert!((m.m2 - whole.m2).abs() <= 1e-12 * whole.m2.abs());
        }
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (xs.len() - 1) as f64;
        assert!((whole.std_dev().unwrap() - var.sqrt()).abs() < 1e-14);
    }

    #[test]
    fn requests_refuse_unknown_fields() {
        let err = serde_json::from_str::<JobRequest>(r#"{"gamma":0.5,"y":1,"phi":0.1,"colour":1}"#)
            .unwrap_err();
        assert!(err.to_string().contains("colour"), "{err}");
        let ok: JobRequest = serde_json::from_str(
            r#"{"gamma":0.5,"y":"inf","phi":0.1,"plan":[{"n":8,"order":2,"configs":3}]}"#,
        )
        .unwrap();
        assert_eq!(ok.y, f64::INFINITY);
        assert!(!ok.plan.unwrap()[0].two_body);
    }
}
