//! Episode filters: serve only some episodes of the datasets (a held-out split), or leave some out.
//!
//! An episode is keyed by (dataset index in the loader's inputs, episode id without the `#segN` suffix that
//! ingest gives the gap-free segments of one recorded episode), so every segment of an episode falls on the
//! same side of a split. The filter is applied when the streams are built, from the `episode_id` column of
//! each row group (one read of that small column at open): a row group is kept whole, cut to the rows of
//! the kept episodes, or dropped. Every later step (shuffle, mixture, resume) sees only the kept rows.

use std::collections::BTreeSet;

use satdata_format::shard::{SampleView, columns};

use super::error::LoaderError;
use super::inputs::OpenDataset;

/// Which episodes the loader serves.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct EpisodeFilter {
    /// (dataset index, episode key) pairs, the key as [`episode_key`] gives it.
    pub episodes: BTreeSet<(usize, String)>,
    /// False: serve only these episodes; true: serve every episode but these.
    pub exclude: bool,
}

impl EpisodeFilter {
    /// Serve only `episodes`.
    pub fn include(episodes: BTreeSet<(usize, String)>) -> EpisodeFilter {
        EpisodeFilter {
            episodes,
            exclude: false,
        }
    }

    /// Serve everything but `episodes`.
    pub fn exclude(episodes: BTreeSet<(usize, String)>) -> EpisodeFilter {
        EpisodeFilter {
            episodes,
            exclude: true,
        }
    }

    /// True when rows of `episode_id` in dataset `dataset` are served.
    pub fn keeps(&self, dataset: usize, episode_id: &str) -> bool {
        let found = self
            .episodes
            .contains(&(dataset, episode_key(episode_id).to_string()));
        found != self.exclude
    }

    /// A stable text form (for the loader's fingerprint).
    pub fn canonical(&self) -> String {
        let mut s = String::from(if self.exclude { "exclude" } else { "include" });
        for (d, e) in &self.episodes {
            s.push_str(&format!("|{d}:{e}"));
        }
        s
    }
}

/// The episode an `episode_id` belongs to: the id without a `#segN` segment suffix.
pub fn episode_key(episode_id: &str) -> &str {
    match episode_id.rfind("#seg") {
        Some(i) => &episode_id[..i],
        None => episode_id,
    }
}

/// The `episode_id` of every row of row group `group` of shard `shard` of `ds`.
pub(crate) fn row_group_episodes(
    ds: &OpenDataset,
    shard: usize,
    group: usize,
) -> Result<Vec<Option<String>>, LoaderError> {
    let reader = &ds.shards[shard].1.reader;
    let batch = reader.read_row_group(group, Some(&[columns::EPISODE_ID]))?;
    Ok(SampleView::new(&batch, reader.path()).strings(columns::EPISODE_ID)?)
}

/// The episode keys of every dataset, in input order (reads only the `episode_id` column).
pub fn list_episodes(
    datasets: &[std::sync::Arc<OpenDataset>],
) -> Result<Vec<BTreeSet<String>>, LoaderError> {
    let mut out = Vec::with_capacity(datasets.len());
    for ds in datasets {
        let mut set = BTreeSet::new();
        for (s, (_, shard)) in ds.shards.iter().enumerate() {
            for g in 0..shard.row_groups.len() {
                for e in row_group_episodes(ds, s, g)? {
                    set.insert(episode_key(e.as_deref().unwrap_or_default()).to_string());
                }
            }
        }
        out.push(set);
    }
    Ok(out)
}
