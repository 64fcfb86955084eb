//! Scale-out: `plan`, `ingest --part I/N` and `merge` give the dataset of a single-machine ingest, byte for
//! byte, for several source kinds; the plan's estimates agree with what the sources hold.

mod common;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use common::{ok, root, satdata, tree};
use satdata::codebook::Codebook;
use satdata::merge::{MergeError, MergeOptions, merge};
use satdata::plan::{EstimateKind, PartRecord, PartSpec, Plan, ingest_part};
use satdata::progress::NoProgress;
use satdata::sources::Source;
use satdata::sources::npy::NpySource;
use satdata::sources::sim::{SimOptions, SimSource, SuccessRule};
use satdata::sources::synthetic::{SyntheticOptions, SyntheticSource};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("satdata-scale-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Runs `satdata ingest ARGS --out OUT` whole and in `parts` parts, merges the parts and checks that the
/// merged dataset has exactly the files and bytes of the whole one.
fn split_and_merge_equals_whole(name: &str, args: &[&str], parts: usize) -> PathBuf {
    let dir = tmp(name);
    let whole = dir.join("whole");
    let whole_s = whole.to_string_lossy().to_string();
    let mut a: Vec<&str> = vec!["--quiet", "ingest"];
    a.extend_from_slice(args);
    a.extend(["--out", &whole_s]);
    ok(&satdata(&a));

    let mut partials = Vec::new();
    for i in 0..parts {
        let p = dir.join(format!("part-{i}"));
        let ps = p.to_string_lossy().to_string();
        let spec = format!("{i}/{parts}");
        let mut a: Vec<&str> = vec!["--quiet", "ingest"];
        a.extend_from_slice(args);
        a.extend(["--out", &ps, "--part", &spec]);
        ok(&satdata(&a));
        partials.push(ps);
    }
    let merged = dir.join("merged");
    let ms = merged.to_string_lossy().to_string();
    // Parts in any order.
    let mut a: Vec<&str> = vec!["--quiet", "merge", "--out", &ms];
    a.extend(partials.iter().rev().map(String::as_str));
    ok(&satdata(&a));

    let (w, m) = (tree(&whole), tree(&merged));
    let names = |t: &[(String, Vec<u8>)]| t.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
    assert_eq!(names(&w), names(&m), "{name}: same files");
    for ((n, a), (_, b)) in w.iter().zip(&m) {
        assert!(
            a == b,
            "{name}: {n} differs between the whole and the merged dataset"
        );
    }
    assert!(
        w.iter().any(|(n, _)| n.starts_with("shards/")),
        "{name}: has shards"
    );
    dir
}

#[test]
fn synthetic_split_in_four_merges_to_the_single_machine_dataset() {
    // Small row groups and shards, so that several shards are cut at places no part sees.
    let dir = split_and_merge_equals_whole(
        "synthetic",
        &[
            "synthetic",
            "-e",
            "xhand_right,allegro_right,shadow_right",
            "--episodes",
            "3",
            "--seconds",
            "3",
            "-T",
            "8",
            "-N",
            "256",
            "--row-group-rows",
            "16",
            "--shard-mib",
            "1",
        ],
        4,
    );
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("merged/manifest.json")).unwrap()).unwrap();
    assert!(m["shards"].as_array().unwrap().len() > 1, "several shards");
    assert_eq!(m["totals"]["episodes"], 9);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn npy_samples_with_gaps_and_actions_merge_to_the_single_machine_dataset() {
    let npy = root().join("samples/npy").to_string_lossy().to_string();
    let dir = split_and_merge_equals_whole(
        "npy",
        &["npy", &npy, "-N", "128", "--row-group-rows", "32"],
        3,
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn sim_zarr_store_merges_to_the_single_machine_dataset() {
    let zarr = root()
        .join("samples/sim/adroit_door_expert.zarr")
        .to_string_lossy()
        .to_string();
    let dir = split_and_merge_equals_whole(
        "sim",
        &["sim", &zarr, "--fps", "50", "-N", "64", "-T", "8"],
        2,
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn duplicate_ids_across_parts_and_failed_episodes_are_skipped_as_one_machine_skips_them() {
    // The same episode directory twice (a duplicate id) and a broken episode, in different parts.
    let inputs = tmp("dups-inputs");
    let eps = inputs.join("eps");
    std::fs::create_dir_all(&eps).unwrap();
    let src = root().join("samples/npy/xhand_right_pick");
    for name in ["a_pick", "c_pick"] {
        let to = eps.join(name);
        std::fs::create_dir_all(&to).unwrap();
        for f in std::fs::read_dir(&src).unwrap() {
            let f = f.unwrap().path();
            std::fs::copy(&f, to.join(f.file_name().unwrap())).unwrap();
        }
    }
    // b_broken: an episode.json without arrays.
    std::fs::create_dir_all(eps.join("b_broken")).unwrap();
    std::fs::copy(src.join("episode.json"), eps.join("b_broken/episode.json")).unwrap();
    let input = eps.to_string_lossy().to_string();
    // The same directory given twice: every id repeats in the second copy.
    let dir = split_and_merge_equals_whole("dups", &["npy", &input, &input, "-N", "64"], 3);
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("merged/manifest.json")).unwrap()).unwrap();
    let skipped = m["skipped"].as_array().unwrap();
    assert_eq!(
        skipped.len(),
        4,
        "b_broken twice and a_pick, c_pick repeated: {skipped:?}"
    );
    assert!(
        skipped
            .iter()
            .filter(|s| s["reason"].as_str().unwrap().starts_with("duplicate"))
            .count()
            == 2
    );
    std::fs::remove_dir_all(dir).ok();
    std::fs::remove_dir_all(inputs).ok();
}

fn synthetic(episodes: usize, seconds: f64) -> SyntheticSource {
    let cb = Codebook::builtin().unwrap();
    SyntheticSource::new(
        SyntheticOptions {
            embodiments: vec!["xhand_right".into(), "inspire_right".into()],
            episodes,
            seconds,
            ..SyntheticOptions::default()
        },
        &cb,
    )
    .unwrap()
}

#[test]
fn estimates_match_the_frames_the_sources_load() {
    // Synthetic: the generator's own frame count.
    let s = synthetic(2, 3.0);
    for key in s.list().unwrap() {
        let frames = s.load(&key).unwrap()[0].positions.frames() as u64;
        assert_eq!(s.estimate_frames(&key), Some(frames), "{}", key.id);
    }
    // npy: the header of timestamps.npy against the full read of the episode.
    let npy = NpySource::new(vec![root().join("samples/npy")]);
    for key in npy.list().unwrap() {
        let frames = npy.load(&key).unwrap()[0].timestamps.len() as u64;
        assert_eq!(npy.estimate_frames(&key), Some(frames), "{}", key.id);
    }
    // zarr: meta/episode_ends as the DP3 layout defines it (rows of episode k: ends[k-1]..ends[k]), read
    // here from the committed store's JSON metadata and raw chunk independently of the source.
    let cb = Codebook::builtin().unwrap();
    let sim = SimSource::new(
        SimOptions {
            inputs: vec![root().join("samples/sim/adroit_door_expert.zarr")],
            preset: None,
            success: SuccessRule {
                keep_all: false,
                min_success_steps: 1,
                min_return: None,
            },
            keep_origin_points: false,
        },
        &cb,
    )
    .unwrap();
    let keys = sim.list().unwrap();
    let est: Vec<u64> = keys
        .iter()
        .map(|k| sim.estimate_frames(k).unwrap())
        .collect();
    let total: u64 = est.iter().sum();
    let rows = zarr_rows(&root().join("samples/sim/adroit_door_expert.zarr/data/action"));
    assert_eq!(total, rows, "episodes cover every row of data/action");
    let plan = Plan::build(&[&sim], 2).unwrap();
    assert!(plan.units.iter().all(|u| u.kind == EstimateKind::Frames));
}

/// Rows of a zarr v2 array, from its `.zarray` JSON (`shape[0]`).
fn zarr_rows(array: &Path) -> u64 {
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(array.join(".zarray")).unwrap()).unwrap();
    meta["shape"][0].as_u64().unwrap()
}

#[test]
fn plan_is_deterministic_balanced_and_covers_every_unit() {
    let s = synthetic(5, 2.0);
    let a = Plan::build(&[&s], 3).unwrap();
    let b = Plan::build(&[&s], 3).unwrap();
    assert_eq!(a, b);
    let all: BTreeSet<usize> = a.parts.iter().flat_map(|p| p.units.clone()).collect();
    assert_eq!(all.len(), a.units.len());
    assert_eq!(a.units.len(), 10);
    let loads: Vec<u64> = a.parts.iter().map(|p| p.estimate).collect();
    // Ten equal units in three parts: 4, 3, 3.
    assert_eq!(
        loads.iter().max().unwrap() - loads.iter().min().unwrap(),
        loads[0] / 4
    );
    let json = ok(&satdata(&[
        "plan",
        "synthetic",
        "-e",
        "xhand_right,inspire_right",
        "--episodes",
        "5",
        "--seconds",
        "2",
        "--out",
        "unused",
        "--parts",
        "3",
        "--json",
    ]));
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(
        v["plan_hash"], a.plan_hash,
        "the CLI plans what the library plans"
    );
    assert_eq!(v["parts"].as_array().unwrap().len(), 3);
}

#[test]
fn merge_refuses_mismatched_missing_and_repeated_parts() {
    let dir = tmp("refuse");
    let cb = Codebook::builtin().unwrap();
    let s = synthetic(2, 1.5);
    let mut o = common::small_options();
    let part = |i: usize, n: usize, o: &satdata::pipeline::IngestOptions| {
        let out = dir.join(format!("p{i}of{n}-{}", o.chunk.horizon));
        ingest_part(
            &[&s],
            &cb,
            &out,
            o,
            PartSpec::new(i, n).unwrap(),
            &NoProgress,
        )
        .unwrap();
        out
    };
    let (p0, p1) = (part(0, 2, &o), part(1, 2, &o));
    let rec = PartRecord::read(&p1).unwrap();
    assert_eq!(rec.part, PartSpec { index: 1, count: 2 });
    let hidden = NoProgress;
    let run = |parts: &[PathBuf], name: &str| {
        merge(parts, &dir.join(name), &MergeOptions::default(), &hidden)
    };
    match run(std::slice::from_ref(&p0), "m1") {
        Err(MergeError::Parts(m)) => assert!(m.contains("missing [1]"), "{m}"),
        other => panic!("expected a missing part, got {other:?}"),
    }
    match run(&[p0.clone(), p0.clone()], "m2") {
        Err(MergeError::Parts(m)) => assert!(m.contains("twice"), "{m}"),
        other => panic!("expected a repeated part, got {other:?}"),
    }
    o.chunk.horizon = 6;
    o.chunk.max_pad = 5;
    let other = part(1, 2, &o);
    match run(&[p0.clone(), other], "m3") {
        Err(MergeError::Mismatch { what, .. }) => assert_eq!(what, "params"),
        other => panic!("expected a params mismatch, got {other:?}"),
    }
    // A whole dataset is not a partial one.
    let whole = dir.join("whole");
    common::build(&[&s], &whole, &common::small_options());
    assert!(matches!(
        run(&[p0.clone(), whole], "m4"),
        Err(MergeError::Shard(_))
    ));
    // A part whose shard was cut short is refused, naming it.
    let mut bad = p1.clone();
    bad.set_file_name("p1-truncated");
    std::fs::create_dir_all(bad.join("shards")).unwrap();
    for (n, bytes) in tree(&p1) {
        let to = bad.join(&n);
        std::fs::create_dir_all(to.parent().unwrap()).unwrap();
        let keep = if n.ends_with(".parquet") {
            bytes.len() / 2
        } else {
            bytes.len()
        };
        std::fs::write(to, &bytes[..keep]).unwrap();
    }
    let e = run(&[p0.clone(), bad], "m5").unwrap_err().to_string();
    assert!(e.contains("p1-truncated") && e.contains("bytes"), "{e}");
    // The output may not be one of the parts.
    match merge(
        &[p0.clone(), p1.clone()],
        &p1,
        &MergeOptions { overwrite: true },
        &hidden,
    ) {
        Err(MergeError::Parts(m)) => {
            assert!(m.contains("both a partial dataset and the output"), "{m}")
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
    // And the right two parts merge.
    run(&[p1, p0], "ok").unwrap();
    std::fs::remove_dir_all(dir).ok();
}

#[cfg(feature = "stats")]
#[test]
fn partial_statistics_of_three_parts_merge_to_the_single_pass_statistics() {
    use satdata::stats::dataset::{
        GroupBy, StatsOptions, compute, compute_from_partials, compute_partial,
    };
    use satdata::stats::partial::PartialStats;
    let dir = tmp("stats");
    let s = synthetic(3, 2.0);
    let mut o = common::small_options();
    o.writer.row_group_rows = 16; // many row groups, cut unevenly into parts
    let ds = dir.join("ds");
    common::build(&[&s], &ds, &o);
    let datasets = vec![ds.clone()];
    let options = StatsOptions {
        by: GroupBy::Embodiment,
        allow_missing: false,
        ..Default::default()
    };
    let whole = compute(&datasets, &options).unwrap();
    let mut parts = Vec::new();
    for i in [2, 0, 1] {
        let path = dir.join(format!("part{i}.bin"));
        compute_partial(&datasets, &options, i, 3)
            .unwrap()
            .write(&path)
            .unwrap();
        parts.push(PartialStats::read(&path).unwrap());
    }
    assert_eq!(
        parts.iter().map(PartialStats::samples).sum::<u64>(),
        whole.rows
    );
    let merged = compute_from_partials(&datasets, &options, parts).unwrap();
    assert_eq!(merged, whole, "bit-identical statistics");
    // Two of three parts are refused.
    let two: Vec<PartialStats> = (0..2)
        .map(|i| PartialStats::read(&dir.join(format!("part{i}.bin"))).unwrap())
        .collect();
    assert!(compute_from_partials(&datasets, &options, two).is_err());
    // A truncated file is refused, naming it.
    let bytes = std::fs::read(dir.join("part1.bin")).unwrap();
    std::fs::write(dir.join("cut.bin"), &bytes[..bytes.len() - 3]).unwrap();
    let e = PartialStats::read(&dir.join("cut.bin"))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("cut.bin"), "{e}");

    // With an exact-values budget that holds only some streams: the shortest stay exact, the others are
    // sketched in every part alike, and the parts still merge to the single pass bit for bit.
    let sketched = |st: &satdata::stats::dataset::DatasetStats| -> (usize, usize) {
        let all: Vec<bool> = st
            .normalization
            .embodiments
            .iter()
            .flat_map(|e| e.joints.iter())
            .flat_map(|j| [Some(&j.position), j.action.as_ref(), j.delta.as_ref()])
            .flatten()
            .map(|s| s.sketched)
            .collect();
        (all.iter().filter(|&&x| x).count(), all.len())
    };
    assert_eq!(
        sketched(&whole).0,
        0,
        "the default budget holds this dataset"
    );
    // Room for every position (one per sample: the shortest streams) and for the shortest action stream.
    let joints = || {
        whole
            .normalization
            .embodiments
            .iter()
            .flat_map(|e| e.joints.iter())
    };
    let positions: u64 = joints().map(|j| j.position.count).sum();
    let shortest_action = joints()
        .filter_map(|j| j.action.as_ref().map(|a| a.count))
        .min()
        .unwrap();
    let budget = positions + shortest_action;
    let budgeted = StatsOptions {
        exact_budget: budget,
        ..options
    };
    let whole_b = compute(&datasets, &budgeted).unwrap();
    let (n, all) = sketched(&whole_b);
    assert!(
        n > 0 && n + joints().count() < all,
        "{n} of {all} streams sketched"
    );
    // Positions (one value per sample) are the shortest streams: they stay exact.
    assert!(
        whole_b
            .normalization
            .embodiments
            .iter()
            .flat_map(|e| e.joints.iter())
            .all(|j| !j.position.sketched)
    );
    let parts_b: Vec<PartialStats> = (0..3)
        .map(|i| compute_partial(&datasets, &budgeted, i, 3).unwrap())
        .collect();
    assert_eq!(
        compute_from_partials(&datasets, &budgeted, parts_b).unwrap(),
        whole_b
    );
    // Parts computed with another budget are refused.
    let parts_default: Vec<PartialStats> = (0..3)
        .map(|i| compute_partial(&datasets, &options, i, 3).unwrap())
        .collect();
    let e = compute_from_partials(&datasets, &budgeted, parts_default)
        .unwrap_err()
        .to_string();
    assert!(e.contains(&budget.to_string()), "{e}");
    std::fs::remove_dir_all(dir).ok();
}
