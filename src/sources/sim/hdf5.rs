//! Minari and D4RL HDF5 files (the `hdf5` feature: the HDF5 C library through the `hdf5-metno` bindings).
//!
//! Two layouts are read:
//! - Minari (`DATASET/data/main_data.hdf5`): one group `episode_K` per episode with `observations`
//!   (T + 1 rows: the final observation is included), `actions` (T), `rewards`, `terminations`,
//!   `truncations` (T) and a group `infos` (per-step values, T or T + 1 rows). This is how the Adroit
//!   `D4RL/{door,hammer,pen,relocate}/{human,expert,cloned}-v2` sets are published.
//! - D4RL (`door-human-v1.hdf5`): flat arrays over all steps (`observations`, `actions`, `rewards`,
//!   `terminals`, `timeouts`, `infos/goal_achieved`); an episode ends at a step whose `terminals` or
//!   `timeouts` is set.
//!
//! The success signal of an episode is the per-step `infos/success` (Minari Adroit) or
//! `infos/goal_achieved` (D4RL); see [`SuccessRule`].

use std::ops::Range;
use std::path::{Path, PathBuf};

use hdf5::{Dataset, File, Group};

/// An error reading an HDF5 file: names the file, the dataset key and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: {key}: {message}")]
pub struct Hdf5Error {
    /// The file.
    pub file: PathBuf,
    /// The group or dataset path inside it.
    pub key: String,
    /// What was found and what was expected.
    pub message: String,
}

/// How the file lays out its episodes.
#[derive(Debug, Clone, PartialEq)]
pub enum Layout {
    /// Minari: one group per episode (group names in episode order).
    Minari(Vec<String>),
    /// D4RL: flat arrays, episodes as row ranges.
    D4rl(Vec<Range<usize>>),
}

/// What listing learns about one episode.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeSummary {
    /// Group name (Minari) or `episode_K` (D4RL).
    pub name: String,
    /// Steps (actions).
    pub steps: usize,
    /// Steps whose success signal is set, when the file has one.
    pub success_steps: Option<usize>,
    /// Sum of rewards.
    pub episode_return: f64,
}

/// One episode's arrays (row-major, f64).
#[derive(Debug, Clone, PartialEq)]
pub struct Hdf5Episode {
    /// Observations: the first `steps` rows (the observation each action was taken in), `obs_width` wide.
    pub observations: Vec<f64>,
    /// Columns of `observations`.
    pub obs_width: usize,
    /// Actions, `steps` x `action_width`.
    pub actions: Vec<f64>,
    /// Columns of `actions`.
    pub action_width: usize,
    /// Rewards per step.
    pub rewards: Vec<f64>,
}

/// An open Minari or D4RL file.
pub struct Hdf5Store {
    path: PathBuf,
    file: File,
    /// The episode layout.
    pub layout: Layout,
    /// The Minari dataset id, when the file or its metadata.json names it.
    pub dataset_id: Option<String>,
}

fn err(path: &Path, key: &str, message: impl Into<String>) -> Hdf5Error {
    Hdf5Error {
        file: path.to_path_buf(),
        key: key.to_string(),
        message: message.into(),
    }
}

impl Hdf5Store {
    /// Opens `path`: a Minari dataset directory (with `data/main_data.hdf5`) or an HDF5 file.
    pub fn open(path: &Path) -> Result<Hdf5Store, Hdf5Error> {
        let file_path = if path.is_dir() {
            path.join("data").join("main_data.hdf5")
        } else {
            path.to_path_buf()
        };
        let file = File::open(&file_path)
            .map_err(|e| err(&file_path, "/", format!("cannot open as HDF5: {e}")))?;
        let mut dataset_id = read_string_attr(&file, "dataset_id");
        if dataset_id.is_none() {
            let meta = file_path.with_file_name("metadata.json");
            if let Ok(text) = std::fs::read_to_string(&meta)
                && let Ok(v) = serde_json::from_str::<serde_json::Value>(&text)
            {
                dataset_id = v
                    .get("dataset_id")
                    .and_then(|d| d.as_str())
                    .map(str::to_string);
            }
        }
        let names = file
            .member_names()
            .map_err(|e| err(&file_path, "/", e.to_string()))?;
        let mut groups: Vec<(u64, String)> = names
            .iter()
            .filter_map(|n| {
                n.strip_prefix("episode_")
                    .and_then(|k| k.parse::<u64>().ok())
                    .map(|k| (k, n.clone()))
            })
            .collect();
        let layout = if !groups.is_empty() {
            groups.sort();
            Layout::Minari(groups.into_iter().map(|(_, n)| n).collect())
        } else if names.iter().any(|n| n == "actions") && names.iter().any(|n| n == "observations")
        {
            Layout::D4rl(d4rl_episodes(&file, &file_path)?)
        } else {
            return Err(err(
                &file_path,
                "/",
                "neither Minari episode groups (episode_0, ...) nor D4RL arrays (observations, actions)",
            ));
        };
        Ok(Hdf5Store {
            path: file_path,
            file,
            layout,
            dataset_id,
        })
    }

