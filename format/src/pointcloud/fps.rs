//! Exact farthest point sampling.
//!
//! Each step adds the point whose squared distance to the already chosen set is largest (ties: the lowest
//! index), exactly as the textbook O(N*M) algorithm. The points sit in a kd-tree (split at the middle of
//! the widest axis) whose leaves are buckets of up to `BUCKET` points stored as structure-of-arrays blocks
//! that the compiler vectorises (AVX2 when the CPU has it, chosen at run time). Every node knows its
//! bounding box and the largest current distance below it; after a new point is chosen, a subtree whose box
//! is at least that far from the point cannot change and is skipped. The pruning is exact (floating-point
//! subtraction, squaring and addition are monotone, so a box distance never exceeds a point's distance),
//! so the result is identical to [`farthest_point_sampling_reference`], only faster.

/// Points per bucket (a multiple of the SIMD width).
const BUCKET: usize = 128;
const LANES: usize = 8;

/// One bucket: coordinates and current distances, padded to `BUCKET` entries.
struct Bucket {
    xs: [f32; BUCKET],
    ys: [f32; BUCKET],
    zs: [f32; BUCKET],
    dist: [f32; BUCKET],
    /// Original index of each entry (ascending within the bucket).
    orig: [u32; BUCKET],
}

/// A node of the bucket tree: a bounding box over its points and the largest current distance below it.
struct Node {
    lo: [f32; 3],
    hi: [f32; 3],
    best: f32,
    best_orig: u32,
    /// A leaf holds a bucket; an inner node two children.
    kind: NodeKind,
}

enum NodeKind {
    Leaf(usize),
    Inner(usize, usize),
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
    let mut nodes = Vec::with_capacity(2 * n.div_ceil(BUCKET));
    let mut buckets = Vec::with_capacity(n.div_ceil(BUCKET) + 1);
    let root = build(xyz, &mut nodes, &mut buckets);
    let mut out = Vec::with_capacity(k);
    let mut cur = start;
    for _ in 0..k {
        out.push(cur as u32);
        visit(&mut nodes, &mut buckets, root, xyz[cur]);
        cur = nodes[root].best_orig as usize;
    }
    out
}

/// Squared distance from `p` to the box `[lo, hi]` (0 inside).
#[inline(always)]
fn box_gap(lo: &[f32; 3], hi: &[f32; 3], p: &[f32; 3]) -> f32 {
    // Branch-free: per axis max(lo - p, p - hi, 0), the same values as the case analysis.
    let mut gap = 0.0f32;
    for a in 0..3 {
        let d = (lo[a] - p[a]).max(p[a] - hi[a]).max(0.0);
        gap += d * d;
    }
    gap
}

/// Updates the distances below node `i` against the new sample `p`, skipping subtrees it cannot change.
fn visit(nodes: &mut [Node], buckets: &mut [Bucket], i: usize, p: [f32; 3]) {
    let node = &nodes[i];
    if box_gap(&node.lo, &node.hi, &p) >= node.best {
        return;
    }
    match node.kind {
        NodeKind::Leaf(b) => {
            let bucket = &mut buckets[b];
            let (best, at) = update(bucket, p);
            nodes[i].best = best;
            nodes[i].best_orig = bucket.orig[at];
        }
        NodeKind::Inner(l, r) => {
            visit(nodes, buckets, l, p);
            visit(nodes, buckets, r, p);
            let (a, b) = (&nodes[l], &nodes[r]);
            // Ties go to the lowest original index.
            let (best, orig) = if a.best > b.best || (a.best == b.best && a.best_orig < b.best_orig)
            {
                (a.best, a.best_orig)
            } else {
                (b.best, b.best_orig)
            };
            nodes[i].best = best;
            nodes[i].best_orig = orig;
        }
    }
}

/// A point with its original index, moved around while the tree is built.
#[derive(Clone, Copy)]
struct Tagged {
    c: [f32; 3],
    i: u32,
}

/// Builds the tree over all points by recursive splits of the widest axis; returns the root index.
fn build(xyz: &[[f32; 3]], nodes: &mut Vec<Node>, buckets: &mut Vec<Bucket>) -> usize {
    let mut pts: Vec<Tagged> = xyz
        .iter()
        .enumerate()
        .map(|(i, c)| Tagged { c: *c, i: i as u32 })
        .collect();
    build_node(&mut pts, nodes, buckets)
}

