//! Detection and scanning: which format a file or directory holds, and the loadable units under an input.

use std::path::{Path, PathBuf};

use super::hand_model::Side;
use super::{HumanFormat, HumanOptions};
use crate::sources::SourceError;

/// One loadable unit: a file or directory of one format.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Unit {
    pub(super) format: HumanFormat,
    pub(super) path: PathBuf,
    pub(super) id: String,
    /// HOI4D: the root and the hand (one unit per sequence and hand).
    pub(super) hoi4d: Option<(PathBuf, Side)>,
}

pub(super) fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default()
}

/// Detects the format of a file from its name.
pub fn detect_file(path: &Path) -> Option<HumanFormat> {
    if super::adt::is_skeleton_file(&file_name(path)) {
        return Some(HumanFormat::Adt);
    }
    let name = file_name(path).to_lowercase();
    if name.ends_with(".mano.npy") {
        Some(HumanFormat::Arctic)
    } else if name.ends_with(".timestamps.npy") {
        None
    } else if name.ends_with(".npz") {
        Some(if name.starts_with("labels_") {
            HumanFormat::Dexycb
        } else {
            HumanFormat::ManoNpz
        })
    } else if name.ends_with(".npy") {
        Some(HumanFormat::KeypointsNpy)
    } else if name.ends_with(".csv") {
        Some(HumanFormat::Aria)
    } else if name.ends_with(".json") {
        Some(HumanFormat::Egoexo4d)
    } else {
        None
    }
}

