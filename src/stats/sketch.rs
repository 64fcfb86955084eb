//! A streaming quantile sketch for the normalization statistics of large value streams.
//!
//! Every finite f32 value falls into the bucket named by the top 16 bits of its order-preserving bit
//! pattern: sign, exponent and the 7 leading mantissa bits. A bucket of normal values `[2^e, 2^(e+1))` is
//! `2^(e-7)` wide, so any point of a bucket lies within `2^(e-8) <= 2^-8 |x|` of the bucket's middle; the
//! buckets of subnormal values are `2^-133` wide. The sketch keeps, per bucket, the count and the smallest
//! and largest value seen, and an order statistic is estimated by the middle of its bucket clamped to the
//! values seen there. Each estimated order statistic `x'` of an exact `x` therefore satisfies
//! `|x' - x| <= max(2^-8 |x|, 2^-134)` ([`RELATIVE_ERROR`], [`ABSOLUTE_ERROR`]); a quantile interpolated
//! between two order statistics with weight `f` is within `(1 - f) e(x_lo) + f e(x_hi)` of the exact one.
//! Count, min and max stay exact; the sums behind mean and standard deviation are exact integers per
//! binary exponent.
//!
//! The sketch is a function of the multiset of values only: merging adds counts and integer sums and takes
//! minima and maxima, so the result does not depend on the order of the values, on the number of threads,
//! or on how a split run cut the row groups. Its 65,536 buckets are kept in 512 pages of 128, one per sign and
//! binary exponent, and a page is allocated when a value first falls into it: a stream of joint angles
//! touches a few dozen exponents, so its sketch takes about 100 KB instead of the 1 MiB of all buckets, and
//! never more than that whatever the stream's length.

use super::Summary;

/// Mantissa bits that name a bucket.
const MANTISSA_BITS: u32 = 7;
/// Bits of the ordered pattern below the bucket.
const SHIFT: u32 = 23 - MANTISSA_BITS;
/// Buckets.
pub(super) const BUCKETS: usize = 1 << (32 - SHIFT);
/// Buckets per page: those of one sign and binary exponent.
const PAGE: usize = 1 << MANTISSA_BITS;
/// Pages.
const PAGES: usize = BUCKETS / PAGE;
/// Bytes a sketch holds in memory at most (every page allocated).
pub(super) const SKETCH_BYTES: u64 = (BUCKETS * 16
    + PAGES * std::mem::size_of::<Option<Box<Page>>>()
    + (EXPONENTS + SQUARE_EXPONENTS) * 16) as u64;
/// Binary exponents of f32 values (subnormals share the lowest), for the exact sums.
pub(super) const EXPONENTS: usize = 254;
/// Exponents of the squares.
pub(super) const SQUARE_EXPONENTS: usize = 2 * EXPONENTS - 1;

/// Bound on an estimated order statistic's error relative to its exact value (normal f32 values): 2^-8.
pub const RELATIVE_ERROR: f64 = 1.0 / 256.0;
/// Bound on an estimated order statistic's absolute error for values near zero (half a subnormal
/// bucket): 2^-134.
pub const ABSOLUTE_ERROR: f64 = 4.591774807899561e-41;

/// The error bound of an estimated order statistic whose exact value is `x`.
pub fn error_bound(x: f64) -> f64 {
    (RELATIVE_ERROR * x.abs()).max(ABSOLUTE_ERROR)
}

/// The bit pattern of `v`, mapped so that unsigned order is numeric order.
fn ordered(v: f32) -> u32 {
    let b = v.to_bits();
    if b & 0x8000_0000 != 0 {
        !b
    } else {
        b | 0x8000_0000
    }
}

/// The inverse of [`ordered`].
fn unordered(o: u32) -> f32 {
    f32::from_bits(if o & 0x8000_0000 != 0 {
        o & 0x7FFF_FFFF
    } else {
        !o
    })
}

/// The bucket of `v`.
pub(super) fn bucket(v: f32) -> usize {
    (ordered(v) >> SHIFT) as usize
}

