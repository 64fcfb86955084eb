//! Splitting an epoch between ranks and data-loader workers.
//!
//! An epoch is a sequence of `E` positions, the same for every world size. A *plan* is the list of positions
//! still to serve (the whole epoch, or what is left of it after a resume with another world size). The plan
//! is cut into `parts = world_size * num_workers` contiguous, equal-length pieces; part
//! `rank * num_workers + worker` belongs to that worker. Contiguous pieces keep each rank on its own row
//! groups (a rank decodes about 1/parts of the data).
//!
//! The remainder `R mod parts` (R = plan length) is handled by [`Remainder`]:
//! - `Drop` (default): every part gets `floor(R / parts)`; the last `R mod parts` positions of the plan are
//!   not served this epoch (they are random samples, different every epoch);
//! - `Pad`: every part gets `ceil(R / parts)`; the missing positions repeat the first ones of the plan.

use serde::{Deserialize, Serialize};

/// What to do with the positions that do not divide evenly between parts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Remainder {
    /// Leave them out (each part gets floor(R / parts)).
    #[default]
    Drop,
    /// Repeat the plan's first positions (each part gets ceil(R / parts)).
    Pad,
}

/// The positions to serve, as sorted half-open ranges of epoch positions.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(from = "RawPlan", into = "RawPlan")]
pub struct Plan {
    /// Ranges `[start, end)`.
    pub ranges: Vec<(u64, u64)>,
    prefix: Vec<u64>,
}

#[derive(Serialize, Deserialize)]
struct RawPlan {
    ranges: Vec<(u64, u64)>,
}

impl From<RawPlan> for Plan {
    fn from(r: RawPlan) -> Plan {
        Plan::from_ranges(r.ranges)
    }
}

impl From<Plan> for RawPlan {
    fn from(p: Plan) -> RawPlan {
        RawPlan { ranges: p.ranges }
    }
}

impl Plan {
    /// The whole epoch `0..epoch_len`.
    pub fn full(epoch_len: u64) -> Plan {
        Plan::from_ranges(vec![(0, epoch_len)])
    }

    /// From ranges (empty ones are dropped).
    pub fn from_ranges(ranges: Vec<(u64, u64)>) -> Plan {
        let ranges: Vec<(u64, u64)> = ranges.into_iter().filter(|(a, b)| b > a).collect();
        let mut prefix = Vec::with_capacity(ranges.len() + 1);
        let mut acc = 0;
        prefix.push(0);
        for (a, b) in &ranges {
            acc += b - a;
            prefix.push(acc);
        }
        Plan { ranges, prefix }
    }

    /// Positions in the plan.
    pub fn len(&self) -> u64 {
        self.prefix.last().copied().unwrap_or(0)
    }

    /// True when nothing is left.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The epoch position of plan index `i` (< len).
    pub fn position(&self, i: u64) -> u64 {
        let r = self.prefix.partition_point(|&p| p <= i) - 1;
        self.ranges[r].0 + (i - self.prefix[r])
    }

    /// Samples each part serves.
    pub fn part_len(&self, parts: u64, remainder: Remainder) -> u64 {
        let r = self.len();
        match remainder {
            Remainder::Drop => r / parts,
            Remainder::Pad => r.div_ceil(parts),
        }
    }

    /// The epoch position of sample `j` (< part_len) of part `part`.
    pub fn part_position(&self, part: u64, parts: u64, remainder: Remainder, j: u64) -> u64 {
        let i = part * self.part_len(parts, remainder) + j;
        self.position(i % self.len().max(1))
    }

    /// What is left after every part consumed `consumed` samples: the plan minus those, in plan order (the
    /// dropped remainder stays in; padding repeats are not carried over).
    pub fn remaining(&self, parts: u64, remainder: Remainder, consumed: u64) -> Plan {
        let l = self.part_len(parts, remainder);
        let c = consumed.min(l);
        let r = self.len();
        // Plan indices consumed: [q*l, q*l + c) for each part q, clipped to r (beyond r is padding).
        let mut keep: Vec<(u64, u64)> = Vec::new();
        let mut next = 0u64;
        for q in 0..parts {
            let a = (q * l).min(r);
            let b = (q * l + c).min(r);
            if a > next {
                keep.push((next, a));
            }
            next = next.max(b);
        }
        if next < r {
            keep.push((next, r));
        }
        // Map plan-index ranges back to epoch-position ranges.
        let mut out = Vec::new();
        for (a, b) in keep {
            let mut i = a;
            while i < b {
                let k = self.prefix.partition_point(|&p| p <= i) - 1;
                let end = b.min(self.prefix[k + 1]);
                let start = self.ranges[k].0 + (i - self.prefix[k]);
                out.push((start, start + (end - i)));
                i = end;
            }
        }
        Plan::from_ranges(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_cover_the_plan_once() {
        let plan = Plan::from_ranges(vec![(0, 10), (20, 33)]);
        for (parts, rem) in [
            (3, Remainder::Drop),
            (4, Remainder::Pad),
            (23, Remainder::Drop),
        ] {
            let l = plan.part_len(parts, rem);
            let mut seen: Vec<u64> = (0..parts)
                .flat_map(|q| (0..l).map(move |j| (q, j)))
                .map(|(q, j)| plan.part_position(q, parts, rem, j))
                .collect();
            seen.sort_unstable();
            let before = seen.len();
            seen.dedup();
            match rem {
                Remainder::Drop => assert_eq!(seen.len(), before, "no duplicate"),
                Remainder::Pad => assert_eq!(seen.len(), 23, "everything"),
            }
            assert!(seen.len() as u64 > 23 - parts);
        }
    }

    #[test]
    fn remaining_removes_what_was_consumed() {
        let plan = Plan::full(100);
        let rest = plan.remaining(4, Remainder::Drop, 5);
        assert_eq!(rest.ranges, vec![(5, 25), (30, 50), (55, 75), (80, 100)]);
        assert_eq!(rest.len(), 80);
    }
}
