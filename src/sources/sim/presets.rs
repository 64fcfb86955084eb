//! Benchmark presets: how one task's action columns become codebook joints.
//!
//! A preset is a TOML file (the built-in ones are `presets/sim/*.toml`, compiled in; `--preset FILE` reads
//! any other without recompiling). It names the embodiment, the instruction, one entry per action column
//! (the joint it drives and the unit conversion) and, per store format (`[zarr]` for DP3 / 3D ManiFlow
//! stores, `[hdf5]` for Minari / D4RL files), the control rate and which state columns are measured joint
//! positions. See `presets/sim/README.md` for the format.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::codebook::{Codebook, Embodiment};
use crate::episode::JointMatrix;
use crate::sources::SourceError;

include!(concat!(env!("OUT_DIR"), "/builtin_sim_presets.rs"));

/// How a stored action value becomes a joint position target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Unit {
    /// A normalized actuator command a in [-1, 1] (clipped, as the environments clip it), mapped onto the
    /// actuator's control range: lo + (a + 1) / 2 * (hi - lo).
    Normalized,
    /// Stored as is (already radians / metres, or a command the preset's notes explain).
    Raw,
    /// The joint's measured position one frame later (for controllers that integrate a velocity or
    /// end-effector command into the next joint target); the last frame holds its own position.
    NextState,
    /// A column that is not a joint command (Bi-DexHands' normalized base force / torque entries): read,
    /// and left out of the episode. Such a column names no joint.
    Dropped,
}

/// One action column.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActionColumn {
    /// Codebook joint name (in the preset's embodiment); empty for a `dropped` column.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub joint: String,
    /// Unit conversion.
    pub unit: Unit,
    /// Control range [lo, hi] of a `normalized` column.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range: Option<[f64; 2]>,
    /// What the column holds (free text; says what a `dropped` column was).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

impl ActionColumn {
    /// Whether the column becomes a joint of the episode.
    pub fn kept(&self) -> bool {
        self.unit != Unit::Dropped
    }
}

/// What a store format records for this task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FormatLayout {
    /// Control rate of the recorded steps (Hz): the episode's timestamps are k / rate_hz.
    pub rate_hz: f64,
    /// First state column of `state_joints`.
    #[serde(default)]
    pub state_offset: usize,
    /// Joints whose measured positions are state columns state_offset, state_offset + 1, ... Action joints
    /// not listed take their converted action as position; an empty list means positions = actions.
    #[serde(default)]
    pub state_joints: Vec<String>,
    /// Least state width (columns) the store must have; default state_offset + state_joints.len().
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state_width: Option<usize>,
}

/// A benchmark task preset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Preset {
    /// Preset name (`adroit_door`).
    pub name: String,
    /// Benchmark (`adroit`, `dexart`, `bidexhands`).
    pub benchmark: String,
    /// Task within the benchmark.
    pub task: String,
    /// Codebook embodiment.
    pub embodiment: String,
    /// Language instruction of every episode.
    pub instruction: String,
    /// Substrings of a store's name or a Minari dataset id that pick this preset when none is given.
    #[serde(default)]
    pub matches: Vec<String>,
    /// Where the facts come from and what is assumed.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub notes: String,
    /// One entry per action column, in column order.
    pub actions: Vec<ActionColumn>,
    /// Layout of DP3 / 3D ManiFlow zarr stores of this task.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub zarr: Option<FormatLayout>,
    /// Layout of Minari / D4RL HDF5 files of this task.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hdf5: Option<FormatLayout>,
}

/// Store formats a preset can describe.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// DP3 / 3D ManiFlow zarr v2 store.
    Zarr,
    /// Minari / D4RL HDF5 file.
    Hdf5,
}

impl Format {
    /// The preset section name.
    pub fn as_str(self) -> &'static str {
        match self {
            Format::Zarr => "zarr",
            Format::Hdf5 => "hdf5",
        }
    }
}

/// One episode's joint data after conversion (the kept columns, in preset action order).
#[derive(Debug, Clone, PartialEq)]
pub struct Converted {
    /// Measured (or, where unknown, commanded) joint positions.
    pub positions: JointMatrix,
    /// Commanded joint targets.
    pub actions: JointMatrix,
}