fn build_node(pts: &mut [Tagged], nodes: &mut Vec<Node>, buckets: &mut Vec<Bucket>) -> usize {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in pts.iter() {
        for a in 0..3 {
            // Plain comparisons (the points are finite), which compile to minss/maxss.
            let v = p.c[a];
            lo[a] = if v < lo[a] { v } else { lo[a] };
            hi[a] = if v > hi[a] { v } else { hi[a] };
        }
    }
    let kind = if pts.len() <= BUCKET {
        buckets.push(make_bucket(pts));
        NodeKind::Leaf(buckets.len() - 1)
    } else {
        let axis = (0..3)
            .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])))
            .unwrap_or(0);
        // Split at the middle of the widest axis (one partition pass per level); if that leaves one
        // side empty (coincident points), split by count.
        let mid = 0.5 * (lo[axis] + hi[axis]);
        let mut cut = partition(pts, |p| p.c[axis] < mid);
        if cut == 0 || cut == pts.len() {
            cut = pts.len() / 2;
        }
        let (left, right) = pts.split_at_mut(cut);
        let l = build_node(left, nodes, buckets);
        let r = build_node(right, nodes, buckets);
        NodeKind::Inner(l, r)
    };
    nodes.push(Node {
        lo,
        hi,
        best: f32::INFINITY,
        best_orig: 0,
        kind,
    });
    nodes.len() - 1
}

/// Moves the points satisfying `left` to the front; returns how many there are. Branch-free (Lomuto with
/// an unconditional swap), because the predicate is unpredictable on spatial data.
fn partition(pts: &mut [Tagged], left: impl Fn(&Tagged) -> bool) -> usize {
    let mut j = 0;
    for i in 0..pts.len() {
        let goes_left = left(&pts[i]);
        pts.swap(i, j);
        j += usize::from(goes_left);
    }
    j
}

/// A bucket of the given points (sorted by original index, so the first maximum is the lowest index).
fn make_bucket(pts: &mut [Tagged]) -> Bucket {
    pts.sort_unstable_by_key(|p| p.i);
    let mut b = Bucket {
        xs: [0.0; BUCKET],
        ys: [0.0; BUCKET],
        zs: [0.0; BUCKET],
        // Padding entries never win: their distance is -inf and `d < -inf` never holds.
        dist: [f32::NEG_INFINITY; BUCKET],
        orig: [u32::MAX; BUCKET],
    };
    for (k, p) in pts.iter().enumerate() {
        b.xs[k] = p.c[0];
        b.ys[k] = p.c[1];
        b.zs[k] = p.c[2];
        b.dist[k] = f32::INFINITY;
        b.orig[k] = p.i;
    }
    b
}

/// Updates a bucket's distances against `p`; returns its largest distance and the entry holding it
/// (the first, i.e. lowest original index, among equal largest values).
#[inline]
fn update(b: &mut Bucket, p: [f32; 3]) -> (f32, usize) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            return unsafe { update_avx2(b, p) };
        }
    }
    update_generic(b, p)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn update_avx2(b: &mut Bucket, p: [f32; 3]) -> (f32, usize) {
    update_generic(b, p)
}

#[inline(always)]
fn update_generic(b: &mut Bucket, p: [f32; 3]) -> (f32, usize) {
    let mut best = [f32::NEG_INFINITY; LANES];
    let mut at = [0u32; LANES];
    for c in 0..BUCKET / LANES {
        for l in 0..LANES {
            let i = c * LANES + l;
            let dx = b.xs[i] - p[0];
            let dy = b.ys[i] - p[1];
            let dz = b.zs[i] - p[2];
            let d = dx * dx + dy * dy + dz * dz;
            let m = if d < b.dist[i] { d } else { b.dist[i] };
            b.dist[i] = m;
            let better = m > best[l];
            best[l] = if better { m } else { best[l] };
            at[l] = if better { i as u32 } else { at[l] };
        }
    }
    let mut v = best[0];
    let mut i = at[0];
    for l in 1..LANES {
        if best[l] > v || (best[l] == v && at[l] < i) {
            v = best[l];
            i = at[l];
        }
    }
    (v, i as usize)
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
        (0..n)
            .map(|_| [next(), next() * 0.5, next() * 0.2])
            .collect()
    }

    #[test]
    fn matches_the_reference_exactly() {
        for (n, k, seed) in [
            (3000, 256, 1),
            (10_000, 1024, 2),
            (257, 257, 3),
            (5000, 10, 4),
            (1001, 1001, 5),
        ] {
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
        let mut c: Vec<[f32; 3]> = (0..400)
            .map(|i| [(i % 20) as f32, (i / 20) as f32, 0.0])
            .collect();
        c.extend_from_within(0..400);
        assert_eq!(
            farthest_point_sampling(&c, 300, 5),
            farthest_point_sampling_reference(&c, 300, 5)
        );
        // More samples than distinct points: the chosen set saturates the same way.
        assert_eq!(
            farthest_point_sampling(&c, 700, 0),
            farthest_point_sampling_reference(&c, 700, 0)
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
        let c = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [5.0, 0.0, 0.0],
            [2.0, 0.0, 0.0],
        ];
        assert_eq!(farthest_point_sampling(&c, 3, 1), vec![1, 2, 0]);
        assert!(farthest_point_sampling(&[], 3, 0).is_empty());
    }
}
