//! The random stream of one configuration: ChaCha8, key from the job seed, stream = index.
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{RngCore, SeedableRng};

/// The generator for configuration `index` of a job with seed `seed`.
///
/// Key: the 32-byte ChaCha key is `seed` as 8 little-endian bytes followed by 24 zero bytes
/// (`ChaCha8Rng::from_seed`); stream (the 64-bit ChaCha nonce): `index` (`set_stream`); block
/// counter starts at 0. `from_seed` is used instead of `seed_from_u64` because the latter
/// expands the seed through PCG32, one more thing another implementation would have to copy.
pub fn config_rng(seed: u64, index: u64) -> ChaCha8Rng {
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    let mut rng = ChaCha8Rng::from_seed(key);
    rng.set_stream(index);
    rng
}

/// A uniform deviate in [0, 1): the top 53 bits of the next 64-bit word, times 2^-53.
///
/// Written out rather than taken from `rand`'s distributions so the conversion is fixed by this
/// crate, not by a dependency's version.
#[inline]
pub fn uniform(rng: &mut ChaCha8Rng) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_distinct_and_repeatable() {
        let a: Vec<u64> = (0..4)
            .map({
                let mut r = config_rng(7, 0);
                move |_| r.next_u64()
            })
            .collect();
        let b: Vec<u64> = (0..4)
            .map({
                let mut r = config_rng(7, 0);
                move |_| r.next_u64()
            })
            .collect();
        let c: Vec<u64> = (0..4)
            .map({
                let mut r = config_rng(7, 1);
                move |_| r.next_u64()
            })
            .collect();
        let d: Vec<u64> = (0..4)
            .map({
                let mut r = config_rng(8, 0);
                move |_| r.next_u64()
            })
            .collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
    }

    #[test]
    fn uniform_is_in_unit_interval() {
        let mut r = config_rng(1, 2);
        for _ in 0..10_000 {
            let u = uniform(&mut r);
            assert!((0.0..1.0).contains(&u));
        }
    }
}
