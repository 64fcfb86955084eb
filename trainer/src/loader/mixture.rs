//! Mixture weights: how the samples of an epoch are drawn from the datasets.
//!
//! - [`Weighting::Natural`] with temperature 1 (the default): every dataset's row groups are pooled into one
//!   stream, so an epoch is exactly one pass over every sample of every dataset.
//! - Otherwise the samples are split into streams (one per dataset, or per (dataset, domain) or (dataset,
//!   embodiment) for group weights), each with a target probability; each epoch position draws its stream
//!   independently (a counter-based draw from the seed, the epoch and the position), and each stream serves
//!   its own shuffled order, starting a fresh shuffle of itself when it runs out (up-sampling).
//!
//! Probabilities: explicit dataset weights `w_d` give `p_d = w_d / sum w`; without weights,
//! `p_d ∝ n_d^(1/temperature)` (temperature 1 = proportional to size, larger = flatter, the multi-dataset
//! practice); group weights `w_g` give each group `w_g / sum w` and split it among the group's streams by
//! `n^(1/temperature)`.

use std::collections::BTreeMap;
use std::sync::Arc;

use satdata_format::shard::{SampleView, columns};

use super::episodes::{EpisodeFilter, row_group_episodes};
use super::error::LoaderError;
use super::inputs::OpenDataset;

/// How datasets are weighted.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum Weighting {
    /// By size (with the temperature); with temperature 1 an epoch is one exact pass over everything.
    #[default]
    Natural,
    /// One weight per dataset, in input order (overrides weights from a mixture file).
    Datasets(Vec<f64>),
    /// Weights per domain name (`human`, `robot`, `sim`); every domain present needs one (0 leaves it out).
    Domains(BTreeMap<String, f64>),
    /// Weights per embodiment name; every embodiment present needs one (0 leaves it out).
    Embodiments(BTreeMap<String, f64>),
}

/// A row group, or the rows of it that belong to one stream.
#[derive(Debug, Clone)]
pub struct Block {
    /// Dataset index.
    pub dataset: u16,
    /// Index into the dataset's usable shards.
    pub shard: u32,
    /// Row group in the shard.
    pub group: u32,
    /// Rows of the row group this block uses (`None` = all of them, in order).
    pub subset: Option<Arc<[u32]>>,
    /// Number of rows used.
    pub rows: u32,
}

/// A sequence of blocks with a target probability.
#[derive(Debug, Clone)]
pub struct Stream {
    /// Name for reports (`DATASET` or `DATASET:group`).
    pub name: String,
    /// Blocks in storage order.
    pub blocks: Vec<Block>,
    /// Samples.
    pub rows: u64,
    /// Target probability.
    pub probability: f64,
}

