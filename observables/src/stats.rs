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

/// Count, means and co-moment matrix `c_ij = sum (x_i - mean_i)(x_j - mean_j)` of a sample of
/// vectors of one dimension: the covariances of several observables of the same
/// configurations, merged exactly like [`Stats`] (the multivariate form of Chan's formula).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct JointStats {
    pub count: u64,
    pub mean: Vec<f64>,
    /// Row-major `dim x dim`.
    pub c: Vec<f64>,
}

impl JointStats {
    /// An empty sample of vectors of `dim` components.
    pub fn new(dim: usize) -> JointStats {
        JointStats {
            count: 0,
            mean: vec![0.0; dim],
            c: vec![0.0; dim * dim],
        }
    }

    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Adds one vector (Welford's update of every co-moment); a vector of another dimension
    /// is refused.
    pub fn push(&mut self, x: &[f64]) -> Result<(), DimensionMismatch> {
        let d = self.dim();
        if x.len() != d {
            return Err(DimensionMismatch);
        }
        self.count += 1;
        let n = self.count as f64;
        let delta: Vec<f64> = x.iter().zip(&self.mean).map(|(x, m)| x - m).collect();
        for (m, dx) in self.mean.iter_mut().zip(&delta) {
            *m += dx / n;
        }
        for (row, di) in self.c.chunks_mut(d).zip(&delta) {
            for ((c, xj), mj) in row.iter_mut().zip(x).zip(&self.mean) {
                *c += di * (xj - mj);
            }
        }
        Ok(())
    }

    /// The co-moments of the union of two samples; `None` when their dimensions differ.
    pub fn merge(&self, other: &JointStats) -> Option<JointStats> {
        if self.count == 0 {
            return Some(other.clone());
        }
        if other.count == 0 {
            return Some(self.clone());
        }
        let d = self.dim();
        if other.dim() != d {
            return None;
        }
        let n = self.count + other.count;
        let (na, nb) = (self.count as f64, other.count as f64);
        let w = na * nb / n as f64;
        let delta: Vec<f64> = other
            .mean
            .iter()
            .zip(&self.mean)
            .map(|(b, a)| b - a)
            .collect();
        let mean = self
            .mean
            .iter()
            .zip(&delta)
            .map(|(a, dx)| a + dx * nb / n as f64)
            .collect();
        let c = (0..d * d)
            .map(|ij| {
                let (i, j) = (ij / d, ij % d);
                self.c[ij] + other.c[ij] + delta[i] * delta[j] * w
            })
            .collect();
        Some(JointStats { count: n, mean, c })
    }

    /// Sample covariance of components `i` and `j` (`n - 1` in the denominator); `None` below
    /// two vectors or outside the dimension.
    pub fn covariance(&self, i: usize, j: usize) -> Option<f64> {
        let d = self.dim();
        (self.count >= 2 && i < d && j < d).then(|| self.c[i * d + j] / (self.count - 1) as f64)
    }
}

/// A vector of another dimension than the sample's.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DimensionMismatch;

impl std::fmt::Display for DimensionMismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("a vector of another dimension than the sample's")
    }
}

impl std::error::Error for DimensionMismatch {}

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
        // The joint co-moments of (x, y, x + y) merge to the whole sample's, and their
        // off-diagonal entry is the pairwise co-moment.
        let rows: Vec<[f64; 3]> = xs.iter().zip(&ys).map(|(x, y)| [*x, *y, x + y]).collect();
        let mut joint_whole = JointStats::new(3);
        rows.iter().for_each(|r| joint_whole.push(r).unwrap());
        assert!((joint_whole.c[1] - co_whole.c).abs() < 1e-12 * co_whole.c.abs());
        assert!((joint_whole.c[0] - whole.m2).abs() < 1e-12 * whole.m2);
        for cut in [0, 1, 5, 36, 37] {
            let (mut a, mut b) = (JointStats::new(3), JointStats::new(3));
            rows[..cut].iter().for_each(|r| a.push(r).unwrap());
            rows[cut..].iter().for_each(|r| b.push(r).unwrap());
            let m = a.merge(&b).unwrap();
            assert_eq!(m.count, joint_whole.count);
            for (u, v) in m.c.iter().zip(&joint_whole.c) {
                assert!((u - v).abs() < 1e-12 * v.abs().max(1e-300));
            }
        }
        assert!(joint_whole.push(&[1.0]).is_err());
        assert!(
            joint_whole
                .merge(&{
                    let mut t = JointStats::new(2);
                    t.push(&[1.0, 2.0]).unwrap();
                    t
                })
                .is_none()
        );
        // Against the textbook two-pass formulas.
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let m2: f64 = xs.iter().map(|x| (x - mean).powi(2)).sum();
        assert!((whole.m2 - m2).abs() < 1e-12 * m2);
    }
}
