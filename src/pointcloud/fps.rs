//! Exact farthest point sampling.
//!
//! Each step adds the point whose squared distance to the already chosen set is largest (ties: the lowest
//! index), exactly as the textbook O(N*M) algorithm. The points are split into small spatial buckets with
//! bounding boxes: after a new point is chosen, a bucket whose box is at least as far from it as the bucket's
//! largest current distance cannot change and is skipped. That pruning is exact (floating-point subtraction,
//! squaring and addition are monotone, so the box distance never exceeds a point's distance), so the result
//! is identical to [`farthest_point_sampling_reference`], only faster.

/// Points per bucket (a multiple of the SIMD width).
const BUCKET: usize = 64;

struct Bucket {
    /// Range in the bucket-ordered arrays.
    start: usize,
    end: usize,
    lo: [f32; 3],
    hi: [f32; 3],
    /// Largest current distance in the bucket and its (original-index-smallest) position.
    best: f32,
    best_at: usize,
}

/// Indices (into `xyz`) of `k` points chosen by farthest point sampling from `start`, in FPS order.
///
/// `k` is clamped to the number of points; an empty cloud gives an empty result.
pub fn farthest_point_sampling(xyz: &[[f32; 3]], k: usize, start: usize) -> Vec<u32> {
    let n = xyz.len();
    let k = k.min(n);
    if k == 0 {
        return Vec::new();
    }
    let start = start.min(n - 1);
    if n <= 4 * BUCKET {
        return farthest_point_sampling_reference(xyz, k, start);
    }

    // Order points into buckets by recursive median splits on the widest axis (deterministic).
    let mut perm: Vec<u32> = (0..n as u32).collect();
    let mut ranges = Vec::new();
    split(xyz, &mut perm, 0, n, &mut ranges);
    ranges.sort_unstable();
    let xs: Vec<f32> = perm.iter().map(|&i| xyz[i as usize][0]).collect();
    let ys: Vec<f32> = perm.iter().map(|&i| xyz[i as usize][1]).collect();
    let zs: Vec<f32> = perm.iter().map(|&i| xyz[i as usize][2]).collect();
    let mut dist = vec![f32::INFINITY; n];
    let mut buckets: Vec<Bucket> = ranges
        .iter()
        .map(|&(s, e)| {
            let mut lo = [f32::INFINITY; 3];
            let mut hi = [f32::NEG_INFINITY; 3];
            for i in s..e {
                for (a, v) in [xs[i], ys[i], zs[i]].into_iter().enumerate() {
                    lo[a] = lo[a].min(v);
                    hi[a] = hi[a].max(v);
                }
            }
            Bucket {
                start: s,
                end: e,
                lo,
                hi,
                best: f32::INFINITY,
                best_at: s,
            }
        })
        .collect();

    let mut out = Vec::with_capacity(k);
    let mut cur = start;
    for _ in 0..k {
        out.push(cur as u32);
        let p = xyz[cur];
        for b in &mut buckets {
            let mut gap = 0.0f32;
            for a in 0..3 {
                let d = if p[a] < b.lo[a] {
                    b.lo[a] - p[a]
                } else if p[a] > b.hi[a] {
                    p[a] - b.hi[a]
                } else {
                    0.0
                };
                gap += d * d;
            }
            if gap >= b.best {
                continue;
            }
            let (best, at) = update(
                &xs[b.start..b.end],
                &ys[b.start..b.end],
                &zs[b.start..b.end],
                &mut dist[b.start..b.end],
                &perm[b.start..b.end],
                p,
            );
            b.best = best;
            b.best_at = b.start + at;
        }
        // The farthest point overall; ties go to the lowest original index.
        let mut best = f32::NEG_INFINITY;
        let mut best_orig = u32::MAX;
        for b in &buckets {
            let orig = perm[b.best_at];
            if b.best > best || (b.best == best && orig < best_orig) {
                best = b.best;
                best_orig = orig;
            }
        }
        cur = best_orig as usize;
    }
    out
}

/// Splits `perm[s..e]` until ranges hold at most `BUCKET` points.
fn split(xyz: &[[f32; 3]], perm: &mut [u32], s: usize, e: usize, out: &mut Vec<(usize, usize)>) {
    if e - s <= BUCKET {
        out.push((s, e));
        return;
    }
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for &i in &perm[s..e] {
        for a in 0..3 {
            lo[a] = lo[a].min(xyz[i as usize][a]);
            hi[a] = hi[a].max(xyz[i as usize][a]);
        }
    }
    let axis = (0..3)
        .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])))
        .unwrap_or(0);
    // Split at a multiple of BUCKET so buckets stay full.
    let half = (e - s).div_ceil(2).div_ceil(BUCKET) * BUCKET;
    let mid = s + half.min(e - s - 1);
    perm[s..e].select_nth_unstable_by(mid - s, |&a, &b| {
        xyz[a as usize][axis]
            .total_cmp(&xyz[b as usize][axis])
            .then(a.cmp(&b))
    });
    split(xyz, perm, s, mid, out);
    split(xyz, perm, mid, e, out);
}

