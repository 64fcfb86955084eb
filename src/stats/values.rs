//! Normalization statistics and chunk health in one parallel pass over the shards.
//!
//! These need every action value (about 1,500 per sample), so instead of exploding the nested columns in a
//! query engine, the row groups of every shard are decoded with satdata's own reader, in parallel (rayon),
//! and each (embodiment, joint) collects its finite values as f32. Row groups are merged in file order and
//! quantiles come from order statistics of the merged values, so the result is exact and does not depend on
//! the number of threads. A stream that grows past the exact limit (values per (embodiment, joint, kind))
//! moves into a [`Sketch`] and drops its values: memory stays bounded, and since the sketch depends only on
//! the multiset of values, whether a stream is exact and what it reports still do not depend on the order
//! or the grouping of the row groups.

use std::collections::{BTreeMap, BTreeSet};

use arrow_array::types::UInt16Type;
use rayon::prelude::*;

use super::sketch::Sketch;
use super::{Health, StatsError, Summary};
use crate::shard::{SampleView, ShardReader, columns};

/// Columns the pass reads.
const COLUMNS: [&str; 7] = [
    columns::EMBODIMENT_ID,
    columns::JOINT_INDEX,
    columns::STATE,
    columns::ACTIONS,
    columns::ACTION_MASK,
    columns::POINT_COUNTS,
    columns::INSTRUCTION,
];

/// Which streams keep their values (exact quantiles) and which are summarised by a sketch from their first
/// value. Decided before the value pass from an upper bound of each stream's length (one position per
/// sample, one action and one delta per valid step of each joint, before non-finite values are dropped):
/// streams are taken shortest first (then by embodiment, joint and kind) and kept exact while each holds at
/// most `limit` values and all of them together at most `budget`. The plan depends only on the datasets,
/// not on the order or the grouping of the row groups (a split run computes the same one in every part),
/// and it bounds the value pass's memory to `4 budget` bytes plus one sketch (at most 1 MiB) per sketched
/// stream, however large the datasets.
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct ExactPlan {
    /// The length bound of each exact stream (its values are reserved once, at that size); every other
    /// stream is sketched.
    exact: BTreeMap<((u16, u16), u8), u64>,
}

/// Kinds of value, in the order of [`JointValues`]' fields.
const POSITION: u8 = 0;
const ACTION: u8 = 1;
const DELTA: u8 = 2;

impl ExactPlan {
    /// The plan for streams of at most `lengths[(embodiment, joint)][kind]` values.
    pub(super) fn new(lengths: &BTreeMap<(u16, u16), [u64; 3]>, limit: u64, budget: u64) -> Self {
        let mut streams: Vec<(u64, (u16, u16), u8)> = lengths
            .iter()
            .flat_map(|(&key, n)| (0..3u8).map(move |kind| (n[kind as usize], key, kind)))
            .collect();
        streams.sort_unstable();
        let mut held = 0u64;
        let mut exact = BTreeMap::new();
        for (n, key, kind) in streams {
            if let Some(total) = held.checked_add(n).filter(|&t| n <= limit && t <= budget) {
                held = total;
                exact.insert((key, kind), n);
            }
        }
        ExactPlan { exact }
    }

