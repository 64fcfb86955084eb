//! Counter-based randomness: every random choice of the loader is a pure function of the seed and a few
//! integers (epoch, stream, cycle, window, position), so an order never depends on how many threads decode,
//! how far ahead they prefetch or how samples are cut into batches.

/// SplitMix64's finaliser: a bijective 64-bit mixer with full avalanche.
pub(crate) fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Hash of a tuple of integers (order-sensitive).
pub(crate) fn hash(parts: &[u64]) -> u64 {
    parts
        .iter()
        .fold(0x5A7D_A7A5_EED0_0001, |h, &p| mix(h ^ mix(p)))
}

/// A small sequential generator (SplitMix64) seeded from [`hash`].
pub(crate) struct Rng(u64);

impl Rng {
    /// A generator for one purpose, identified by `parts`.
    pub(crate) fn new(parts: &[u64]) -> Rng {
        Rng(hash(parts))
    }
    /// The next 64 random bits.
    pub(crate) fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        mix(self.0)
    }
    /// Uniform in `0..n` (n > 0), unbiased (Lemire's multiply-and-reject).
    pub(crate) fn below(&mut self, n: u64) -> u64 {
        let threshold = n.wrapping_neg() % n;
        loop {
            let m = u128::from(self.next_u64()) * u128::from(n);
            if (m as u64) >= threshold {
                return (m >> 64) as u64;
            }
        }
    }
}

/// A uniform random permutation of `0..n` (Fisher-Yates).
pub(crate) fn permutation(n: usize, rng: &mut Rng) -> Vec<u32> {
    let mut p: Vec<u32> = (0..n as u32).collect();
    for i in (1..n).rev() {
        let j = rng.below(i as u64 + 1) as usize;
        p.swap(i, j);
    }
    p
}

/// A uniform number in [0, 1) from 53 bits of `h`.
pub(crate) fn unit(h: u64) -> f64 {
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn permutation_is_a_permutation_and_depends_on_the_seed() {
        let a = permutation(1000, &mut Rng::new(&[1, 2]));
        let mut s = a.clone();
        s.sort_unstable();
        assert_eq!(s, (0..1000).collect::<Vec<u32>>());
        assert_eq!(a, permutation(1000, &mut Rng::new(&[1, 2])));
        assert_ne!(a, permutation(1000, &mut Rng::new(&[1, 3])));
    }

    #[test]
    fn below_is_uniform() {
        // 60,000 draws in 6 bins: chi-square with 5 degrees of freedom, 99.9% quantile 20.5.
        let mut r = Rng::new(&[7]);
        let mut bins = [0u64; 6];
        for _ in 0..60_000 {
            bins[r.below(6) as usize] += 1;
        }
        let chi2: f64 = bins.iter().map(|&b| (b as f64 - 1e4).powi(2) / 1e4).sum();
        assert!(chi2 < 20.5, "{bins:?} chi2 {chi2}");
    }
}
