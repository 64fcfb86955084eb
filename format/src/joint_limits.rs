//! One policy for joint values beyond the codebook's limits, applied to every source's episodes.
//!
//! Sources write what they read (a sim preset's converted targets, a robot log's positions, retargeted
//! joints); [`apply`] then counts, per joint, the position and action values below `lower` or above `upper`
//! (continuous joints have no limits) and either clamps them or keeps them ([`LimitPolicy`]). The counts go
//! into the ingest summary and the manifest ([`LimitReport`]), so nothing is moved silently, and
//! `validate` knows which out-of-limit values a `keep` dataset may hold.

use std::collections::BTreeMap;

use crate::codebook::Embodiment;
use crate::episode::{Episode, JointMatrix};
pub use crate::shard::manifest::{LimitPolicy, LimitReport};

/// Per joint name (episode column order): values found beyond the limits.
pub type LimitCounts = BTreeMap<String, u64>;

/// Counts the values of `episode` beyond its joints' codebook limits and, under [`LimitPolicy::Clamp`],
/// moves them onto the nearest limit. Joints not in `emb` are left alone (the pipeline rejects them
/// anyway). Returns the counts of the joints that had any.
pub fn apply(episode: &mut Episode, emb: &Embodiment, policy: LimitPolicy) -> LimitCounts {
    let limits: Vec<Option<(f64, f64)>> = episode
        .joint_names
        .iter()
        .map(|n| {
            let j = &emb.joints[emb.joint_index(n)?];
            (!j.continuous).then_some((j.lower, j.upper))
        })
        .collect();
    let mut counts = vec![0u64; limits.len()];
    let mut visit = |m: &mut JointMatrix| {
        if m.joints != limits.len() {
            return; // Episode::check reports the mismatch
        }
        for frame in m.values.chunks_exact_mut(limits.len()) {
            for (c, v) in frame.iter_mut().enumerate() {
                if let Some((lo, hi)) = limits[c]
                    && (*v < lo || *v > hi)
                {
                    counts[c] += 1;
                    if policy == LimitPolicy::Clamp {
                        *v = v.clamp(lo, hi);
                    }
                }
            }
        }
    };
    visit(&mut episode.positions);
    if let Some(a) = episode.actions.as_mut() {
        visit(a);
    }
    episode
        .joint_names
        .iter()
        .zip(counts)
        .filter(|(_, n)| *n > 0)
        .map(|(j, n)| (j.clone(), n))
        .collect()
}

impl LimitReport {
    /// Adds one episode's counts for embodiment `embodiment`.
    pub fn add(&mut self, embodiment: &str, counts: &LimitCounts) {
        for (joint, n) in counts {
            self.values += n;
            *self
                .per_joint
                .entry(format!("{embodiment}/{joint}"))
                .or_default() += n;
        }
    }

    /// Whether `validate` should accept a value of `embodiment/joint` beyond its limits.
    pub fn allows(&self, embodiment: &str, joint: &str) -> bool {
        self.policy == LimitPolicy::Keep
            && self
                .per_joint
                .contains_key(&format!("{embodiment}/{joint}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codebook::Codebook;
    use crate::episode::Domain;

    fn episode(emb: &Embodiment, values: Vec<f64>, names: Vec<String>) -> Episode {
        let d = names.len();
        let frames = values.len() / d;
        Episode {
            id: "e".into(),
            source: "test".into(),
            domain: Domain::Sim,
            embodiment: emb.name.clone(),
            joint_names: names,
            timestamps: (0..frames).map(|k| k as f64).collect(),
            positions: JointMatrix::from_values(d, values.clone()),
            actions: Some(JointMatrix::from_values(d, values)),
            clouds: Vec::new(),
            instruction: None,
            metadata: Default::default(),
        }
    }

    #[test]
    fn clamp_and_keep_count_the_same_values() {
        let cb = Codebook::builtin().unwrap();
        let emb = cb.embodiment("adroit").unwrap();
        // WRJ1 [-0.524, 0.175], FFJ2 [0, 1.571].
        let names = vec!["WRJ1".to_string(), "FFJ2".to_string()];
        let values = vec![-0.6, 0.5, 0.0, 1.7, 0.2, -0.1];
        let mut kept = episode(emb, values.clone(), names.clone());
        let k = apply(&mut kept, emb, LimitPolicy::Keep);
        assert_eq!(kept.positions.values, values, "keep writes as recorded");
        let mut clamped = episode(emb, values, names);
        let c = apply(&mut clamped, emb, LimitPolicy::Clamp);
        assert_eq!(k, c);
        // Positions and actions: WRJ1 -0.6 and 0.2 (x2), FFJ2 1.7 and -0.1 (x2).
        assert_eq!(c["WRJ1"], 4);
        assert_eq!(c["FFJ2"], 4);
        assert_eq!(
            clamped.positions.values,
            [-0.524, 0.5, 0.0, 1.571, 0.175, 0.0]
        );
        let mut r = LimitReport {
            policy: LimitPolicy::Keep,
            ..Default::default()
        };
        r.add("adroit", &c);
        assert_eq!(r.values, 8);
        assert!(r.allows("adroit", "WRJ1") && !r.allows("adroit", "FFJ3"));
    }
}