pub(super) fn sorted_entries(dir: &Path) -> Result<Vec<PathBuf>, SourceError> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(SourceError::io(dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    v.sort();
    Ok(v)
}

/// Detects the format of a directory that is itself one unit.
pub fn detect_dir(dir: &Path) -> Option<HumanFormat> {
    if dir.join("handpose").is_dir() {
        return Some(HumanFormat::Hoi4d);
    }
    let entries = sorted_entries(dir).ok()?;
    if entries
        .iter()
        .any(|p| p.is_file() && super::adt::is_skeleton_file(&file_name(p)))
    {
        return Some(HumanFormat::Adt);
    }
    if entries.iter().any(|p| {
        p.is_file() && file_name(p).starts_with("labels_") && file_name(p).ends_with(".npz")
    }) {
        return Some(HumanFormat::Dexycb);
    }
    if entries
        .iter()
        .any(|p| p.is_dir() && frame_number(p, "frame_").is_some() && is_dexcap_frame(p))
    {
        return Some(HumanFormat::Dexcap);
    }
    None
}

fn is_dexcap_frame(p: &Path) -> bool {
    [
        "depth_image.png",
        "right_hand_joint.txt",
        "left_hand_joint.txt",
    ]
    .iter()
    .any(|f| p.join(f).is_file())
}

/// The number in `<prefix><N>` (a file stem or directory name).
pub(super) fn frame_number(p: &Path, prefix: &str) -> Option<usize> {
    let name = file_name(p);
    let stem = name.split('.').next()?;
    stem.strip_prefix(prefix)?.parse().ok()
}

/// Names that appear beside real inputs and are not inputs (skipped while walking directories).
fn is_companion_file(path: &Path) -> bool {
    let name = file_name(path).to_lowercase();
    name == "summary.json" || name.starts_with("wrist_and_palm_poses") || name.starts_with('.')
}

/// Finds the units under `path` (recursing through plain directories).
pub(super) fn scan(
    input: &Path,
    path: &Path,
    options: &HumanOptions,
    units: &mut Vec<Unit>,
) -> Result<(), SourceError> {
    let rel_id = |p: &Path| -> String {
        let rel = p
            .strip_prefix(input)
            .ok()
            .filter(|r| !r.as_os_str().is_empty());
        let name = rel
            .map(|r| r.to_string_lossy().to_string())
            .unwrap_or_else(|| file_name(p));
        name.trim_end_matches(".mano.npy")
            .trim_end_matches(".npz")
            .trim_end_matches(".npy")
            .trim_end_matches(".csv")
            .trim_end_matches(".json")
            .replace('\\', "/")
    };
    let wanted = |f: HumanFormat| options.format.is_none_or(|o| o == f);
    if path.is_file() {
        let format = match options.format {
            Some(f) if path == input => Some(f),
            _ => detect_file(path).filter(|f| wanted(*f)),
        };
        match format {
            Some(HumanFormat::Dexycb) => {
                let dir = path.parent().unwrap_or(Path::new("."));
                if !units.iter().any(|u| u.path == dir) {
                    units.push(Unit {
                        format: HumanFormat::Dexycb,
                        path: dir.to_path_buf(),
                        id: file_name(dir),
                        hoi4d: None,
                    });
                }
            }
            Some(HumanFormat::Hoi4d | HumanFormat::Dexcap) => {
                return Err(SourceError::format(
                    path,
                    "hoi4d and dexcap inputs are directories (a HOI4D root, a DexCap recording)",
                ));
            }
            Some(format) => units.push(Unit {
                format,
                path: path.to_path_buf(),
                id: rel_id(path),
                hoi4d: None,
            }),
            None => {}
        }
        return Ok(());
    }
    if !path.is_dir() {
        return Err(SourceError::format(path, "no such file or directory"));
    }
    let detected = detect_dir(path);
    match detected.filter(|f| wanted(*f)) {
        Some(HumanFormat::Hoi4d) => return scan_hoi4d(path, options, units),
        Some(format @ (HumanFormat::Dexycb | HumanFormat::Dexcap)) => {
            units.push(Unit {
                format,
                path: path.to_path_buf(),
                id: if path == input {
                    file_name(path)
                } else {
                    rel_id(path)
                },
                hoi4d: None,
            });
            return Ok(());
        }
        Some(HumanFormat::Adt) => {
            let dir_id = if path == input {
                file_name(path)
            } else {
                rel_id(path)
            };
            for f in sorted_entries(path)? {
                let name = file_name(&f);
                if f.is_file() && super::adt::is_skeleton_file(&name) {
                    units.push(Unit {
                        format: HumanFormat::Adt,
                        id: format!("{dir_id}/{}", name.trim_end_matches(".json")),
                        path: f,
                        hoi4d: None,
                    });
                }
            }
            return Ok(());
        }
        _ => {}
    }
    for entry in sorted_entries(path)? {
        if entry.is_file() && is_companion_file(&entry) {
            continue;
        }
        scan(input, &entry, options, units)?;
    }
    Ok(())
}

/// Every `handpose/refinehandpose_{right,left}/<sequence>/` directory with pickles under a HOI4D root.
fn scan_hoi4d(
    root: &Path,
    options: &HumanOptions,
    units: &mut Vec<Unit>,
) -> Result<(), SourceError> {
    for side in Side::BOTH {
        if !options.hands.contains(&side) {
            continue;
        }
        let hand_root = root
            .join("handpose")
            .join(format!("refinehandpose_{}", side.as_str()));
        if !hand_root.is_dir() {
            continue;
        }
        let mut stack = vec![hand_root.clone()];
        let mut found = Vec::new();
        while let Some(d) = stack.pop() {
            let entries = sorted_entries(&d)?;
            if entries.iter().any(|p| file_name(p).ends_with(".pickle")) {
                found.push(d.clone());
            }
            stack.extend(entries.into_iter().filter(|p| p.is_dir()));
        }
        found.sort();
        for dir in found {
            let sequence = dir
                .strip_prefix(&hand_root)
                .map(|r| r.to_string_lossy().replace('\\', "/"))
                .unwrap_or_default();
            units.push(Unit {
                format: HumanFormat::Hoi4d,
                path: dir,
                id: sequence,
                hoi4d: Some((root.to_path_buf(), side)),
            });
        }
    }
    Ok(())
}
#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn files_are_detected_by_name() {
        assert_eq!(
            detect_file(Path::new("a/box_grab_01.mano.npy")),
            Some(HumanFormat::Arctic)
        );
        assert_eq!(
            detect_file(Path::new("labels_000001.npz")),
            Some(HumanFormat::Dexycb)
        );
        assert_eq!(detect_file(Path::new("x.timestamps.npy")), None);
        assert_eq!(
            detect_file(Path::new("hand_tracking_results.csv")),
            Some(HumanFormat::Aria)
        );
    }
}