    /// The HDF5 file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Number of episodes.
    pub fn len(&self) -> usize {
        match &self.layout {
            Layout::Minari(g) => g.len(),
            Layout::D4rl(r) => r.len(),
        }
    }

    /// True without episodes.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Summarises episode `k` (steps, success signal, return) without reading its observations.
    pub fn summary(&self, k: usize) -> Result<EpisodeSummary, Hdf5Error> {
        match &self.layout {
            Layout::Minari(groups) => {
                let name = &groups[k];
                let g = self.group(name)?;
                let actions = self.dataset_in(&g, name, "actions")?;
                let steps = actions.shape().first().copied().unwrap_or(0);
                let rewards = self.read_1d(&g, name, "rewards", None)?;
                let success = self.success_steps(&g, name, None)?;
                Ok(EpisodeSummary {
                    name: name.clone(),
                    steps,
                    success_steps: success,
                    episode_return: rewards.iter().sum(),
                })
            }
            Layout::D4rl(ranges) => {
                let r = ranges[k].clone();
                let root = self.root()?;
                let rewards = self.read_1d(&root, "", "rewards", Some(r.clone()))?;
                let success = self.success_steps(&root, "", Some(r.clone()))?;
                Ok(EpisodeSummary {
                    name: format!("episode_{k}"),
                    steps: r.len(),
                    success_steps: success,
                    episode_return: rewards.iter().sum(),
                })
            }
        }
    }

    /// Reads episode `k`.
    pub fn episode(&self, k: usize) -> Result<Hdf5Episode, Hdf5Error> {
        let (g, prefix, rows) = match &self.layout {
            Layout::Minari(groups) => (self.group(&groups[k])?, groups[k].clone(), None),
            Layout::D4rl(ranges) => (self.root()?, String::new(), Some(ranges[k].clone())),
        };
        let (actions, action_width, steps) = self.read_2d(&g, &prefix, "actions", rows.clone())?;
        let (mut observations, obs_width, obs_rows) =
            self.read_2d(&g, &prefix, "observations", rows.clone())?;
        // Minari stores T + 1 observations; D4RL one per step.
        if obs_rows != steps && obs_rows != steps + 1 {
            return Err(err(
                &self.path,
                &key(&prefix, "observations"),
                format!(
                    "{obs_rows} rows for {steps} actions: expected {steps} or {}",
                    steps + 1
                ),
            ));
        }
        observations.truncate(steps * obs_width);
        let rewards = self.read_1d(&g, &prefix, "rewards", rows)?;
        if rewards.len() != steps {
            return Err(err(
                &self.path,
                &key(&prefix, "rewards"),
                format!("{} rewards for {steps} actions", rewards.len()),
            ));
        }
        Ok(Hdf5Episode {
            observations,
            obs_width,
            actions,
            action_width,
            rewards,
        })
    }

    fn root(&self) -> Result<Group, Hdf5Error> {
        self.file
            .group("/")
            .map_err(|e| err(&self.path, "/", e.to_string()))
    }

    fn group(&self, name: &str) -> Result<Group, Hdf5Error> {
        self.file
            .group(name)
            .map_err(|e| err(&self.path, name, format!("missing group: {e}")))
    }

    fn dataset_in(&self, g: &Group, prefix: &str, name: &str) -> Result<Dataset, Hdf5Error> {
        if !g.link_exists(name) {
            return Err(err(&self.path, &key(prefix, name), "missing dataset"));
        }
        g.dataset(name)
            .map_err(|e| err(&self.path, &key(prefix, name), e.to_string()))
    }

    fn read_1d(
        &self,
        g: &Group,
        prefix: &str,
        name: &str,
        rows: Option<Range<usize>>,
    ) -> Result<Vec<f64>, Hdf5Error> {
        let ds = self.dataset_in(g, prefix, name)?;
        let k = key(prefix, name);
        let shape = ds.shape();
        let n = shape.first().copied().unwrap_or(0);
        if shape.len() != 1 && !(shape.len() == 2 && shape[1] == 1) {
            return Err(err(
                &self.path,
                &k,
                format!("shape {shape:?}, expected (steps,)"),
            ));
        }
        let wanted = rows.as_ref().map_or(n, |r| r.len());
        crate::limits::array_bytes(&self.path, &format!("{k} shape"), &[wanted], 8)
            .map_err(|e| err(&self.path, &k, e.message))?;
        let values = if is_bool(&ds) {
            read_bools(&ds, rows.clone(), n)
                .map_err(|e| err(&self.path, &k, e.to_string()))?
                .into_iter()
                .map(|b| f64::from(u8::from(b)))
                .collect()
        } else {
            match rows {
                Some(r) => ds
                    .read_slice_1d::<f64, _>(r)
                    .map(|a| a.iter().copied().collect()),
                None => ds.read_raw::<f64>(),
            }
            .map_err(|e| err(&self.path, &k, e.to_string()))?
        };
        Ok(values)
    }