/// Updates distances of one bucket against `p`; returns the bucket's largest distance and its position
/// (the lowest original index among equal largest values).
#[inline]
fn update(xs: &[f32], ys: &[f32], zs: &[f32], dist: &mut [f32], orig: &[u32], p: [f32; 3]) -> (f32, usize) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            return unsafe { update_avx2(xs, ys, zs, dist, orig, p) };
        }
    }
    update_generic(xs, ys, zs, dist, orig, p)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn update_avx2(xs: &[f32], ys: &[f32], zs: &[f32], dist: &mut [f32], orig: &[u32], p: [f32; 3]) -> (f32, usize) {
    update_generic(xs, ys, zs, dist, orig, p)
}

#[inline(always)]
fn update_generic(xs: &[f32], ys: &[f32], zs: &[f32], dist: &mut [f32], orig: &[u32], p: [f32; 3]) -> (f32, usize) {
    let n = dist.len();
    let (xs, ys, zs) = (&xs[..n], &ys[..n], &zs[..n]);
    for i in 0..n {
        let dx = xs[i] - p[0];
        let dy = ys[i] - p[1];
        let dz = zs[i] - p[2];
        let d = dx * dx + dy * dy + dz * dz;
        if d < dist[i] {
            dist[i] = d;
        }
    }
    let mut best = f32::NEG_INFINITY;
    let mut at = 0;
    for i in 0..n {
        let d = dist[i];
        if d > best || (d == best && orig[i] < orig[at]) {
            best = d;
            at = i;
        }
    }
    (best, at)
}

/// The textbook O(N*M) farthest point sampling; the definition the fast version must match.
pub fn farthest_point_sampling_reference(xyz: &[[f32; 3]], k: usize, start: usize) -> Vec<u32> {
    let n = xyz.len();
    let k = k.min(n);
    if k == 0 {
        return Vec::new();
    }
    let mut dist = vec![f32::INFINITY; n];
    let mut out = Vec::with_capacity(k);
    let mut cur = start.min(n - 1);
    for _ in 0..k {
        out.push(cur as u32);
        let p = xyz[cur];
        let mut best = f32::NEG_INFINITY;
        let mut best_i = 0;
        for (i, q) in xyz.iter().enumerate() {
            let dx = q[0] - p[0];
            let dy = q[1] - p[1];
            let dz = q[2] - p[2];
            let d = dx * dx + dy * dy + dz * dz;
            if d < dist[i] {
                dist[i] = d;
            }
            if dist[i] > best {
                best = dist[i];
                best_i = i;
            }
        }
        cur = best_i;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic pseudo-random cloud (splitmix64).
    fn cloud(n: usize, seed: u64) -> Vec<[f32; 3]> {
        let mut s = seed;
        let mut next = || {
            s = s.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
        };
        (0..n).map(|_| [next(), next() * 0.5, next() * 0.2]).collect()
    }

    #[test]
    fn matches_the_reference_exactly() {
        for (n, k, seed) in [(3000, 256, 1), (10_000, 1024, 2), (257, 257, 3), (5000, 10, 4)] {
            let c = cloud(n, seed);
            assert_eq!(
                farthest_point_sampling(&c, k, 0),
                farthest_point_sampling_reference(&c, k, 0),
                "n={n} k={k}"
            );
        }
    }

    #[test]
    fn duplicates_and_ties_resolve_to_the_lowest_index() {
        // A grid with many equal distances and duplicated points.
        let mut c: Vec<[f32; 3]> = (0..400).map(|i| [(i % 20) as f32, (i / 20) as f32, 0.0]).collect();
        c.extend_from_within(0..400);
        assert_eq!(
            farthest_point_sampling(&c, 300, 5),
            farthest_point_sampling_reference(&c, 300, 5)
        );
    }

    #[test]
    fn every_prefix_is_an_fps_subsample() {
        let c = cloud(2000, 9);
        let full = farthest_point_sampling(&c, 128, 0);
        let short = farthest_point_sampling(&c, 32, 0);
        assert_eq!(&full[..32], &short[..]);
        // All indices distinct.
        let mut s = full.clone();
        s.sort_unstable();
        s.dedup();
        assert_eq!(s.len(), full.len());
    }

    #[test]
    fn first_pick_is_the_start_and_second_the_farthest() {
        let c = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [5.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
        assert_eq!(farthest_point_sampling(&c, 3, 1), vec![1, 2, 0]);
        assert!(farthest_point_sampling(&[], 3, 0).is_empty());
    }
}
