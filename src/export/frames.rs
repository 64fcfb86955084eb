//! Per-frame episodes rebuilt from a dataset's samples.
//!
//! A sample anchored at frame `t` holds the joint state `q[t]`, the action chunk from `t` (its first step is
//! the action of frame `t`) and the observation clouds up to `t` (the last is frame `t`'s). So every anchor
//! gives one frame; with `stride` s only every s-th frame is an anchor, and the rebuilt episode runs at
//! `fps / s`. Segments (`#segK` ids) are episodes of their own.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use crate::codebook::{CodebookSnapshot, Embodiment};
use crate::pointcloud::PreparedCloud;
use crate::shard::{Dataset, SampleView};

use super::ExportError;

/// One rebuilt frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportFrame {
    /// Anchor frame in the segment.
    pub frame: u32,
    /// Anchor time (s, the episode's clock).
    pub time: f64,
    /// Joint state, one value per joint (codebook order).
    pub state: Vec<f32>,
    /// The action of this frame (first step of the chunk).
    pub action: Vec<f32>,
    /// The frame's cloud, when fresh.
    pub cloud: Option<Arc<PreparedCloud>>,
}

/// One rebuilt episode (or segment).
#[derive(Debug, Clone, PartialEq)]
pub struct ExportEpisode {
    /// Episode id as the dataset stores it.
    pub id: String,
    /// Codebook embodiment.
    pub embodiment: Embodiment,
    /// Joint names of the state and action vectors.
    pub joint_names: Vec<String>,
    /// Instruction.
    pub instruction: Option<String>,
    /// Frame rate of the rebuilt frames (dataset fps / stride).
    pub fps: f64,
    /// Frames in anchor order.
    pub frames: Vec<ExportFrame>,
}

/// Which episodes to export.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Selection {
    /// Only these episode ids (all when empty).
    pub episodes: Vec<String>,
    /// Only this embodiment.
    pub embodiment: Option<String>,
}

fn dataset_err(dir: &Path, message: impl Into<String>) -> ExportError {
    ExportError::Dataset {
        dataset: dir.to_path_buf(),
        message: message.into(),
    }
}

fn embodiment<'a>(
    dir: &Path,
    codebook: &'a CodebookSnapshot,
    id: u16,
) -> Result<&'a Embodiment, ExportError> {
    codebook
        .embodiment(id)
        .ok_or_else(|| dataset_err(dir, format!("manifest codebook has no embodiment {id}")))
}

/// Reads the selected episodes of `dataset`, in dataset order, frames in anchor order.
pub fn read_episodes(
    dataset: &Dataset,
    selection: &Selection,
    progress: &dyn super::Progress,
) -> Result<Vec<ExportEpisode>, ExportError> {
    let dir = dataset.dir.as_path();
    let params = &dataset.manifest.params;
    let t = params.horizon;
    let fps = params.fps / params.stride.max(1) as f64;
    let mut order: Vec<String> = Vec::new();
    let mut episodes: BTreeMap<String, ExportEpisode> = BTreeMap::new();
    let readers = dataset.readers()?;
    progress.start(readers.len() as u64);
    for r in &readers {
        for b in r.batches(None, 256)? {
            let b = b?;
            for s in SampleView::new(&b, r.path()).samples()? {
                let id = s.episode_id.to_string();
                if !selection.episodes.is_empty() && !selection.episodes.contains(&id) {
                    continue;
                }
                if selection
                    .embodiment
                    .as_deref()
                    .is_some_and(|e| e != &*s.embodiment)
                {
                    continue;
                }
                let d = s.state.len();
                if s.actions.len() != d * t || s.tokens.len() != d {
                    return Err(dataset_err(
                        dir,
                        format!(
                            "{}: episode {id}: {} actions and {} tokens for {d} joints x T = {t}",
                            r.path().display(),
                            s.actions.len(),
                            s.tokens.len()
                        ),
                    ));
                }
                let ep = match episodes.get_mut(&id) {
                    Some(e) => e,
                    None => {
                        let emb = embodiment(dir, &dataset.manifest.codebook, s.embodiment_id)?;
                        let joint_names = s
                            .tokens
                            .index
                            .iter()
                            .map(|&i| {
                                emb.joints.get(i as usize).map(|j| j.name.clone()).ok_or_else(|| {
                                    dataset_err(
                                        dir,
                                        format!(
                                            "episode {id}: joint index {i} is past embodiment `{}`'s {} joints",
                                            emb.name,
                                            emb.joints.len()
                                        ),
                                    )
                                })
                            })
                            .collect::<Result<Vec<_>, _>>()?;
                        order.push(id.clone());
                        episodes.entry(id.clone()).or_insert(ExportEpisode {
                            id: id.clone(),
                            embodiment: emb.clone(),
                            joint_names,
                            instruction: s.instruction.as_deref().map(str::to_string),
                            fps,
                            frames: Vec::new(),
                        })
                    }
                };
                if ep.joint_names.len() != d {
                    return Err(dataset_err(
                        dir,
                        format!("episode {id}: samples with different joint counts"),
                    ));
                }
                let cloud = s.clouds.as_ref().and_then(|c| c.last().cloned()).flatten();
                ep.frames.push(ExportFrame {
                    frame: s.start_frame,
                    time: s.start_time,
                    state: s.state.clone(),
                    action: (0..d).map(|j| s.actions[j * t]).collect(),
                    cloud,
                });
            }
        }
        progress.step();
    }
    for id in &selection.episodes {
        if !episodes.contains_key(id) {
            return Err(dataset_err(dir, format!("no episode `{id}`")));
        }
    }
    let mut out = Vec::with_capacity(order.len());
    for id in order {
        if let Some(mut e) = episodes.remove(&id) {
            e.frames.sort_by_key(|f| f.frame);
            out.push(e);
        }
    }
    Ok(out)
}