    fn read_2d(
        &self,
        g: &Group,
        prefix: &str,
        name: &str,
        rows: Option<Range<usize>>,
    ) -> Result<(Vec<f64>, usize, usize), Hdf5Error> {
        let ds = self.dataset_in(g, prefix, name)?;
        let k = key(prefix, name);
        let shape = ds.shape();
        if shape.len() != 2 {
            return Err(err(
                &self.path,
                &k,
                format!(
                    "shape {shape:?}, expected (steps, columns) (dict observation spaces are not supported)"
                ),
            ));
        }
        let width = shape[1];
        let wanted = rows.as_ref().map_or(shape[0], |r| r.len());
        crate::limits::array_bytes(&self.path, &format!("{k} shape"), &[wanted, width], 8)
            .map_err(|e| err(&self.path, &k, e.message))?;
        let values: Vec<f64> = match &rows {
            Some(r) => ds
                .read_slice_2d::<f64, _>((r.clone(), ..))
                .map(|a| a.iter().copied().collect()),
            None => ds.read_raw::<f64>(),
        }
        .map_err(|e| err(&self.path, &k, e.to_string()))?;
        let n = values.len() / width.max(1);
        Ok((values, width, n))
    }

    /// Steps with the success signal set (`infos/success`, else `infos/goal_achieved`), None without one.
    fn success_steps(
        &self,
        g: &Group,
        prefix: &str,
        rows: Option<Range<usize>>,
    ) -> Result<Option<usize>, Hdf5Error> {
        if !g.link_exists("infos") {
            return Ok(None);
        }
        let infos = g
            .group("infos")
            .map_err(|e| err(&self.path, &key(prefix, "infos"), e.to_string()))?;
        let p = key(prefix, "infos");
        for name in ["success", "goal_achieved"] {
            if infos.link_exists(name) {
                let v = self.read_1d(&infos, &p, name, rows)?;
                return Ok(Some(v.iter().filter(|x| **x != 0.0).count()));
            }
        }
        Ok(None)
    }
}

fn key(prefix: &str, name: &str) -> String {
    if prefix.is_empty() {
        name.to_string()
    } else {
        format!("{prefix}/{name}")
    }
}

fn is_bool(ds: &Dataset) -> bool {
    ds.dtype()
        .and_then(|t| t.to_descriptor())
        .is_ok_and(|d| matches!(d, hdf5::types::TypeDescriptor::Boolean))
}

fn read_bools(
    ds: &Dataset,
    rows: Option<Range<usize>>,
    n: usize,
) -> Result<Vec<bool>, hdf5::Error> {
    let r = rows.unwrap_or(0..n);
    ds.read_slice_1d::<bool, _>(r)
        .map(|a| a.iter().copied().collect())
}

fn read_string_attr(file: &File, name: &str) -> Option<String> {
    let attr = file.attr(name).ok()?;
    if let Ok(s) = attr.read_scalar::<hdf5::types::VarLenUnicode>() {
        return Some(s.as_str().to_string());
    }
    attr.read_scalar::<hdf5::types::VarLenAscii>()
        .ok()
        .map(|s| s.as_str().to_string())
}

/// Episode row ranges of a D4RL file: each ends at a step with `terminals` or `timeouts` set; steps after
/// the last such step form a final episode.
fn d4rl_episodes(file: &File, path: &Path) -> Result<Vec<Range<usize>>, Hdf5Error> {
    let actions = file
        .dataset("actions")
        .map_err(|e| err(path, "actions", e.to_string()))?;
    let n = actions.shape().first().copied().unwrap_or(0);
    let mut ends = vec![false; n];
    let mut any = false;
    for name in ["terminals", "timeouts"] {
        if file.link_exists(name) {
            any = true;
            let ds = file
                .dataset(name)
                .map_err(|e| err(path, name, e.to_string()))?;
            let flags: Vec<f64> = if is_bool(&ds) {
                read_bools(&ds, None, n)
                    .map_err(|e| err(path, name, e.to_string()))?
                    .into_iter()
                    .map(|b| f64::from(u8::from(b)))
                    .collect()
            } else {
                ds.read_raw::<f64>()
                    .map_err(|e| err(path, name, e.to_string()))?
            };
            if flags.len() != n {
                return Err(err(
                    path,
                    name,
                    format!("{} steps, actions have {n}", flags.len()),
                ));
            }
            for (e, f) in ends.iter_mut().zip(flags) {
                *e |= f != 0.0;
            }
        }
    }
    if !any {
        return Err(err(
            path,
            "timeouts",
            "a D4RL file needs terminals or timeouts to split episodes",
        ));
    }
    let mut out = Vec::new();
    let mut start = 0;
    for (k, end) in ends.iter().enumerate() {
        if *end {
            out.push(start..k + 1);
            start = k + 1;
        }
    }
    if start < n {
        out.push(start..n);
    }
    Ok(out)
}