/// Builds the streams of `datasets` under `weighting` and `temperature`; `pooled` is true when there is one
/// stream that holds everything exactly once.
pub fn streams(
    datasets: &[OpenDataset],
    weighting: &Weighting,
    temperature: f64,
    episodes: Option<&EpisodeFilter>,
) -> Result<(Vec<Stream>, bool), LoaderError> {
    if !(temperature.is_finite() && temperature > 0.0) {
        return Err(LoaderError::InvalidOption {
            option: "temperature",
            value: temperature.to_string(),
            expected: "a finite number > 0".to_string(),
        });
    }
    let whole = |d: usize, ds: &OpenDataset| -> Vec<Block> {
        ds.shards
            .iter()
            .enumerate()
            .flat_map(|(s, (_, sh))| {
                sh.row_groups
                    .iter()
                    .enumerate()
                    .map(move |(g, &rows)| Block {
                        dataset: d as u16,
                        shard: s as u32,
                        group: g as u32,
                        subset: None,
                        rows: rows as u32,
                    })
            })
            .filter(|b| b.rows > 0)
            .collect::<Vec<Block>>()
    };
    // Every dataset's row groups, cut to the episodes the filter keeps.
    let mut base: Vec<Vec<Block>> = Vec::with_capacity(datasets.len());
    for (d, ds) in datasets.iter().enumerate() {
        let blocks = whole(d, ds);
        let Some(filter) = episodes else {
            base.push(blocks);
            continue;
        };
        let mut kept = Vec::with_capacity(blocks.len());
        for b in blocks {
            let ids = row_group_episodes(ds, b.shard as usize, b.group as usize)?;
            let rows: Vec<u32> = ids
                .iter()
                .enumerate()
                .filter(|(_, e)| filter.keeps(d, e.as_deref().unwrap_or_default()))
                .map(|(i, _)| i as u32)
                .collect();
            if rows.len() == ids.len() {
                kept.push(b);
            } else if !rows.is_empty() {
                kept.push(Block {
                    rows: rows.len() as u32,
                    subset: Some(Arc::from(rows.as_slice())),
                    ..b
                });
            }
        }
        base.push(kept);
    }
    let tempered = |n: u64| (n as f64).powf(1.0 / temperature);
    let file_weights: Option<Vec<f64>> = datasets.iter().map(|d| d.weight).collect();
    let explicit = match weighting {
        Weighting::Datasets(w) => Some(w.clone()),
        Weighting::Natural => file_weights.filter(|_| datasets.iter().any(|d| d.weight.is_some())),
        _ => None,
    };
    if matches!(weighting, Weighting::Natural)
        && datasets.iter().any(|d| d.weight.is_some())
        && explicit.is_none()
    {
        return Err(LoaderError::InvalidOption {
            option: "weights",
            value: "a mixture file with weights for only some datasets".to_string(),
            expected: "a weight for every dataset or for none".to_string(),
        });
    }
    let mut out = Vec::new();
    match weighting {
        Weighting::Natural if explicit.is_none() && temperature == 1.0 => {
            let blocks: Vec<Block> = base.iter().flatten().cloned().collect();
            let rows = blocks.iter().map(|b| u64::from(b.rows)).sum();
            out.push(Stream {
                name: "all".to_string(),
                blocks,
                rows,
                probability: 1.0,
            });
            return finish(out, true);
        }
        Weighting::Natural | Weighting::Datasets(_) => {
            if let Some(w) = &explicit
                && w.len() != datasets.len()
            {
                return Err(LoaderError::InvalidOption {
                    option: "weights",
                    value: format!("{} weights", w.len()),
                    expected: format!("one per dataset ({})", datasets.len()),
                });
            }
            for (d, ds) in datasets.iter().enumerate() {
                let blocks = base[d].clone();
                let rows = blocks.iter().map(|b| u64::from(b.rows)).sum();
                let p = match &explicit {
                    Some(w) => {
                        let w = w[d];
                        if !(w.is_finite() && w >= 0.0) {
                            return Err(LoaderError::InvalidOption {
                                option: "weights",
                                value: w.to_string(),
                                expected: "finite numbers >= 0".to_string(),
                            });
                        }
                        w
                    }
                    None => tempered(rows),
                };
                out.push(Stream {
                    name: ds.dir.display().to_string(),
                    blocks,
                    rows,
                    probability: p,
                });
            }
        }
        Weighting::Domains(w) | Weighting::Embodiments(w) => {
            let by_domain = matches!(weighting, Weighting::Domains(_));
            // (group name, dataset) -> blocks
            let mut groups: BTreeMap<(String, usize), Vec<Block>> = BTreeMap::new();
            for (d, ds) in datasets.iter().enumerate() {
                for b in base[d].iter().cloned() {
                    let reader = &ds.shards[b.shard as usize].1.reader;
                    let cols: &[&str] = if by_domain {
                        &[columns::DOMAIN]
                    } else {
                        &[columns::EMBODIMENT]
                    };
                    let batch = reader.read_row_group(b.group as usize, Some(cols))?;
                    let view = SampleView::new(&batch, reader.path());
                    let keys = view.strings(cols[0])?;
                    let mut rows: BTreeMap<String, Vec<u32>> = BTreeMap::new();
                    for (i, k) in keys.into_iter().enumerate() {
                        if b.subset
                            .as_ref()
                            .is_some_and(|s| s.binary_search(&(i as u32)).is_err())
                        {
                            continue;
                        }
                        rows.entry(k.unwrap_or_default())
                            .or_default()
                            .push(i as u32);
                    }
                    let single = rows.len() == 1 && b.subset.is_none();
                    for (k, r) in rows {
                        groups.entry((k, d)).or_default().push(Block {
                            subset: (!single).then(|| Arc::from(r.as_slice())),
                            rows: r.len() as u32,
                            ..b.clone()
                        });
                    }
                }
            }
            let what = if by_domain { "domain" } else { "embodiment" };
            for name in w.keys() {
                if !groups.keys().any(|(g, _)| g == name) {
                    return Err(LoaderError::InvalidOption {
                        option: "weights",
                        value: format!("{what} `{name}`"),
                        expected: format!("a {what} the datasets hold"),
                    });
                }
            }
            let mut group_mass: BTreeMap<&str, f64> = BTreeMap::new();
            for ((g, _), blocks) in &groups {
                let rows: u64 = blocks.iter().map(|b| u64::from(b.rows)).sum();
                *group_mass.entry(g.as_str()).or_default() += tempered(rows);
            }
            for ((g, d), blocks) in groups.iter() {
                let weight = *w.get(g).ok_or_else(|| LoaderError::InvalidOption {
                    option: "weights",
                    value: format!(
                        "no weight for {what} `{g}` (in {})",
                        datasets[*d].dir.display()
                    ),
                    expected: format!("a weight for every {what} present (0 leaves it out)"),
                })?;
                if !(weight.is_finite() && weight >= 0.0) {
                    return Err(LoaderError::InvalidOption {
                        option: "weights",
                        value: weight.to_string(),
                        expected: "finite numbers >= 0".to_string(),
                    });
                }
                let rows: u64 = blocks.iter().map(|b| u64::from(b.rows)).sum();
                out.push(Stream {
                    name: format!("{}:{g}", datasets[*d].dir.display()),
                    blocks: blocks.clone(),
                    rows,
                    probability: weight * tempered(rows) / group_mass[g.as_str()],
                });
            }
        }
    }
    out.retain(|s| s.probability > 0.0 && s.rows > 0);
    finish(out, false)
}