    /// The plan of row groups `groups` (all row groups of the datasets, also in a split run's part).
    pub(super) fn of(
        groups: &[(&ShardFile<'_>, usize)],
        limit: u64,
        budget: u64,
    ) -> Result<ExactPlan, StatsError> {
        Ok(ExactPlan::new(&stream_lengths(groups)?, limit, budget))
    }

    fn sketched(&self, key: (u16, u16), kind: u8) -> bool {
        !self.exact.contains_key(&(key, kind))
    }

    /// Values to reserve for stream (`key`, `kind`) when it is exact (at most the budget over all).
    fn reserve(&self, key: (u16, u16), kind: u8) -> usize {
        self.exact
            .get(&(key, kind))
            .map_or(0, |&n| usize::try_from(n).unwrap_or(0))
    }
}

/// The upper bounds of [`ExactPlan`] over row groups `groups` (read in parallel: only the embodiment, the
/// joint indices and the action masks).
pub(super) fn stream_lengths(
    groups: &[(&ShardFile<'_>, usize)],
) -> Result<BTreeMap<(u16, u16), [u64; 3]>, StatsError> {
    const LENGTH_COLUMNS: [&str; 3] = [
        columns::EMBODIMENT_ID,
        columns::JOINT_INDEX,
        columns::ACTION_MASK,
    ];
    let parts: Vec<BTreeMap<(u16, u16), [u64; 3]>> = groups
        .par_iter()
        .map(|&(f, g)| {
            let batch = f.reader.read_row_group(g, Some(&LENGTH_COLUMNS))?;
            let view = SampleView::new(&batch, f.reader.path());
            let embodiment = view.primitive::<UInt16Type>(columns::EMBODIMENT_ID)?;
            let joints = view.tags(columns::JOINT_INDEX)?;
            let masks = view.action_mask()?;
            let mut out: BTreeMap<(u16, u16), [u64; 3]> = BTreeMap::new();
            for (i, mask) in masks.iter().enumerate().take(view.rows()) {
                let valid = mask.iter().filter(|&&m| m).count() as u64;
                for &j in joints.row(i) {
                    let n = out.entry((embodiment.value(i), j)).or_default();
                    n[POSITION as usize] += 1;
                    n[ACTION as usize] += valid;
                    n[DELTA as usize] += valid;
                }
            }
            Ok(out)
        })
        .collect::<Result<_, StatsError>>()?;
    let mut total: BTreeMap<(u16, u16), [u64; 3]> = BTreeMap::new();
    for part in parts {
        for (key, n) in part {
            let t = total.entry(key).or_default();
            for k in 0..3 {
                t[k] = t[k].saturating_add(n[k]);
            }
        }
    }
    Ok(total)
}

/// Every (shard, row group) of `files`, in file order.
pub(super) fn row_groups<'a, 'b>(files: &'a [ShardFile<'b>]) -> Vec<(&'a ShardFile<'b>, usize)> {
    files
        .iter()
        .flat_map(|f| (0..f.reader.num_row_groups()).map(move |g| (f, g)))
        .collect()
}

/// The values of one stream: every value while there are at most the exact limit, else a sketch.
#[derive(Default)]
pub(super) struct Stream {
    pub values: Vec<f32>,
    pub sketch: Option<Box<Sketch>>,
}

impl Stream {
    /// Adds `other`'s values; a `sketched` stream (or one past `limit` values) becomes a sketch. An exact
    /// stream's first values reserve room for `reserve` (its length bound), so it never grows by doubling.
    fn absorb(&mut self, other: Stream, sketched: bool, reserve: usize, limit: u64) {
        if !sketched && self.sketch.is_none() && self.values.capacity() == 0 {
            self.values.reserve_exact(reserve.max(other.values.len()));
        }
        if let Some(s) = other.sketch {
            match &mut self.sketch {
                Some(mine) => mine.merge(&s),
                None => self.sketch = Some(s),
            }
        }
        match &mut self.sketch {
            Some(s) => s.add_all(&other.values),
            None => self.values.extend_from_slice(&other.values),
        }
        if sketched {
            self.sketch.get_or_insert_with(Box::default);
        }
        self.settle(limit);
    }

    /// Moves the values into the sketch when there is one or when there are more than `limit`.
    pub fn settle(&mut self, limit: u64) {
        if self.sketch.is_none() && self.values.len() as u64 <= limit {
            return;
        }
        let sketch = self.sketch.get_or_insert_with(Box::default);
        sketch.add_all(&self.values);
        self.values = Vec::new();
    }

    /// The summary: exact from the values, or from the sketch.
    pub fn summarize(&mut self) -> Option<Summary> {
        match &self.sketch {
            Some(s) => s.summary(),
            None => summarize(&mut self.values),
        }
    }
}

/// Values of one (embodiment, joint): positions, valid action steps, per-step deltas.
#[derive(Default)]
pub(super) struct JointValues {
    pub position: Stream,
    pub action: Stream,
    pub delta: Stream,
}

/// What the pass gathers from a set of row groups.
#[derive(Default)]
pub(super) struct Tally {
    pub joints: BTreeMap<(u16, u16), JointValues>,
    pub samples: u64,
    pub steps: u64,
    pub valid_steps: u64,
    pub histogram: BTreeMap<u16, u64>,
    pub with_clouds: u64,
    pub frames: u64,
    pub empty_frames: u64,
    /// Sum over non-empty frames of real points / N.
    pub fill: f64,
    pub with_instruction: u64,
    pub instructions: BTreeSet<String>,
    pub non_finite: u64,
}

impl Tally {
    /// Appends `other` (the row groups after this one's); the streams `plan` sketches, and any past `limit`
    /// values, become sketches.
    pub(super) fn merge(&mut self, other: Tally, plan: &ExactPlan, limit: u64) {
        for (key, v) in other.joints {
            let mine = self.joints.entry(key).or_default();
            for (kind, (mine, theirs)) in [
                (POSITION, (&mut mine.position, v.position)),
                (ACTION, (&mut mine.action, v.action)),
                (DELTA, (&mut mine.delta, v.delta)),
            ] {
                mine.absorb(
                    theirs,
                    plan.sketched(key, kind),
                    plan.reserve(key, kind),
                    limit,
                );
            }
        }
        self.samples += other.samples;
        self.steps += other.steps;
        self.valid_steps += other.valid_steps;
        for (d, n) in other.histogram {
            *self.histogram.entry(d).or_default() += n;
        }
        self.with_clouds += other.with_clouds;
        self.frames += other.frames;
        self.empty_frames += other.empty_frames;
        self.fill += other.fill;
        self.with_instruction += other.with_instruction;
        self.instructions.extend(other.instructions);
        self.non_finite += other.non_finite;
    }

    /// The chunk-level health figures.
    pub fn health(&self) -> Health {
        let share = |a: u64, b: u64| if b > 0 { a as f64 / b as f64 } else { 0.0 };
        let nonempty = self.frames - self.empty_frames;
        Health {
            samples: self.samples,
            padded_step_share: if self.steps > 0 {
                1.0 - share(self.valid_steps, self.steps)
            } else {
                0.0
            },
            joint_count_histogram: self.histogram.clone(),
            point_cloud_coverage: share(self.with_clouds, self.samples),
            empty_frame_share: share(self.empty_frames, self.frames),
            point_fill: if nonempty > 0 {
                self.fill / nonempty as f64
            } else {
                0.0
            },
            instruction_coverage: share(self.with_instruction, self.samples),
            instructions: self.instructions.len() as u64,
            non_finite: self.non_finite,
        }
    }
}

/// One shard of a dataset whose clouds have `points` points per frame.
pub(super) struct ShardFile<'a> {
    pub reader: &'a ShardReader,
    pub points: usize,
}

/// Reads every row group of `files` in parallel and gathers values (exact for the streams of
/// [`ExactPlan`] with `limit` and `budget`, else sketched) and health counters.
pub(super) fn tally(files: &[ShardFile<'_>], limit: u64, budget: u64) -> Result<Tally, StatsError> {
    let groups = row_groups(files);
    let plan = ExactPlan::of(&groups, limit, budget)?;
    // Windows of row groups: decoded in parallel, merged in order, so that at most one window's values are
    // held twice.
    let window = rayon::current_num_threads().max(1) * 2;
    let mut total = Tally::default();
    for chunk in groups.chunks(window) {
        let parts: Vec<Tally> = chunk
            .par_iter()
            .map(|&(f, g)| row_group(f.reader, g, f.points))
            .collect::<Result<_, _>>()?;
        for part in parts {
            total.merge(part, &plan, limit);
        }
    }
    Ok(total)
}

pub(super) fn row_group(
    reader: &ShardReader,
    index: usize,
    points: usize,
) -> Result<Tally, StatsError> {
    let batch = reader.read_row_group(index, Some(&COLUMNS))?;
    let view = SampleView::new(&batch, reader.path());
    let embodiment = view.primitive::<UInt16Type>(columns::EMBODIMENT_ID)?;
    let joints = view.tags(columns::JOINT_INDEX)?;
    let state = view.list::<arrow_array::types::Float32Type>(columns::STATE)?;
    let actions = view.actions()?;
    let masks = view.action_mask()?;
    let counts = view.point_counts()?;
    let instructions = view.strings(columns::INSTRUCTION)?;
    let mut t = Tally::default();
    for i in 0..view.rows() {
        let e = embodiment.value(i);
        let index = joints.row(i);
        let (state, actions, mask) = (state.row(i), actions.row(i), &masks[i]);
        let horizon = mask.len();
        t.samples += 1;
        *t.histogram.entry(index.len() as u16).or_default() += 1;
        t.steps += (horizon * index.len()) as u64;
        t.valid_steps += (mask.iter().filter(|&&m| m).count() * index.len()) as u64;
        t.non_finite += state
            .iter()
            .chain(actions)
            .filter(|v| !v.is_finite())
            .count() as u64;
        for (k, &j) in index.iter().enumerate() {
            let v = t.joints.entry((e, j)).or_default();
            if let Some(&p) = state.get(k).filter(|p| p.is_finite()) {
                v.position.values.push(p);
            }
            let Some(trajectory) = actions.get(k * horizon..(k + 1) * horizon) else {
                continue;
            };
            for (s, (&a, &valid)) in trajectory.iter().zip(mask).enumerate() {
                if !valid {
                    continue;
                }
                if a.is_finite() {
                    v.action.values.push(a);
                }
                // Masks are a valid prefix, so the step before a valid step is valid too.
                if s > 0 {
                    let d = a - trajectory[s - 1];
                    if d.is_finite() {
                        v.delta.values.push(d);
                    }
                }
            }
        }
        if let Some(c) = counts.row(i) {
            t.with_clouds += 1;
            t.frames += c.len() as u64;
            for &n in c {
                if n == 0 {
                    t.empty_frames += 1;
                } else {
                    t.fill += f64::from(n) / points.max(1) as f64;
                }
            }
        }
        if let Some(text) = &instructions[i] {
            t.with_instruction += 1;
            if !text.is_empty() && !t.instructions.contains(text) {
                t.instructions.insert(text.clone());
            }
        }
    }
    Ok(t)
}

/// Exact summary of `values` (reordered in place): None when there are none.
pub(super) fn summarize(values: &mut [f32]) -> Option<Summary> {
    let n = values.len();
    if n == 0 {
        return None;
    }
    let (mut min, mut max, mut sum) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
    for &v in values.iter() {
        let v = f64::from(v);
        min = min.min(v);
        max = max.max(v);
        sum += v;
    }
    let mean = sum / n as f64;
    let std = if n > 1 {
        let ss: f64 = values.iter().map(|&v| (f64::from(v) - mean).powi(2)).sum();
        (ss / (n - 1) as f64).sqrt()
    } else {
        0.0
    };
    Some(Summary {
        count: n as u64,
        min,
        max,
        mean,
        std,
        q01: quantile(values, 0.01),
        q50: quantile(values, 0.5),
        q99: quantile(values, 0.99),
        sketched: false,
    })
}

/// The `q` quantile with linear interpolation between order statistics (numpy's default), by selection.
fn quantile(values: &mut [f32], q: f64) -> f64 {
    let pos = q * (values.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let frac = pos - lo as f64;
    let (_, &mut below, above) = values.select_nth_unstable_by(lo, f32::total_cmp);
    let below = f64::from(below);
    if frac == 0.0 || above.is_empty() {
        return below;
    }
    let next = above.iter().copied().fold(f32::INFINITY, f32::min);
    below + (f64::from(next) - below) * frac
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sorted_quantile(v: &[f64], q: f64) -> f64 {
        let pos = q * (v.len() - 1) as f64;
        let lo = pos.floor() as usize;
        let hi = pos.ceil() as usize;
        v[lo] + (v[hi] - v[lo]) * (pos - lo as f64)
    }

    #[test]
    fn the_plan_keeps_the_shortest_streams_exact_within_the_limit_and_the_budget() {
        let mut lengths = BTreeMap::new();
        lengths.insert((1, 0), [10, 600, 600]);
        lengths.insert((1, 1), [10, 300, 2_000]);
        // Budget 1,000: 10 + 10 + 300 + 600 = 920 fit, shortest first; the second 600 and 2,000 do not.
        let plan = ExactPlan::new(&lengths, 1_000, 1_000);
        let exact = |k: (u16, u16), kind| !plan.sketched(k, kind);
        assert!(exact((1, 0), POSITION) && exact((1, 1), POSITION) && exact((1, 1), ACTION));
        // Of the two streams of 600, the first in (embodiment, joint, kind) order is kept.
        assert!(exact((1, 0), ACTION) && !exact((1, 0), DELTA));
        assert!(!exact((1, 1), DELTA));
        // The per-stream limit applies on its own: 2,000 > 1,500 even with room in the budget.
        let plan = ExactPlan::new(&lengths, 1_500, 1 << 40);
        assert!(plan.sketched((1, 1), DELTA) && !plan.sketched((1, 0), DELTA));
    }

    #[test]
    fn quantiles_by_selection_match_the_sorted_definition() {
        for n in [1usize, 2, 3, 10, 101, 1000] {
            let values: Vec<f32> = (0..n)
                .map(|i| ((i * 7919) % 1009) as f32 * 0.01 - 3.0)
                .collect();
            let mut sorted: Vec<f64> = values.iter().map(|&v| f64::from(v)).collect();
            sorted.sort_by(f64::total_cmp);
            let mut work = values.clone();
            let s = summarize(&mut work).unwrap();
            assert_eq!(s.count as usize, n);
            assert_eq!(s.min, sorted[0]);
            assert_eq!(s.max, sorted[n - 1]);
            for (got, q) in [(s.q01, 0.01), (s.q50, 0.5), (s.q99, 0.99)] {
                let want = sorted_quantile(&sorted, q);
                assert!((got - want).abs() < 1e-12, "n {n} q {q}: {got} vs {want}");
            }
        }
        assert!(summarize(&mut []).is_none());
    }
}