impl Preset {
    /// Parses a preset; `origin` names the file in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Preset, SourceError> {
        toml::from_str(text).map_err(|e| SourceError::format(origin, format!("preset: {e}")))
    }

    /// The codebook joints the kept action columns fill, in column order.
    pub fn joint_names(&self) -> Vec<String> {
        self.actions
            .iter()
            .filter(|a| a.kept())
            .map(|a| a.joint.clone())
            .collect()
    }

    /// Reads a preset file.
    pub fn from_file(path: &Path) -> Result<Preset, SourceError> {
        let text = std::fs::read_to_string(path).map_err(SourceError::io(path))?;
        Preset::parse(&text, &path.display().to_string())
    }

    /// All built-in presets, in name order.
    pub fn builtin_all() -> Result<Vec<Preset>, SourceError> {
        let mut all = BUILTIN_SIM_PRESETS
            .iter()
            .map(|(file, text)| Preset::parse(text, file))
            .collect::<Result<Vec<_>, _>>()?;
        all.sort_by(|a, b| a.name.cmp(&b.name));
        Ok(all)
    }

    /// A built-in preset by name.
    pub fn builtin(name: &str) -> Result<Preset, SourceError> {
        let all = Preset::builtin_all()?;
        let names: Vec<&str> = all.iter().map(|p| p.name.as_str()).collect();
        let known = names.join(", ");
        all.iter().find(|p| p.name == name).cloned().ok_or_else(|| {
            SourceError::Config(format!(
                "no built-in preset `{name}` (built-in: {known}); or pass a preset file"
            ))
        })
    }

    /// A preset by built-in name, or from a file when `name_or_path` is an existing path or ends in .toml.
    pub fn resolve(name_or_path: &str) -> Result<Preset, SourceError> {
        let p = Path::new(name_or_path);
        if p.is_file() || name_or_path.ends_with(".toml") {
            Preset::from_file(p)
        } else {
            Preset::builtin(name_or_path)
        }
    }

    /// The built-in preset whose `matches` occur in `store_name` (the longest match wins).
    pub fn detect(store_name: &str) -> Result<Preset, SourceError> {
        let all = Preset::builtin_all()?;
        let mut best: Vec<(usize, &Preset)> = Vec::new();
        for p in &all {
            if let Some(len) = p
                .matches
                .iter()
                .filter(|m| store_name.contains(m.as_str()))
                .map(|m| m.len())
                .max()
            {
                best.push((len, p));
            }
        }
        best.sort_by_key(|b| std::cmp::Reverse(b.0));
        match best.as_slice() {
            [] => Err(SourceError::Config(format!(
                "no built-in preset matches `{store_name}`: set `SimOptions.preset` to a preset name or file (built-in: {})",
                all.iter()
                    .map(|p| p.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ))),
            [(l, p), (l2, q), ..] if l == l2 => Err(SourceError::Config(format!(
                "`{store_name}` matches both presets `{}` and `{}`: set `SimOptions.preset`",
                p.name, q.name
            ))),
            [(_, p), ..] => Ok((*p).clone()),
        }
    }

    /// Number of stored action columns (dropped ones included; the episode's D_a is
    /// `joint_names().len()`).
    pub fn width(&self) -> usize {
        self.actions.len()
    }

    /// The layout for `format`, or an error naming the preset.
    pub fn layout(&self, format: Format) -> Result<&FormatLayout, SourceError> {
        match format {
            Format::Zarr => self.zarr.as_ref(),
            Format::Hdf5 => self.hdf5.as_ref(),
        }
        .ok_or_else(|| {
            SourceError::Config(format!(
                "preset `{}` has no [{}] section: it does not describe {} stores of this task",
                self.name,
                format.as_str(),
                format.as_str()
            ))
        })
    }

    /// Checks the preset against the codebook; every error names the preset and the entry.
    pub fn validate<'a>(&self, codebook: &'a Codebook) -> Result<&'a Embodiment, SourceError> {
        let bad = |m: String| Err(SourceError::Config(format!("preset `{}`: {m}", self.name)));
        let emb = codebook.embodiment(&self.embodiment)?;
        if self.actions.is_empty() {
            return bad("no action columns".into());
        }
        let mut seen = std::collections::BTreeSet::new();
        for (c, a) in self.actions.iter().enumerate() {
            if !a.kept() {
                if !a.joint.is_empty() || a.range.is_some() {
                    return bad(format!(
                        "action column {c}: a dropped column names no joint and no range (got joint `{}`, range {:?})",
                        a.joint, a.range
                    ));
                }
                continue;
            }
            if emb.joint_index(&a.joint).is_none() {
                return bad(format!(
                    "action column {c}: `{}` is not a joint of embodiment `{}`",
                    a.joint, emb.name
                ));
            }
            if !seen.insert(a.joint.as_str()) {
                return bad(format!(
                    "action column {c}: joint `{}` is driven twice",
                    a.joint
                ));
            }
            match (a.unit, a.range) {
                (Unit::Normalized, Some([lo, hi]))
                    if lo < hi && lo.is_finite() && hi.is_finite() => {}
                (Unit::Normalized, r) => {
                    return bad(format!(
                        "action column {c} (`{}`): a normalized column needs range = [lo, hi] with lo < hi, got {r:?}",
                        a.joint
                    ));
                }
                (_, Some(_)) => {
                    return bad(format!(
                        "action column {c} (`{}`): range is only used by normalized columns",
                        a.joint
                    ));
                }
                _ => {}
            }
        }
        for format in [Format::Zarr, Format::Hdf5] {
            let Ok(l) = self.layout(format) else { continue };
            let section = format.as_str();
            if !(l.rate_hz > 0.0 && l.rate_hz.is_finite()) {
                return bad(format!(
                    "[{section}] rate_hz must be positive, got {}",
                    l.rate_hz
                ));
            }
            let mut seen = std::collections::BTreeSet::new();
            for j in &l.state_joints {
                if emb.joint_index(j).is_none() {
                    return bad(format!(
                        "[{section}] state_joints: `{j}` is not a joint of embodiment `{}`",
                        emb.name
                    ));
                }
                if !seen.insert(j.as_str()) {
                    return bad(format!("[{section}] state_joints: `{j}` listed twice"));
                }
            }
            for a in &self.actions {
                if a.unit == Unit::NextState && !l.state_joints.contains(&a.joint) {
                    return bad(format!(
                        "[{section}]: action joint `{}` is next_state but no state column holds it",
                        a.joint
                    ));
                }
            }
        }
        if self.joint_names().is_empty() {
            return bad("every action column is dropped".into());
        }
        if self.zarr.is_none() && self.hdf5.is_none() {
            return bad("neither a [zarr] nor an [hdf5] section".into());
        }
        Ok(emb)
    }

    /// Converts one episode: `actions` is frames x width (the stored action columns), `state` frames x
    /// `state_width` when the store has a state. Values beyond the codebook's joint limits are written as
    /// converted: the ingest pipeline applies the one limit policy of every source (`crate::limits`).
    pub fn convert(
        &self,
        layout: &FormatLayout,
        actions: &[f64],
        state: Option<(&[f64], usize)>,
    ) -> Result<Converted, ConvertError> {
        let d = self.width();
        if d == 0 || !actions.len().is_multiple_of(d) {
            return Err(ConvertError::ActionRows {
                values: actions.len(),
                width: d,
            });
        }
        let frames = actions.len() / d;
        // Per column: the state column of its measured position, if any.
        let state_col: Vec<Option<usize>> = self
            .actions
            .iter()
            .map(|a| {
                layout
                    .state_joints
                    .iter()
                    .position(|j| *j == a.joint)
                    .map(|k| layout.state_offset + k)
            })
            .collect();
        let state = match state {
            Some((values, width)) => {
                let needed = layout
                    .state_width
                    .unwrap_or(layout.state_offset + layout.state_joints.len());
                if width < needed {
                    return Err(ConvertError::StateColumns { width, needed });
                }
                if values.len() != frames * width {
                    return Err(ConvertError::StateRows {
                        rows: values.len() / width.max(1),
                        frames,
                    });
                }
                Some((values, width))
            }
            None if state_col.iter().any(Option::is_some) => {
                return Err(ConvertError::NoState);
            }
            None => None,
        };
        let measured = |k: usize, c: usize| -> Option<f64> {
            let (values, width) = state?;
            state_col[c].map(|s| values[k * width + s])
        };
        let kept = self.joint_names().len();
        let mut act = Vec::with_capacity(frames * kept);
        let mut pos = Vec::with_capacity(frames * kept);
        for k in 0..frames {
            for (c, col) in self.actions.iter().enumerate() {
                let raw = actions[k * d + c];
                let target = match (col.unit, col.range) {
                    (Unit::Dropped, _) => continue,
                    (Unit::Raw, _) => raw,
                    (Unit::Normalized, Some([lo, hi])) => {
                        lo + (raw.clamp(-1.0, 1.0) + 1.0) / 2.0 * (hi - lo)
                    }
                    (Unit::Normalized, None) => {
                        return Err(ConvertError::NoRange {
                            column: c,
                            joint: col.joint.clone(),
                        });
                    }
                    (Unit::NextState, _) => match measured((k + 1).min(frames - 1), c) {
                        Some(v) => v,
                        None => {
                            return Err(ConvertError::NoNextState {
                                column: c,
                                joint: col.joint.clone(),
                            });
                        }
                    },
                };
                let position = measured(k, c).unwrap_or(target);
                act.push(target);
                pos.push(position);
            }
        }
        Ok(Converted {
            positions: JointMatrix::from_values(kept, pos),
            actions: JointMatrix::from_values(kept, act),
        })
    }

    /// Where each column's position comes from, for the manifest and episode metadata.
    pub fn position_sources(&self, layout: &FormatLayout) -> String {
        if layout.state_joints.is_empty() {
            return "actions".into();
        }
        let kept = self.joint_names().len();
        let from_state = self
            .actions
            .iter()
            .filter(|a| a.kept() && layout.state_joints.contains(&a.joint))
            .count();
        if from_state == kept {
            "state".into()
        } else {
            format!(
                "state ({from_state} joints), actions ({} joints)",
                kept - from_state
            )
        }
    }
}

