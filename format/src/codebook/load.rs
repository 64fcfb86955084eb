//! Parsing and validation of the codebook files. Every problem is reported as `file:line: subject: message`.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::path::Path;

use serde::Deserialize;
use toml::Spanned;

use super::{Codebook, Embodiment, EmbodimentKind, Joint, Mimic, Origin, Side, Vocabulary};

/// A place in a codebook file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Location {
    /// File path (repository-relative for built-in files).
    pub file: String,
    /// 1-based line.
    pub line: usize,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.file, self.line)
    }
}

/// Errors from loading or querying the codebook.
#[derive(Debug, thiserror::Error)]
pub enum CodebookError {
    /// A file could not be read.
    #[error("{file}: {source}")]
    Io {
        /// The file or directory.
        file: String,
        /// The cause.
        source: std::io::Error,
    },
    /// A file is not valid.
    #[error("{location}: {subject}{message}")]
    Invalid {
        /// Where.
        location: Location,
        /// The joint or embodiment at fault, with a trailing `: `, or empty.
        subject: String,
        /// What is wrong and what was expected.
        message: String,
    },
    /// No embodiment has this name.
    #[error("unknown embodiment `{name}`: {known}")]
    UnknownEmbodiment {
        /// The name asked for.
        name: String,
        /// A hint.
        known: String,
    },
    /// No collection has this name.
    #[error("unknown collection `@{name}` (known: {known})")]
    UnknownCollection {
        /// The name asked for.
        name: String,
        /// The known collection names.
        known: String,
    },
}

/// One file's text and where it came from.
pub(crate) struct SourceFile {
    pub path: String,
    pub text: String,
    pub builtin: bool,
}

impl SourceFile {
    fn location(&self, offset: usize) -> Location {
        let end = offset.min(self.text.len());
        let line = self.text.as_bytes()[..end]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1;
        Location {
            file: self.path.clone(),
            line,
        }
    }

    fn invalid(
        &self,
        offset: usize,
        subject: Option<&str>,
        message: impl Into<String>,
    ) -> CodebookError {
        CodebookError::Invalid {
            location: self.location(offset),
            subject: subject.map(|s| format!("{s}: ")).unwrap_or_default(),
            message: message.into(),
        }
    }

    fn parse<T: for<'de> Deserialize<'de>>(&self) -> Result<T, CodebookError> {
        toml::from_str::<T>(&self.text).map_err(|e| {
            let offset = e.span().map(|s| s.start).unwrap_or(0);
            self.invalid(offset, None, e.message().trim().to_string())
        })
    }
}

