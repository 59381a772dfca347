//! Seeds derived from a state point: the service's default seed of a job (so that the jobs of
//! a grid are independent of each other: a fluctuation of one seed does not run through a
//! column of a table) and the atlas's node and held-out seeds, all from one function, and the
//! SplitMix64 stream of the atlas's draws.

/// The seed of state point `(gamma, y, phi)` on stream `stream`: SplitMix64 (Steele, Lea &
/// Flood 2014) over the bit patterns of gamma, y and phi and the stream tag (`0`: the
/// service's default seed, which is also the atlas node's; `1`: the atlas's held-out points),
/// kept below 2^53 so that every JSON reader holds it exactly. A point rebuilt from its
/// parameters gets its own seed back.
pub fn point_seed(gamma: f64, y: f64, phi: f64, stream: u64) -> u64 {
    let mut state = 0x63_73_6d_61_74_6c_61_73u64 ^ stream; // "csmatlas"
    for bits in [gamma.to_bits(), y.to_bits(), phi.to_bits()] {
        state = splitmix64(state ^ bits);
    }
    state >> 11
}

fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A SplitMix64 stream (Steele, Lea & Flood 2014) from a seed: the draws of the atlas's
/// held-out points and of `csm bench atlas`, documented by their seed rather than by a
/// library's generator version.
#[derive(Clone, Debug)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> SplitMix64 {
        SplitMix64(seed)
    }

    /// A uniform number in [0, 1), from the top 53 bits of the next output.
    pub fn uniform(&mut self) -> f64 {
        let out = splitmix64(self.0);
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        (out >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distinct points and streams get distinct seeds below 2^53, and a point its own back.
    #[test]
    fn seeds_are_per_point_and_stream() {
        let a = point_seed(0.9, 10.0, 0.25, 0);
        assert_eq!(a, point_seed(0.9, 10.0, 0.25, 0));
        assert!(a < 1 << 53);
        for other in [
            point_seed(0.9, 10.0, 0.35, 0),
            point_seed(0.9, 20.0, 0.25, 0),
            point_seed(0.8, 10.0, 0.25, 0),
            point_seed(0.9, 10.0, 0.25, 1),
        ] {
            assert_ne!(a, other);
        }
        let mut s = SplitMix64::new(7);
        let u: Vec<f64> = (0..1000).map(|_| s.uniform()).collect();
        assert!(u.iter().all(|x| (0.0..1.0).contains(x)));
        let mean = u.iter().sum::<f64>() / 1000.0;
        assert!((mean - 0.5).abs() < 0.03);
    }
}