/// Why an episode's actions (and state) cannot be converted by a preset.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ConvertError {
    /// The action values do not fill whole rows.
    #[error("{values} action values do not split into rows of {width}")]
    ActionRows {
        /// The action values.
        values: usize,
        /// The preset's action width.
        width: usize,
    },
    /// The state is narrower than the layout needs.
    #[error("state has {width} columns, the preset's state layout needs {needed}")]
    StateColumns {
        /// The state's width.
        width: usize,
        /// The width the layout needs.
        needed: usize,
    },
    /// The state and the actions differ in rows.
    #[error("state has {rows} rows, actions have {frames}")]
    StateRows {
        /// The state's rows.
        rows: usize,
        /// The action rows.
        frames: usize,
    },
    /// Positions come from a state that is missing.
    #[error("the preset reads positions from the state, but there is none")]
    NoState,
    /// A normalized column without a range.
    #[error(
        "action column {column} (`{joint}`): normalized without a range (preset not validated)"
    )]
    NoRange {
        /// The column.
        column: usize,
        /// Its joint.
        joint: String,
    },
    /// A next-state column whose joint no state column holds.
    #[error("action column {column} (`{joint}`): next_state, but no state column holds the joint")]
    NoNextState {
        /// The column.
        column: usize,
        /// Its joint.
        joint: String,
    },
}