/// 2^e, exactly.
fn pow2(e: i32) -> f64 {
    f64::from_bits(((e + 1023) as u64) << 52)
}

/// The buckets of one sign and binary exponent.
#[derive(Clone, Debug)]
struct Page {
    /// Values per bucket.
    counts: [u64; PAGE],
    /// Smallest value seen per bucket (+inf when empty).
    low: [f32; PAGE],
    /// Largest value seen per bucket (-inf when empty).
    high: [f32; PAGE],
}

impl Page {
    fn empty() -> Box<Page> {
        Box::new(Page {
            counts: [0; PAGE],
            low: [f32::INFINITY; PAGE],
            high: [f32::NEG_INFINITY; PAGE],
        })
    }
}

/// Value statistics of one stream with bounded memory.
#[derive(Clone, Debug)]
pub(super) struct Sketch {
    /// The pages of buckets, allocated when first used.
    pages: Vec<Option<Box<Page>>>,
    /// Values.
    pub count: u64,
    /// Sum of the signed integer mantissas of the values of each binary exponent.
    pub sums: Vec<i128>,
    /// Sum of the squared mantissas, per exponent of the square.
    pub squares: Vec<i128>,
}

impl Default for Sketch {
    fn default() -> Self {
        Sketch {
            pages: vec![None; PAGES],
            count: 0,
            sums: vec![0; EXPONENTS],
            squares: vec![0; SQUARE_EXPONENTS],
        }
    }
}

/// Two sketches are equal when they hold the same values: the same non-empty buckets, count and sums,
/// whichever empty pages they allocated.
impl PartialEq for Sketch {
    fn eq(&self, other: &Sketch) -> bool {
        self.count == other.count
            && self.sums == other.sums
            && self.squares == other.squares
            && self.buckets().eq(other.buckets())
    }
}

impl Sketch {
    /// The page of bucket `k`, allocated if needed, and `k`'s place in it.
    fn page_mut(&mut self, k: usize) -> (&mut Page, usize) {
        let page = self.pages[k / PAGE].get_or_insert_with(Page::empty);
        (page, k % PAGE)
    }

