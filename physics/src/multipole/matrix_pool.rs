//! Buffers kept between solves. The first touch of freshly mapped memory costs a page fault
//! per 4 KiB page, about 2.4 microseconds each on the 2-core test machine: 40 ms for the
//! 66 MB matrix of N = 64, L = 3, as much as the rest of its assembly. The configurations of a
//! level all have the same size, so a solve takes the buffers an earlier one left.
//!
//! Two pools, so that a small buffer never takes a large one's place: the matrices, and the
//! rows kept for the residual check. The assembly writes every element of the lower triangle
//! (and of the kept rows), and only those are read afterwards, so a reused buffer is not
//! cleared. A request that no pooled buffer fits drops the pool's (smaller) buffers first, and
//! one that only a buffer more than twice its size fits drops that buffer: the pool then holds
//! at most one buffer per concurrent solve, of about the size in use, as those solves do anyway.

use std::sync::{Mutex, MutexGuard};

/// Asks the C allocator (glibc) to keep freed memory for reuse instead of returning it to the
/// system: blocks up to 16 MiB come from the heap rather than fresh mappings, and the heap is
/// trimmed only above 64 MiB free. The projections of a solve allocate a few megabytes of
/// temporaries; in fresh pages those cost about 1 ms per configuration at N = 64, L = 2 (a
/// fifth of the projections). Call once at the start of a process that solves many
/// configurations (the binaries do); elsewhere, and with other allocators, it does nothing.
pub fn retain_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets allocator parameters; it is called before any solve runs.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 16 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 64 << 20);
    }
}

/// Most memory each pool keeps between solves.
pub const POOL_BYTES: usize = 2 << 30;

/// Which pool.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Matrix,
    Rows,
}

/// One pool of buffers.
struct Pool(Mutex<Vec<Vec<f64>>>);

static POOLS: [Pool; 2] = [Pool::new(), Pool::new()];

fn bytes(b: &Vec<f64>) -> usize {
    b.capacity() * std::mem::size_of::<f64>()
}

/// Most buffers kept per pool: one per thread of the pool that runs concurrent solves, at
/// least two.
fn max_buffers() -> usize {
    rayon::current_num_threads().max(2)
}

impl Pool {
    const fn new() -> Self {
        Pool(Mutex::new(Vec::new()))
    }

    fn lock(&self) -> MutexGuard<'_, Vec<Vec<f64>>> {
        // A poisoned lock only means a panic elsewhere while it was held; the buffers stay
        // valid.
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn take(&self, len: usize) -> Vec<f64> {
        let mut p = self.lock();
        let best = p
            .iter()
            .enumerate()
            .filter(|(_, b)| b.capacity() >= len)
            .min_by_key(|(_, b)| b.capacity())
            .map(|(i, _)| i);
        match best {
            // A much larger buffer would keep its whole size resident for a small solve.
            Some(i) if p[i].capacity() <= 2 * len.max(1) => {
                let mut b = p.swap_remove(i);
                drop(p);
                if b.len() >= len {
                    b.truncate(len);
                } else {
                    b.resize(len, 0.0);
                }
                b
            }
            fit => {
                // Every pooled buffer is smaller than what the solves now need, or the one
                // that fits is more than twice too large: the sizes in use have changed.
                match fit {
                    Some(i) => {
                        p.swap_remove(i);
                    }
                    None => p.clear(),
                }
                drop(p);
                vec![0.0; len]
            }
        }
    }

    fn give(&self, buffer: Vec<f64>) {
        if bytes(&buffer) > POOL_BYTES {
            return;
        }
        let mut p = self.lock();
        p.push(buffer);
        p.sort_by_key(|b| std::cmp::Reverse(b.capacity()));
        while p.len() > max_buffers() || p.iter().map(bytes).sum::<usize>() > POOL_BYTES {
            p.pop();
        }
    }
}

/// A buffer of `len` elements: a pooled one when one is large enough (its contents are
/// arbitrary), else a fresh zeroed one.
pub fn take(kind: Kind, len: usize) -> Vec<f64> {
    POOLS[kind as usize].take(len)
}

/// Returns a buffer to its pool; the smallest give way when the pool is full.
pub fn give(kind: Kind, buffer: Vec<f64>) {
    POOLS[kind as usize].give(buffer)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buffers_are_reused_and_outgrown_ones_dropped() {
        let pool = Pool::new();
        pool.give(vec![1.0; 1000]);
        let b = pool.take(800);
        assert_eq!(b.len(), 800);
        assert!(b.capacity() >= 1000, "the pooled buffer is reused");
        pool.give(b);
        pool.give(vec![2.0; 100]);
        let small = pool.take(50);
        assert!(
            small.capacity() < 1000,
            "the smallest fitting buffer is taken"
        );
        pool.give(small);
        let big = pool.take(5000);
        assert_eq!(big.len(), 5000);
        assert!(big.iter().all(|&v| v == 0.0), "a fresh buffer is zeroed");
        assert!(
            pool.lock().is_empty(),
            "smaller buffers are dropped when none fits"
        );
        pool.give(big);
        assert_eq!(pool.lock().iter().map(bytes).sum::<usize>(), 5000 * 8);
        for _ in 0..10 {
            pool.give(vec![0.0; 10]);
        }
        assert!(pool.lock().len() <= max_buffers());
        assert_eq!(pool.lock()[0].capacity(), 5000, "the largest stay");
        let small = pool.take(1000);
        assert!(
            small.capacity() < 5000,
            "a buffer five times too large is not reused"
        );
        assert!(
            pool.lock().iter().all(|b| b.capacity() < 5000),
            "and is dropped"
        );
    }
}
