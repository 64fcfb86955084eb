//! Compares the codebook with the public reference joint table (`../shared/reference/joints.csv`): names,
//! function and rotation tags, mimic sources and limits of every embodiment the table covers. A difference
//! passes only when the codebook line that declares the joint says why (`# differs from reference: ...`).

mod common;

use std::collections::BTreeMap;

use satdata::codebook::{AxisKind, Codebook, Embodiment};

/// Reference table hand -> codebook embodiment.
const HANDS: [(&str, &str); 16] = [
    ("shadow_hand", "shadow_right"),
    ("allegro_hand", "allegro_right"),
    ("leap_hand", "leap_right"),
    ("inspire_rh56", "inspire_right"),
    ("ability_hand", "ability_right"),
    ("schunk_svh", "svh_right"),
    ("unitree_dex3", "dex3_right"),
    ("robotera_xhand", "xhand_right"),
    ("fourier_hand_6dof", "fourier_6dof_right"),
    ("brainco_revo2", "revo2_right"),
    ("dexrobot_dexhand021", "dexhand021_right"),
    ("robotiq_3f", "robotiq_3f"),
    ("adroit", "adroit"),
    ("bidexhands_shadow", "bidexhands"),
    ("dexart_allegro", "dexart"),
    ("mano", "mano_right"),
];

const LIMIT_TOLERANCE: f64 = 0.01;

struct Row {
    joint: String,
    function: String,
    rotation: String,
    mimic_of: String,
    lower: Option<f64>,
    upper: Option<f64>,
}

/// Does our (function, rotation) agree with the table's? The table uses coarser tags for arms:
/// `arm`/`rotation` for any rotational arm joint and `arm_base`/`translation|rotation` for a hand's base.
fn tags_agree(cb: &Codebook, e: &Embodiment, j: usize, row: &Row) -> bool {
    let v = cb.vocabulary();
    let joint = &e.joints[j];
    let f = v
        .function(joint.function)
        .map(|f| f.name.as_str())
        .unwrap_or("");
    let r = v.rotation(joint.rotation).expect("rotation id");
    match (row.function.as_str(), row.rotation.as_str()) {
        ("arm", "rotation") => {
            matches!(f, "arm_shoulder" | "arm_elbow" | "wrist") && r.kind == AxisKind::Rotation
        }
        ("arm_base", "translation") => f == "floating_base" && r.kind == AxisKind::Translation,
        ("arm_base", "rotation") => f == "floating_base" && r.name.starts_with("rotation_"),
        (rf, rr) => f == rf && r.name == rr,
    }
}

#[test]
fn codebook_agrees_with_the_reference_table_or_says_why() {
    let Some(shared) = common::shared("codebook reference comparison") else {
        return;
    };
    let path = shared.join("reference/joints.csv");
    let mut reader = csv::Reader::from_path(&path).expect("reference table");
    let mut table: BTreeMap<String, Vec<Row>> = BTreeMap::new();
    for rec in reader.records() {
        let rec = rec.expect("csv row");
        let num = |i: usize| rec.get(i).and_then(|s| s.trim().parse::<f64>().ok());
        table.entry(rec[0].to_string()).or_default().push(Row {
            joint: rec[1].to_string(),
            function: rec[2].to_string(),
            rotation: rec[3].to_string(),
            mimic_of: rec[4].to_string(),
            lower: num(5),
            upper: num(6),
        });
    }
    assert_eq!(
        table.len(),
        HANDS.len(),
        "the table covers {:?}",
        table.keys().collect::<Vec<_>>()
    );

    let cb = Codebook::builtin().unwrap();
    let mut unexplained = Vec::new();
    let mut explained = 0;
    for (hand, ours) in HANDS {
        let e = cb.embodiment(ours).unwrap();
        let origin = cb.origin(ours).unwrap();
        let rows = &table[hand];
        // A difference is explained on the joint's own line or on the composite part line that adds it.
        let explains = |j: usize| -> bool {
            let has_comment = |loc: &satdata::codebook::Location| {
                let text =
                    std::fs::read_to_string(common::root().join(&loc.file)).expect("codebook file");
                text.lines()
                    .nth(loc.line - 1)
                    .is_some_and(|l| l.contains("# differs from reference:"))
            };
            has_comment(&origin.joint_locations[j])
                || origin.part_locations[j].as_ref().is_some_and(has_comment)
        };
        let mut report = |j: Option<usize>, what: String| match j {
            Some(j) if explains(j) => explained += 1,
            _ => unexplained.push(format!("{ours} ({hand}): {what}")),
        };
        for row in rows {
            let Some(j) = e.joint_index(&row.joint) else {
                report(
                    None,
                    format!("joint `{}` of the table is missing", row.joint),
                );
                continue;
            };
            let joint = &e.joints[j];
            if !tags_agree(&cb, e, j, row) {
                let v = cb.vocabulary();
                report(
                    Some(j),
                    format!(
                        "`{}` is {}/{}, the table says {}/{}",
                        row.joint,
                        v.function(joint.function).unwrap().name,
                        v.rotation(joint.rotation).unwrap().name,
                        row.function,
                        row.rotation
                    ),
                );
            }
            let mimic = joint.mimic.as_ref().map(|m| m.joint.as_str()).unwrap_or("");
            if mimic != row.mimic_of {
                report(
                    Some(j),
                    format!(
                        "`{}` mimics `{mimic}`, the table says `{}`",
                        row.joint, row.mimic_of
                    ),
                );
            }
            for (ours, theirs, which) in [
                (joint.lower, row.lower, "lower"),
                (joint.upper, row.upper, "upper"),
            ] {
                if let Some(t) = theirs
                    && (ours - t).abs() > LIMIT_TOLERANCE
                {
                    report(
                        Some(j),
                        format!("`{}` {which} limit {ours}, the table says {t}", row.joint),
                    );
                }
            }
        }
        for (j, joint) in e.joints.iter().enumerate() {
            if !rows.iter().any(|r| r.joint == joint.name) {
                report(
                    Some(j),
                    format!("joint `{}` is not in the table", joint.name),
                );
            }
        }
    }
    println!("{explained} explained differences from the reference table");
    assert!(
        unexplained.is_empty(),
        "{} disagreements with {} lack a `# differs from reference:` comment:\n{}",
        unexplained.len(),
        path.display(),
        unexplained.join("\n")
    );
}