/// Reads every `*.toml` file of a directory, sorted by name.
pub(crate) fn read_dir(dir: &Path) -> Result<Vec<SourceFile>, CodebookError> {
    let io = |source| CodebookError::Io {
        file: dir.display().to_string(),
        source,
    };
    let mut paths = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let path = entry.map_err(io)?.path();
        if path.extension().is_some_and(|e| e == "toml") {
            paths.push(path);
        }
    }
    paths.sort();
    paths
        .into_iter()
        .map(|path| {
            let text = std::fs::read_to_string(&path).map_err(|source| CodebookError::Io {
                file: path.display().to_string(),
                source,
            })?;
            Ok(SourceFile {
                path: path.display().to_string(),
                text,
                builtin: false,
            })
        })
        .collect()
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEmbodiment {
    id: Option<Spanned<i64>>,
    name: Spanned<String>,
    display_name: Option<String>,
    kind: Option<EmbodimentKind>,
    side: Option<Side>,
    vendor: Option<String>,
    facts: Option<String>,
    #[serde(default)]
    part_only: bool,
    joints: Option<Vec<Spanned<RawJoint>>>,
    mirror_of: Option<Spanned<String>>,
    rename: Option<Spanned<RawRename>>,
    parts: Option<Vec<Spanned<RawPart>>>,
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
struct RawJoint {
    name: String,
    function: String,
    rotation: String,
    lower: f64,
    upper: f64,
    mimic: Option<RawMimic>,
    #[serde(default)]
    continuous: bool,
    #[allow(dead_code)]
    note: Option<String>,
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
struct RawMimic {
    joint: String,
    #[serde(default = "one")]
    multiplier: f64,
    #[serde(default)]
    offset: f64,
}

fn one() -> f64 {
    1.0
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPart {
    embodiment: String,
    #[serde(default)]
    prefix: String,
    side: Option<Side>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRename {
    from: String,
    to: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCollections {
    collections: BTreeMap<String, Spanned<Vec<String>>>,
}

/// A joint during resolution, with the place that declared it.
#[derive(Clone)]
struct PendingJoint {
    name: String,
    function: u16,
    rotation: u16,
    lower: f64,
    upper: f64,
    mimic: Option<RawMimic>,
    continuous: bool,
    side: Side,
    /// (file index, byte offset) of the joint line, or of the part line that brought it in.
    at: (usize, usize),
    /// (file index, byte offset) of the line that declares the joint itself.
    declared: (usize, usize),
}

struct Resolved {
    kind: EmbodimentKind,
    side: Side,
    joints: Vec<PendingJoint>,
}

struct Loader<'a> {
    files: &'a [SourceFile],
    raws: Vec<RawEmbodiment>,
    vocabulary: &'a Vocabulary,
    by_name: BTreeMap<String, usize>,
    resolved: BTreeMap<usize, Resolved>,
}

/// Parses and validates a whole codebook.
pub(crate) fn build(
    vocabulary_file: SourceFile,
    collections_file: SourceFile,
    files: Vec<SourceFile>,
) -> Result<Codebook, CodebookError> {
    let vocabulary: Vocabulary = vocabulary_file.parse()?;
    check_vocabulary(&vocabulary_file, &vocabulary)?;

    let mut raws = Vec::with_capacity(files.len());
    for f in &files {
        raws.push(f.parse::<RawEmbodiment>()?);
    }

    let mut by_name: BTreeMap<String, usize> = BTreeMap::new();
    let mut ids: BTreeMap<i64, usize> = BTreeMap::new();
    for (i, raw) in raws.iter().enumerate() {
        let name = raw.name.get_ref();
        if name.is_empty() {
            return Err(files[i].invalid(raw.name.span().start, None, "empty embodiment name"));
        }
        if let Some(&prev) = by_name.get(name) {
            return Err(files[i].invalid(
                raw.name.span().start,
                Some(name),
                format!(
                    "embodiment name already defined in {}",
                    files[prev].location(raws[prev].name.span().start)
                ),
            ));
        }
        by_name.insert(name.clone(), i);
        match (&raw.id, raw.part_only) {
            (Some(id), _) => {
                let v = *id.get_ref();
                if !(1..=i64::from(u16::MAX)).contains(&v) {
                    return Err(files[i].invalid(
                        id.span().start,
                        Some(name),
                        format!(
                            "embodiment id {v} out of range: expected 1..=65535 (0 is padding)"
                        ),
                    ));
                }
                if let Some(&prev) = ids.get(&v) {
                    let other = raws[prev].id.as_ref().map(|s| s.span().start).unwrap_or(0);
                    return Err(files[i].invalid(
                        id.span().start,
                        Some(name),
                        format!(
                            "embodiment id {v} clashes with `{}` at {}",
                            raws[prev].name.get_ref(),
                            files[prev].location(other)
                        ),
                    ));
                }
                ids.insert(v, i);
            }
            (None, false) => {
                return Err(files[i].invalid(
                    raw.name.span().start,
                    Some(name),
                    "missing `id` (only files with `part_only = true` may omit it)",
                ));
            }
            (None, true) => {}
        }
        let ways = usize::from(raw.joints.is_some())
            + usize::from(raw.mirror_of.is_some())
            + usize::from(raw.parts.is_some());
        if ways != 1 {
            return Err(files[i].invalid(
                raw.name.span().start,
                Some(name),
                "expected exactly one of `joints`, `mirror_of` or `parts`",
            ));
        }
        if raw.rename.is_some() && raw.mirror_of.is_none() {
            return Err(files[i].invalid(
                raw.name.span().start,
                Some(name),
                "`rename` is only allowed together with `mirror_of`",
            ));
        }
    }

    let mut loader = Loader {
        files: &files,
        raws,
        vocabulary: &vocabulary,
        by_name,
        resolved: BTreeMap::new(),
    };
    for i in 0..loader.raws.len() {
        loader.resolve(i, &mut Vec::new())?;
    }

    let mut embodiments = Vec::new();
    let mut origins = Vec::new();
    for (i, raw) in loader.raws.iter().enumerate() {
        let Some(id) = &raw.id else { continue };
        if raw.part_only {
            continue;
        }
        let r = &loader.resolved[&i];
        let joints = finish_joints(&files, raw.name.get_ref(), &r.joints)?;
        embodiments.push((
            Embodiment {
                id: u16::try_from(*id.get_ref()).expect("id range checked"),
                name: raw.name.get_ref().clone(),
                display_name: raw
                    .display_name
                    .clone()
                    .unwrap_or_else(|| raw.name.get_ref().clone()),
                kind: r.kind,
                side: r.side,
                vendor: raw.vendor.clone().unwrap_or_default(),
                facts: raw.facts.clone().unwrap_or_default(),
                joints,
            },
            Origin {
                file: files[i].path.clone(),
                builtin: files[i].builtin,
                joint_locations: r
                    .joints
                    .iter()
                    .map(|j| files[j.declared.0].location(j.declared.1))
                    .collect(),
                part_locations: r
                    .joints
                    .iter()
                    .map(|j| (j.at != j.declared).then(|| files[j.at.0].location(j.at.1)))
                    .collect(),
            },
        ));
    }
    // Parts are validated on their own too (mimic targets, duplicates).
    for (i, raw) in loader.raws.iter().enumerate() {
        if raw.part_only {
            finish_joints(&files, raw.name.get_ref(), &loader.resolved[&i].joints)?;
        }
    }
    embodiments.sort_by_key(|(e, _)| e.id);
    let (embodiments, origins_sorted): (Vec<_>, Vec<_>) = embodiments.into_iter().unzip();
    origins.extend(origins_sorted);

    let collections = parse_collections(&collections_file, &loader.by_name, &loader.raws)?;
    Ok(Codebook {
        vocabulary,
        embodiments,
        origins,
        collections,
    })
}

fn check_vocabulary(file: &SourceFile, v: &Vocabulary) -> Result<(), CodebookError> {
    let find = |needle: &str| file.text.find(needle).unwrap_or(0);
    let mut seen_ids = BTreeSet::new();
    let mut seen_names = BTreeSet::new();
    for f in &v.functions {
        let at = find(&format!("name = \"{}\"", f.name));
        if f.id == 0 {
            return Err(file.invalid(at, Some(&f.name), "function id 0 is reserved for padding"));
        }
        if !seen_ids.insert(f.id) {
            return Err(file.invalid(
                at,
                Some(&f.name),
                format!("function id {} used twice", f.id),
            ));
        }
        if !seen_names.insert(f.name.clone()) {
            return Err(file.invalid(at, Some(&f.name), "function name used twice"));
        }
        if f.joint_type.is_empty() {
            return Err(file.invalid(at, Some(&f.name), "missing `type`"));
        }
    }
    let mut seen_ids = BTreeSet::new();
    let mut seen_names = BTreeSet::new();
    for r in &v.rotations {
        let at = find(&format!("name = \"{}\"", r.name));
        if r.id == 0 {
            return Err(file.invalid(at, Some(&r.name), "rotation id 0 is reserved for padding"));
        }
        if !seen_ids.insert(r.id) {
            return Err(file.invalid(
                at,
                Some(&r.name),
                format!("rotation id {} used twice", r.id),
            ));
        }
        if !seen_names.insert(r.name.clone()) {
            return Err(file.invalid(at, Some(&r.name), "rotation name used twice"));
        }
    }
    Ok(())
}

impl Loader<'_> {
    fn resolve(&mut self, i: usize, stack: &mut Vec<usize>) -> Result<(), CodebookError> {
        if self.resolved.contains_key(&i) {
            return Ok(());
        }
        let file = &self.files[i];
        let raw = &self.raws[i];
        let name = raw.name.get_ref().clone();
        if stack.contains(&i) {
            let chain: Vec<&str> = stack
                .iter()
                .map(|&s| self.raws[s].name.get_ref().as_str())
                .collect();
            return Err(file.invalid(
                raw.name.span().start,
                Some(&name),
                format!("composite/mirror cycle: {} -> {name}", chain.join(" -> ")),
            ));
        }
        stack.push(i);
        let side = raw.side.unwrap_or_default();
        let kind = raw.kind;
        let resolved = if let Some(joints) = &raw.joints {
            let mut out = Vec::with_capacity(joints.len());
            for j in joints {
                out.push(self.tag_joint(i, j, side)?);
            }
            Resolved {
                kind: kind.unwrap_or(EmbodimentKind::Hand),
                side,
                joints: out,
            }
        } else if let Some(base) = &raw.mirror_of {
            let base_name = base.get_ref().clone();
            let rename = raw.rename.as_ref().map(|r| {
                (
                    r.get_ref().from.clone(),
                    r.get_ref().to.clone(),
                    r.span().start,
                )
            });
            let b = self.lookup(i, &base_name, base.span().start, &name)?;
            self.resolve(b, stack)?;
            let base_res = &self.resolved[&b];
            let mut joints = base_res.joints.clone();
            if let Some((from, to, at)) = rename {
                for j in &mut joints {
                    j.name = rename_one(&j.name, &from, &to).ok_or_else(|| {
                        file.invalid(
                            at,
                            Some(&name),
                            format!(
                                "rename: joint `{}` of `{base_name}` does not contain `{from}`",
                                j.name
                            ),
                        )
                    })?;
                    if let Some(m) = &mut j.mimic {
                        m.joint =
                            rename_one(&m.joint, &from, &to).unwrap_or_else(|| m.joint.clone());
                    }
                }
            }
            for j in &mut joints {
                j.side = side;
            }
            Resolved {
                kind: kind.unwrap_or(base_res.kind),
                side,
                joints,
            }
        } else {
            let parts = raw.parts.as_ref().expect("one of three checked");
            let part_list: Vec<(String, String, Option<Side>, usize)> = parts
                .iter()
                .map(|p| {
                    let r = p.get_ref();
                    (
                        r.embodiment.clone(),
                        r.prefix.clone(),
                        r.side,
                        p.span().start,
                    )
                })
                .collect();
            let mut joints = Vec::new();
            for (part, prefix, part_side, at) in part_list {
                let p = self.lookup(i, &part, at, &name)?;
                self.resolve(p, stack)?;
                for j in &self.resolved[&p].joints {
                    let mut j = j.clone();
                    j.name = format!("{prefix}{}", j.name);
                    if let Some(m) = &mut j.mimic {
                        m.joint = format!("{prefix}{}", m.joint);
                    }
                    if let Some(s) = part_side {
                        j.side = s;
                    }
                    j.at = (i, at);
                    joints.push(j);
                }
            }
            Resolved {
                kind: kind.unwrap_or(EmbodimentKind::Composite),
                side,
                joints,
            }
        };
        stack.pop();
        self.resolved.insert(i, resolved);
        Ok(())
    }

    fn lookup(
        &self,
        i: usize,
        target: &str,
        at: usize,
        subject: &str,
    ) -> Result<usize, CodebookError> {
        self.by_name.get(target).copied().ok_or_else(|| {
            self.files[i].invalid(
                at,
                Some(subject),
                format!("refers to unknown embodiment or part `{target}`"),
            )
        })
    }

    fn tag_joint(
        &self,
        i: usize,
        j: &Spanned<RawJoint>,
        side: Side,
    ) -> Result<PendingJoint, CodebookError> {
        let file = &self.files[i];
        let at = j.span().start;
        let raw = j.get_ref();
        let subject = if raw.name.is_empty() {
            "<unnamed joint>"
        } else {
            raw.name.as_str()
        };
        if raw.name.is_empty() {
            return Err(file.invalid(at, None, "joint with an empty name"));
        }
        let function = self
            .vocabulary
            .function_by_name(&raw.function)
            .ok_or_else(|| {
                file.invalid(
                    at,
                    Some(subject),
                    format!(
                        "unknown function `{}`: expected one of the functions in codebook/vocabulary.toml (e.g. index_MCP, thumb_CMC, wrist, arm_elbow)",
                        raw.function
                    ),
                )
            })?
            .id;
        let rotation = self
            .vocabulary
            .rotation_by_name(&raw.rotation)
            .ok_or_else(|| {
                file.invalid(
                    at,
                    Some(subject),
                    format!(
                        "unknown rotation `{}`: expected one of {}",
                        raw.rotation,
                        self.vocabulary
                            .rotations
                            .iter()
                            .map(|r| r.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                )
            })?
            .id;
        if !raw.lower.is_finite() || !raw.upper.is_finite() {
            return Err(file.invalid(at, Some(subject), "limits must be finite numbers"));
        }
        if raw.lower > raw.upper {
            return Err(file.invalid(
                at,
                Some(subject),
                format!(
                    "lower limit {} is greater than upper limit {}",
                    raw.lower, raw.upper
                ),
            ));
        }
        if let Some(m) = &raw.mimic
            && (!m.multiplier.is_finite() || !m.offset.is_finite())
        {
            return Err(file.invalid(
                at,
                Some(subject),
                "mimic multiplier and offset must be finite",
            ));
        }
        Ok(PendingJoint {
            name: raw.name.clone(),
            function,
            rotation,
            lower: raw.lower,
            upper: raw.upper,
            mimic: raw.mimic.clone(),
            continuous: raw.continuous,
            side,
            at: (i, at),
            declared: (i, at),
        })
    }
}

/// Replaces the first occurrence of `from` (empty `from` prefixes `to`).
fn rename_one(name: &str, from: &str, to: &str) -> Option<String> {
    if from.is_empty() {
        return Some(format!("{to}{name}"));
    }
    name.find(from).map(|_| name.replacen(from, to, 1))
}

/// Checks duplicate names and mimic targets, and produces the final joints.
fn finish_joints(
    files: &[SourceFile],
    embodiment: &str,
    joints: &[PendingJoint],
) -> Result<Vec<Joint>, CodebookError> {
    let mut index: BTreeMap<&str, usize> = BTreeMap::new();
    for (k, j) in joints.iter().enumerate() {
        if let Some(&prev) = index.get(j.name.as_str()) {
            let (f, at) = j.at;
            let (pf, pat) = joints[prev].at;
            return Err(files[f].invalid(
                at,
                Some(&j.name),
                format!(
                    "duplicate joint in `{embodiment}` (first declared at {})",
                    files[pf].location(pat)
                ),
            ));
        }
        index.insert(&j.name, k);
    }
    joints
        .iter()
        .map(|j| {
            let mimic = match &j.mimic {
                None => None,
                Some(m) => {
                    let (f, at) = j.at;
                    let src = *index.get(m.joint.as_str()).ok_or_else(|| {
                        files[f].invalid(
                            at,
                            Some(&j.name),
                            format!("mimic of `{}`, which is not a joint of `{embodiment}`", m.joint),
                        )
                    })?;
                    if joints[src].mimic.is_some() {
                        return Err(files[f].invalid(
                            at,
                            Some(&j.name),
                            format!("mimic of `{}`, which is itself a mimic joint: point at the independent joint", m.joint),
                        ));
                    }
                    if src == index[j.name.as_str()] {
                        return Err(files[f].invalid(at, Some(&j.name), "a joint cannot mimic itself"));
                    }
                    Some(Mimic {
                        joint: m.joint.clone(),
                        joint_index: src,
                        multiplier: m.multiplier,
                        offset: m.offset,
                    })
                }
            };
            Ok(Joint {
                name: j.name.clone(),
                function: j.function,
                rotation: j.rotation,
                lower: j.lower,
                upper: j.upper,
                mimic,
                continuous: j.continuous,
                side: j.side,
            })
        })
        .collect()
}

fn parse_collections(
    file: &SourceFile,
    by_name: &BTreeMap<String, usize>,
    raws: &[RawEmbodiment],
) -> Result<BTreeMap<String, Vec<String>>, CodebookError> {
    let raw: RawCollections = file.parse()?;
    let mut out = BTreeMap::new();
    for (name, members) in raw.collections {
        let at = members.span().start;
        let members = members.into_inner();
        for m in &members {
            match by_name.get(m) {
                None => {
                    return Err(file.invalid(
                        at,
                        Some(&name),
                        format!("unknown embodiment `{m}` in collection"),
                    ));
                }
                Some(&i) if raws[i].part_only => {
                    return Err(file.invalid(
                        at,
                        Some(&name),
                        format!("`{m}` is a part, not an embodiment"),
                    ));
                }
                Some(_) => {}
            }
        }
        out.insert(name, members);
    }
    Ok(out)
}