fn finish(mut out: Vec<Stream>, pooled: bool) -> Result<(Vec<Stream>, bool), LoaderError> {
    let total: f64 = out.iter().map(|s| s.probability).sum();
    if out.is_empty() || out.iter().all(|s| s.rows == 0) || total.is_nan() || total <= 0.0 {
        return Err(LoaderError::Empty {
            message: "no stream with samples and a positive weight".to_string(),
        });
    }
    for s in &mut out {
        s.probability /= total;
    }
    Ok((out, pooled))
}

/// Draws the stream of each epoch position from the target probabilities.
#[derive(Debug, Clone)]
pub struct Chooser {
    cumulative: Vec<f64>,
}

impl Chooser {
    /// From stream probabilities (summing to 1).
    pub fn new(streams: &[Stream]) -> Chooser {
        let mut acc = 0.0;
        let mut cumulative: Vec<f64> = streams
            .iter()
            .map(|s| {
                acc += s.probability;
                acc
            })
            .collect();
        if let Some(last) = cumulative.last_mut() {
            *last = f64::INFINITY;
        }
        Chooser { cumulative }
    }

    /// The stream of position `pos` of epoch `epoch`.
    #[inline]
    pub fn choose(&self, seed: u64, epoch: u64, pos: u64) -> usize {
        if self.cumulative.len() <= 1 {
            return 0;
        }
        let u = super::rng::unit(super::rng::hash(&[seed, epoch, pos, 0x6d69_7874]));
        self.cumulative
            .partition_point(|&c| c <= u)
            .min(self.cumulative.len() - 1)
    }
}
