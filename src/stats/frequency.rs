//! Joint-type frequency across embodiments: how often each (function, rotation) pair occurs, over all joints
//! and over independent (non-mimic) joints, and in how many embodiments.

use std::collections::{BTreeMap, BTreeSet};

use serde::Serialize;

use super::{Format, render_rows};
use crate::codebook::{Embodiment, Vocabulary};

/// What a row groups by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Grouping {
    /// The joint type shared across fingers (MCP, PIP, ...) x rotation.
    JointType,
    /// The exact functional category (index_MCP, ...) x rotation.
    Function,
}

/// One (function, rotation) row.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrequencyRow {
    /// Joint type (or function) name.
    pub function: String,
    /// Rotation axis name.
    pub rotation: String,
    /// Joints of this kind, all joints.
    pub joints: usize,
    /// Share of all joints.
    pub share: f64,
    /// Independent (non-mimic) joints of this kind.
    pub independent: usize,
    /// Share of independent joints.
    pub independent_share: f64,
    /// Embodiments that have at least one such joint.
    pub embodiments: usize,
}

/// The frequency table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrequencyTable {
    /// Grouping used.
    pub grouping: Grouping,
    /// Embodiments counted.
    pub embodiment_names: Vec<String>,
    /// All joints counted.
    pub total_joints: usize,
    /// Independent joints counted.
    pub total_independent: usize,
    /// Rows, most frequent first (ties: by name).
    pub rows: Vec<FrequencyRow>,
}

/// Counts joint types over `embodiments`.
pub fn codebook_frequency(
    vocabulary: &Vocabulary,
    embodiments: &[&Embodiment],
    grouping: Grouping,
) -> FrequencyTable {
    let mut counts: BTreeMap<(String, String), (usize, usize, BTreeSet<u16>)> = BTreeMap::new();
    let mut total = 0;
    let mut independent = 0;
    for e in embodiments {
        for j in &e.joints {
            let f = vocabulary.function(j.function);
            let function = match (grouping, f) {
                (Grouping::JointType, Some(f)) => f.joint_type.clone(),
                (Grouping::Function, Some(f)) => f.name.clone(),
                (_, None) => format!("#{}", j.function),
            };
            let rotation = vocabulary
                .rotation(j.rotation)
                .map_or_else(|| format!("#{}", j.rotation), |r| r.name.clone());
            let c = counts.entry((function, rotation)).or_default();
            c.0 += 1;
            total += 1;
            if j.is_independent() {
                c.1 += 1;
                independent += 1;
            }
            c.2.insert(e.id);
        }
    }
    let share = |n: usize, of: usize| if of == 0 { 0.0 } else { n as f64 / of as f64 };
    let mut rows: Vec<FrequencyRow> = counts
        .into_iter()
        .map(|((function, rotation), (n, ind, embs))| FrequencyRow {
            function,
            rotation,
            joints: n,
            share: share(n, total),
            independent: ind,
            independent_share: share(ind, independent),
            embodiments: embs.len(),
        })
        .collect();
    rows.sort_by(|a, b| {
        b.joints
            .cmp(&a.joints)
            .then(b.independent.cmp(&a.independent))
            .then(a.function.cmp(&b.function))
            .then(a.rotation.cmp(&b.rotation))
    });
    FrequencyTable {
        grouping,
        embodiment_names: embodiments.iter().map(|e| e.name.clone()).collect(),
        total_joints: total,
        total_independent: independent,
        rows,
    }
}

impl FrequencyTable {
    /// Renders the table.
    pub fn render(&self, format: Format) -> String {
        if format == Format::Json {
            let mut s = serde_json::to_string_pretty(self).expect("table serializes");
            s.push('\n');
            return s;
        }
        let mut rows = vec![
            [
                "function",
                "rotation",
                "joints",
                "share",
                "independent",
                "indep_share",
                "embodiments",
            ]
            .map(String::from)
            .to_vec(),
        ];
        for r in &self.rows {
            rows.push(vec![
                r.function.clone(),
                r.rotation.clone(),
                r.joints.to_string(),
                format!("{:.3}", r.share),
                r.independent.to_string(),
                format!("{:.3}", r.independent_share),
                r.embodiments.to_string(),
            ]);
        }
        rows.push(vec![
            "total".into(),
            String::new(),
            self.total_joints.to_string(),
            "1.000".into(),
            self.total_independent.to_string(),
            "1.000".into(),
            self.embodiment_names.len().to_string(),
        ]);
        render_rows(&rows, format)
    }
}