impl ConvertError {
    /// True when the state (not the actions) is at fault.
    pub fn is_state(&self) -> bool {
        matches!(
            self,
            ConvertError::StateColumns { .. } | ConvertError::StateRows { .. }
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_presets_are_valid_and_have_the_benchmark_widths() {
        let cb = Codebook::builtin().unwrap();
        let all = Preset::builtin_all().unwrap();
        for p in &all {
            p.validate(&cb)
                .unwrap_or_else(|e| panic!("{}: {e}", p.name));
        }
        let width = |n: &str| all.iter().find(|p| p.name == n).unwrap().width();
        assert_eq!(width("adroit_pen"), 24);
        assert_eq!(width("adroit_hammer"), 26);
        assert_eq!(width("adroit_door"), 28);
        assert_eq!(width("adroit_relocate"), 30);
        for t in ["laptop", "faucet", "bucket", "toilet"] {
            assert_eq!(width(&format!("dexart_{t}")), 22);
        }
        assert_eq!(width("bidexhands_handover"), 40);
        assert_eq!(width("bidexhands_door_open_outward"), 52);
        // The 52-D tasks' 12 base force / torque columns are dropped: 40 finger joints remain.
        for t in [
            "catch_underarm",
            "door_open_outward",
            "lift_underarm",
            "push_block",
        ] {
            let p = all
                .iter()
                .find(|p| p.name == format!("bidexhands_{t}"))
                .unwrap();
            assert_eq!(p.joint_names().len(), 40, "{t}");
            assert!(p.joint_names().iter().all(|j| !j.contains("base_")), "{t}");
        }
    }

    #[test]
    fn detection_prefers_the_longest_match() {
        assert_eq!(
            Preset::detect("adroit_door_expert.zarr").unwrap().name,
            "adroit_door"
        );
        assert_eq!(
            Preset::detect("D4RL/hammer/human-v2").unwrap().name,
            "adroit_hammer"
        );
        assert!(Preset::detect("mystery.zarr").is_err());
    }

    #[test]
    fn normalized_columns_map_onto_the_control_range() {
        let cb = Codebook::builtin().unwrap();
        let p = Preset::builtin("adroit_pen").unwrap();
        p.validate(&cb).unwrap();
        let layout = FormatLayout {
            rate_hz: 50.0,
            state_offset: 0,
            state_joints: vec![],
            state_width: None,
        };
        // WRJ1 ctrlrange [-0.524, 0.175] (DAPG_assets.xml): -1 -> -0.524, 0 -> -0.1745, 2 (clipped to 1)
        // -> 0.175.
        let mut a = vec![0.0; 3 * 24];
        a[0] = -1.0;
        a[24] = 0.0;
        a[48] = 2.0;
        let c = p.convert(&layout, &a, None).unwrap();
        assert!((c.actions.frame(0)[0] + 0.524).abs() < 1e-12);
        assert!((c.actions.frame(1)[0] + 0.1745).abs() < 1e-12);
        assert!((c.actions.frame(2)[0] - 0.175).abs() < 1e-12);
        assert_eq!(c.positions, c.actions);
        assert!(p.convert(&layout, &a[..30], None).is_err());
    }
}
