//! Mean and variance, and co-moments, of a sample, merged exactly (Chan, Golub & LeVeque
//! 1979), so partial sums from any number of workers combine to the same result whatever the
//! split.

/// Count, mean and sum of squared deviations of a sample.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Stats {
    pub count: u64,
    pub mean: f64,
    /// Sum of squared deviations from the mean (`M2` of Welford's algorithm).
    pub m2: f64,
}

impl Stats {
    /// Adds one value (Welford).
    pub fn push(&mut self, x: f64) {
        self.count += 1;
        let delta = x - self.mean;
        self.mean += delta / self.count as f64;
        self.m2 += delta * (x - self.mean);
    }

    /// The statistics of the union of two samples (Chan, Golub & LeVeque 1979), exact up to
    /// rounding whatever the split.
    pub fn merge(&self, other: &Stats) -> Stats {
        if self.count == 0 {
            return *other;
        }
        if other.count == 0 {
            return *self;
        }
        let n = self.count + other.count;
        let delta = other.mean - self.mean;
        let mean = self.mean + delta * other.count as f64 / n as f64;
        let m2 =
            self.m2 + other.m2 + delta * delta * self.count as f64 * other.count as f64 / n as f64;
        Stats { count: n, mean, m2 }
    }

    pub fn from_values(values: &[f64]) -> Stats {
        let mut s = Stats::default();
        values.iter().for_each(|&v| s.push(v));
        s
    }

    /// Sample variance (`n - 1` in the denominator); `None` below two values.
    pub fn variance(&self) -> Option<f64> {
        (self.count >= 2).then(|| self.m2 / (self.count - 1) as f64)
    }

    /// Standard error of the mean; `None` below two values.
    pub fn standard_error(&self) -> Option<f64> {
        self.variance().map(|v| (v / self.count as f64).sqrt())
    }
}

/// Count, means and co-moment `c = sum (x - mean_x)(y - mean_y)` of a sample of pairs: the
/// covariance of two observables of the same configurations, merged exactly like [`Stats`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CoStats {
    pub count: u64,
    pub mean_x: f64,
    pub mean_y: f64,
    pub c: f64,
}

impl CoStats {
    /// Adds one pair (the co-moment form of Welford's update).
    pub fn push(&mut self, x: f64, y: f64) {
        self.count += 1;
        let dx = x - self.mean_x;
        self.mean_x += dx / self.count as f64;
        self.mean_y += (y - self.mean_y) / self.count as f64;
        self.c += dx * (y - self.mean_y);
    }

    /// The co-moment of the union of two samples (Chan et al.'s pairwise formula).
    pub fn merge(&self, other: &CoStats) -> CoStats {
        if self.count == 0 {
            return *other;
        }
        if other.count == 0 {
            return *self;
        }
        let n = self.count + other.count;
        let w = self.count as f64 * other.count as f64 / n as f64;
        let dx = other.mean_x - self.mean_x;
        let dy = other.mean_y - self.mean_y;
        CoStats {
            count: n,
            mean_x: self.mean_x + dx * other.count as f64 / n as f64,
            mean_y: self.mean_y + dy * other.count as f64 / n as f64,
            c: self.c + other.c + dx * dy * w,
        }
    }

    /// Sample covariance (`n - 1` in the denominator); `None` below two pairs.
    pub fn covariance(&self) -> Option<f64> {
        (self.count >= 2).then(|| self.c / (self.count - 1) as f64)
    }

    /// Covariance of the two sample means, `cov / n`; `None` below two pairs.
    pub fn covariance_of_means(&self) -> Option<f64> {
        self.covariance().map(|c| c / self.count as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Chan's merge of any split equals the statistics of the whole sample.
    #[test]
    fn merge_of_any_split_is_the_whole() {
        let xs: Vec<f64> = (0..37).map(|i| ((i * 7919) % 101) as f64 * 0.013).collect();
        let ys: Vec<f64> = xs.iter().map(|x| x * x - 0.2 * x).collect();
        let whole = Stats::from_values(&xs);
        let mut co_whole = CoStats::default();
        xs.iter().zip(&ys).for_each(|(x, y)| co_whole.push(*x, *y));
        for cut in [0, 1, 5, 36, 37] {
            let merged = Stats::from_values(&xs[..cut]).merge(&Stats::from_values(&xs[cut..]));
            assert_eq!(merged.count, whole.count);
            assert!((merged.mean - whole.mean).abs() < 1e-14);
            assert!((merged.m2 - whole.m2).abs() < 1e-12 * whole.m2);
            let (mut a, mut b) = (CoStats::default(), CoStats::default());
            for i in 0..xs.len() {
                if i < cut {
                    a.push(xs[i], ys[i])
                } else {
                    b.push(xs[i], ys[i])
                }
            }
            let co = a.merge(&b);
            assert!((co.c - co_whole.c).abs() < 1e-12 * co_whole.c.abs());
        }
        // Against the textbook two-pass formulas.
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let m2: f64 = xs.iter().map(|x| (x - mean).powi(2)).sum();
        assert!((whole.m2 - m2).abs() < 1e-12 * m2);
    }
}