    /// The non-empty buckets in ascending order: (bucket, count, smallest value, largest value).
    pub fn buckets(&self) -> impl Iterator<Item = (usize, u64, f32, f32)> + '_ {
        self.pages.iter().enumerate().flat_map(|(p, page)| {
            page.iter().flat_map(move |page| {
                (0..PAGE).filter_map(move |i| {
                    let n = page.counts[i];
                    (n > 0).then(|| (p * PAGE + i, n, page.low[i], page.high[i]))
                })
            })
        })
    }

    /// Sets bucket `k` (read back from a partial file).
    pub fn set_bucket(&mut self, k: usize, count: u64, low: f32, high: f32) {
        let (page, i) = self.page_mut(k);
        (page.counts[i], page.low[i], page.high[i]) = (count, low, high);
    }

    /// Heap bytes held (pages allocated so far, the page table and the sums).
    #[cfg(test)]
    pub fn heap_bytes(&self) -> usize {
        let pages = self.pages.iter().flatten().count() * std::mem::size_of::<Page>();
        pages
            + self.pages.len() * std::mem::size_of::<Option<Box<Page>>>()
            + (self.sums.len() + self.squares.len()) * 16
    }

    /// Adds finite values (non-finite ones are skipped).
    pub fn add_all(&mut self, values: &[f32]) {
        for &v in values {
            if !v.is_finite() {
                continue;
            }
            let (page, i) = self.page_mut(bucket(v));
            page.counts[i] += 1;
            page.low[i] = page.low[i].min(v);
            page.high[i] = page.high[i].max(v);
            self.count += 1;
            let b = v.to_bits();
            let field = (b >> 23) & 0xFF;
            let fraction = i128::from(b & 0x7F_FFFF);
            // value = mantissa * 2^(index - 149), subnormals at index 0.
            let (mantissa, index) = if field == 0 {
                (fraction, 0)
            } else {
                (fraction | 1 << 23, field as usize - 1)
            };
            let signed = if b >> 31 == 1 { -mantissa } else { mantissa };
            self.sums[index] = self.sums[index].wrapping_add(signed);
            self.squares[2 * index] = self.squares[2 * index].wrapping_add(mantissa * mantissa);
        }
    }

    /// Adds the values of `other`.
    pub fn merge(&mut self, other: &Sketch) {
        for (k, n, low, high) in other.buckets() {
            let (page, i) = self.page_mut(k);
            page.counts[i] = page.counts[i].wrapping_add(n);
            page.low[i] = page.low[i].min(low);
            page.high[i] = page.high[i].max(high);
        }
        self.count = self.count.wrapping_add(other.count);
        for (a, b) in self.sums.iter_mut().zip(&other.sums) {
            *a = a.wrapping_add(*b);
        }
        for (a, b) in self.squares.iter_mut().zip(&other.squares) {
            *a = a.wrapping_add(*b);
        }
    }

    /// The estimate of the order statistic of each rank of `ranks` (ascending, below `count`).
    fn order_statistics(&self, ranks: &[u64]) -> Vec<f64> {
        let mut out = Vec::with_capacity(ranks.len());
        let mut below = 0u64;
        let mut next = ranks.iter().peekable();
        for (k, n, low, high) in self.buckets() {
            while let Some(&&r) = next.peek() {
                if r >= below + n {
                    break;
                }
                let lo = f64::from(unordered((k as u32) << SHIFT));
                let hi = f64::from(unordered(((k as u32) << SHIFT) | ((1 << SHIFT) - 1)));
                let middle = (lo + hi) / 2.0;
                out.push(middle.clamp(f64::from(low), f64::from(high)));
                next.next();
            }
            below += n;
        }
        out
    }

    /// The `q` quantile, interpolated between the estimated order statistics as [`super::values`] does
    /// between exact ones.
    fn quantiles(&self, qs: &[f64]) -> Vec<f64> {
        let n = self.count;
        let positions: Vec<(u64, f64)> = qs
            .iter()
            .map(|&q| {
                let pos = q * (n - 1) as f64;
                let lo = pos.floor() as u64;
                (lo, pos - lo as f64)
            })
            .collect();
        let mut ranks: Vec<u64> = positions
            .iter()
            .flat_map(|&(lo, _)| [lo, (lo + 1).min(n - 1)])
            .collect();
        ranks.sort_unstable();
        ranks.dedup();
        let stats = self.order_statistics(&ranks);
        let at = |r: u64| {
            ranks
                .iter()
                .position(|&x| x == r)
                .and_then(|i| stats.get(i))
                .copied()
                .unwrap_or(f64::NAN)
        };
        positions
            .iter()
            .map(|&(lo, frac)| {
                let below = at(lo);
                if frac == 0.0 || lo + 1 >= n {
                    below
                } else {
                    below + (at(lo + 1) - below) * frac
                }
            })
            .collect()
    }

    /// Sum and sum of squares, from the exact integer sums.
    fn sums(&self) -> (f64, f64) {
        let sum = (0..EXPONENTS)
            .map(|i| self.sums[i] as f64 * pow2(i as i32 - 149))
            .sum();
        let squares = (0..SQUARE_EXPONENTS)
            .map(|i| self.squares[i] as f64 * pow2(i as i32 - 298))
            .sum();
        (sum, squares)
    }

    /// The summary: count, min and max exact, mean and std from exact sums, quantiles estimated.
    pub fn summary(&self) -> Option<Summary> {
        let n = self.count;
        if n == 0 {
            return None;
        }
        let (_, _, min, _) = self.buckets().next()?;
        let (_, _, _, max) = self.buckets().last()?;
        let (sum, squares) = self.sums();
        let mean = sum / n as f64;
        let std = if n > 1 {
            ((squares - sum * mean) / (n - 1) as f64).max(0.0).sqrt()
        } else {
            0.0
        };
        let q = self.quantiles(&[0.01, 0.5, 0.99]);
        Some(Summary {
            count: n,
            min: f64::from(min),
            max: f64::from(max),
            mean,
            std,
            q01: q[0],
            q50: q[1],
            q99: q[2],
            sketched: true,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_keep_numeric_order_and_the_bound_holds_for_every_bucket_edge() {
        let mut values: Vec<f32> = vec![
            0.0,
            -0.0,
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE,
            1e-45,
            -1e-45,
            1.0,
            -1.0,
            f32::MAX,
            f32::MIN,
            3.25,
            -7.5e-12,
        ];
        values.sort_by(f32::total_cmp);
        for w in values.windows(2) {
            assert!(bucket(w[0]) <= bucket(w[1]), "{} {}", w[0], w[1]);
        }
        for &v in &values {
            let o = ordered(v);
            assert_eq!(unordered(o).to_bits(), v.to_bits());
            let k = o >> SHIFT;
            let lo = f64::from(unordered(k << SHIFT));
            let hi = f64::from(unordered((k << SHIFT) | ((1 << SHIFT) - 1)));
            let middle = (lo + hi) / 2.0;
            for edge in [lo, hi] {
                assert!(
                    (middle - edge).abs() <= error_bound(edge),
                    "{v}: {middle} {edge}"
                );
            }
        }
    }

    #[test]
    fn sums_are_exact_and_merge_ignores_grouping() {
        let values: Vec<f32> = (0..10_000)
            .map(|i| ((i * 7919) % 1009) as f32 * 0.013 - 6.0)
            .collect();
        let mut whole = Sketch::default();
        whole.add_all(&values);
        let mut parts = Sketch::default();
        for chunk in values.chunks(333).rev() {
            let mut s = Sketch::default();
            s.add_all(chunk);
            parts.merge(&s);
        }
        assert_eq!(whole, parts);
        let exact: f64 = values.iter().map(|&v| f64::from(v)).sum();
        let (sum, _) = whole.sums();
        assert!((sum - exact).abs() < 1e-9, "{sum} {exact}");
        let s = whole.summary().unwrap();
        assert_eq!(s.count, 10_000);
        assert_eq!(s.min, -6.0);
        // A constant stream is exact: the clamp to the values seen.
        let mut constant = Sketch::default();
        constant.add_all(&[1.0; 100]);
        let c = constant.summary().unwrap();
        assert_eq!(
            (c.q01, c.q50, c.q99, c.mean, c.std),
            (1.0, 1.0, 1.0, 1.0, 0.0)
        );
    }

    #[test]
    fn pages_are_allocated_only_where_values_fall() {
        // Joint angles in radians over [-3, 3], down to 1e-6 near zero: 2 x 22 exponents of 512.
        let values: Vec<f32> = (0..200_000)
            .map(|i| {
                let x = ((i * 7919) % 200_003) as f32 / 200_003.0;
                (x - 0.5) * 6.0
            })
            .chain([1e-6, -1e-6])
            .collect();
        let mut k = Sketch::default();
        k.add_all(&values);
        let pages = k.pages.iter().flatten().count();
        assert!(pages <= 2 * 24, "{pages} pages");
        assert!(k.heap_bytes() < 128 * 1024, "{} bytes", k.heap_bytes());
        assert!(k.heap_bytes() as u64 <= SKETCH_BYTES);
        // Every bucket allocated: the stated maximum.
        let mut all = Sketch::default();
        for p in 0..PAGES {
            all.set_bucket(p * PAGE, 1, 0.0, 0.0);
        }
        assert_eq!(all.heap_bytes() as u64, SKETCH_BYTES);
        // Empty pages do not make two sketches of the same values differ.
        let mut a = Sketch::default();
        a.add_all(&[1.0, 2.0]);
        let mut b = a.clone();
        b.page_mut(bucket(-5.0));
        assert_eq!(a, b);
    }
}
