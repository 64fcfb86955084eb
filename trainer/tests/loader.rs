//! The streaming loader: epoch partition, determinism, exact resume, mixture proportions, batch contents,
//! normalization and bad input.

mod common;

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use satdata::episode::Domain;
use satdata::shard::{Dataset, SampleView};
use satdata_trainer::loader::{
    Batch, DatasetInput, Loader, LoaderError, LoaderOptions, Mixture, NormalizationMode, Remainder,
    ShardCheck, Weighting, instruction_id,
};

fn mixture(paths: &[&Path]) -> Mixture {
    Mixture {
        datasets: paths
            .iter()
            .map(|p| DatasetInput {
                path: p.to_path_buf(),
                weight: None,
            })
            .collect(),
        normalization: None,
    }
}

fn opts(batch: usize) -> LoaderOptions {
    LoaderOptions {
        batch_size: batch,
        window_rows: 40,
        seed: 7,
        ..LoaderOptions::default()
    }
}

/// (dataset, sample_id) of every sample of one epoch, in order.
fn epoch_ids(l: &mut Loader) -> Vec<(i64, i64)> {
    let mut out = Vec::new();
    while let Some(b) = l.next_batch().unwrap() {
        out.extend(b.dataset.iter().copied().zip(b.sample_id.iter().copied()));
    }
    out
}

fn rows(dir: &Path) -> u64 {
    Dataset::open(dir).unwrap().manifest.totals.samples
}

#[test]
fn union_over_ranks_is_exactly_one_epoch() {
    let tmp = tempfile::tempdir().unwrap();
    let d = common::mixed(&tmp.path().join("a"));
    let n = rows(&d);
    assert!(n > 150, "{n}");
    let m = mixture(&[&d]);
    for (world, remainder) in [
        (1, Remainder::Drop),
        (4, Remainder::Drop),
        (7, Remainder::Drop),
        (7, Remainder::Pad),
    ] {
        let mut all = Vec::new();
        let mut lens = Vec::new();
        for rank in 0..world {
            let mut l = Loader::open(
                &m,
                LoaderOptions {
                    rank,
                    world_size: world,
                    remainder,
                    ..opts(10)
                },
            )
            .unwrap();
            let ids = epoch_ids(&mut l);
            lens.push(ids.len());
            all.extend(ids);
        }
        assert!(lens.iter().all(|&x| x == lens[0]), "equal lengths {lens:?}");
        let mut unique = all.clone();
        unique.sort_unstable();
        unique.dedup();
        let w = world as u64;
        match remainder {
            Remainder::Drop => {
                assert_eq!(
                    unique.len(),
                    all.len(),
                    "nothing duplicated (world {world})"
                );
                assert_eq!(all.len() as u64, n / w * w, "floor(n / world) each");
            }
            Remainder::Pad => {
                assert_eq!(unique.len() as u64, n, "everything served");
                assert_eq!(all.len() as u64, n.div_ceil(w) * w);
            }
        }
        if world == 1 {
            let expect: Vec<(i64, i64)> = (0..n as i64).map(|i| (0, i)).collect();
            assert_eq!(unique, expect, "one epoch is every sample once");
        }
    }
}

#[test]
fn order_ignores_threads_prefetch_and_batch_size() {
    let tmp = tempfile::tempdir().unwrap();
    let d = common::mixed(&tmp.path().join("a"));
    let m = mixture(&[&d]);
    let run = |threads, prefetch, batch, seed| {
        let mut l = Loader::open(
            &m,
            LoaderOptions {
                threads,
                prefetch,
                seed,
                ..opts(batch)
            },
        )
        .unwrap();
        let e0 = epoch_ids(&mut l);
        let e1 = epoch_ids(&mut l);
        (e0, e1)
    };
    let a = run(1, 0, 7, 7);
    assert_eq!(a, run(2, 3, 64, 7));
    assert_eq!(a, run(3, 1, 1, 7));
    assert_ne!(a.0, a.1, "each epoch has its own order");
    assert_ne!(a.0, run(1, 0, 7, 8).0, "the seed changes the order");
    let natural: Vec<(i64, i64)> = (0..a.0.len() as i64).map(|i| (0, i)).collect();
    assert_ne!(a.0, natural, "shuffled");
}

#[test]
fn the_next_epoch_is_decoded_ahead() {
    let tmp = tempfile::tempdir().unwrap();
    let a = common::mixed(&tmp.path().join("a"));
    let b = common::mixed(&tmp.path().join("b"));
    for (paths, world, rank) in [(vec![&a], 1, 0), (vec![&a], 3, 2), (vec![&a, &b], 2, 1)] {
        let m = mixture(&paths.iter().map(|p| p.as_path()).collect::<Vec<_>>());
        let o = LoaderOptions {
            world_size: world,
            rank,
            weighting: if paths.len() > 1 {
                satdata_trainer::loader::Weighting::Datasets(vec![1.0, 3.0])
            } else {
                satdata_trainer::loader::Weighting::Natural
            },
            ..opts(8)
        };
        let mut l = Loader::open(&m, o.clone()).unwrap();
        let streams = l.streams().len() as u64;
        let epochs: Vec<_> = (0..3).map(|_| epoch_ids(&mut l)).collect();
        // Only the first window of each stream is waited for; every later one, the first windows of
        // epochs 1 and 2 included, was decoding while the one before it was served.
        assert_eq!(
            l.stats().windows_on_demand,
            streams,
            "{} dataset(s), rank {rank} of {world}",
            paths.len()
        );
        // And what is decoded ahead is what the next epoch serves: the same as without prefetching.
        let mut plain = Loader::open(&m, LoaderOptions { prefetch: 0, ..o }).unwrap();
        let expect: Vec<_> = (0..3).map(|_| epoch_ids(&mut plain)).collect();
        assert_eq!(epochs, expect);
        assert!(plain.stats().windows_on_demand > 3 * streams);
    }
}

#[test]
fn exact_resume_gives_byte_identical_batches() {
    let tmp = tempfile::tempdir().unwrap();
    let d = common::mixed(&tmp.path().join("a"));
    let m = mixture(&[&d]);
    let o = LoaderOptions {
        world_size: 2,
        rank: 1,
        ..opts(9)
    };
    let mut a = Loader::open(&m, o.clone()).unwrap();
    let per_epoch = a.batches_per_epoch() as usize;
    // Stop in the middle of the first epoch, and again across the epoch boundary.
    for stop in [3, per_epoch + 2] {
        let mut a = Loader::open(&m, o.clone()).unwrap();
        let mut took = 0;
        while took < stop {
            if a.next_batch().unwrap().is_some() {
                took += 1;
            }
        }
        let saved = a.state().to_json();
        let expect: Vec<Option<Batch>> = (0..per_epoch + 3)
            .map(|_| a.next_batch().unwrap())
            .collect();
        let mut b = Loader::open(&m, o.clone()).unwrap();
        b.load_state(&satdata_trainer::LoaderState::from_json(&saved).unwrap())
            .unwrap();
        let got: Vec<Option<Batch>> = (0..per_epoch + 3)
            .map(|_| b.next_batch().unwrap())
            .collect();
        assert_eq!(got, expect, "stop after {stop}");
    }
    // A state from other options is refused.
    let mut other = Loader::open(
        &m,
        LoaderOptions {
            seed: 1,
            ..o.clone()
        },
    )
    .unwrap();
    let err = other.load_state(&a.state()).unwrap_err();
    assert!(err.to_string().contains("fingerprint"), "{err}");
    let _ = a.next_batch();
}

#[test]
fn resume_with_another_world_size_neither_repeats_nor_skips() {
    let tmp = tempfile::tempdir().unwrap();
    let d = common::mixed(&tmp.path().join("a"));
    let n = rows(&d) as usize;
    let m = mixture(&[&d]);
    let mut seen: Vec<(i64, i64)> = Vec::new();
    // Two ranks take 4 batches of 5 each, then the job restarts on three ranks, then on two again.
    let mut state = None;
    for (world, batches) in [(2usize, Some(4)), (3, Some(3)), (2, None)] {
        let mut next_state = None;
        for rank in 0..world {
            let mut l = Loader::open(
                &m,
                LoaderOptions {
                    rank,
                    world_size: world,
                    ..opts(5)
                },
            )
            .unwrap();
            if let Some(s) = &state {
                l.load_state(s).unwrap();
            }
            let mut k = 0;
            while batches.is_none_or(|b| k < b) {
                let Some(b) = l.next_batch().unwrap() else {
                    break;
                };
                seen.extend(b.dataset.iter().copied().zip(b.sample_id.iter().copied()));
                k += 1;
            }
            next_state = Some(l.state());
        }
        state = next_state;
    }
    let mut unique = seen.clone();
    unique.sort_unstable();
    unique.dedup();
    assert_eq!(unique.len(), seen.len(), "no sample repeated");
    // Only the last split's remainder (fewer than 2 samples) may be left out.
    assert!(n - seen.len() < 2, "served {} of {n}", seen.len());
}

#[test]
fn mixture_proportions_match_the_weights_chi_square() {
    let tmp = tempfile::tempdir().unwrap();
    let a = common::dataset(
        &tmp.path().join("a"),
        &["xhand_right"],
        2,
        2.0,
        false,
        16,
        1 << 30,
        None,
        1,
    );
    let b = common::dataset(
        &tmp.path().join("b"),
        &["inspire_right"],
        1,
        2.0,
        false,
        16,
        1 << 30,
        None,
        2,
    );
    let c = common::dataset(
        &tmp.path().join("c"),
        &["sat_rig"],
        1,
        4.0,
        false,
        16,
        1 << 30,
        None,
        3,
    );
    let m = mixture(&[&a, &b, &c]);
    // Chi-square with 2 degrees of freedom: 99.9% quantile 13.82.
    let chi2 = |counts: &[u64], p: &[f64]| -> f64 {
        let total: u64 = counts.iter().sum();
        counts
            .iter()
            .zip(p)
            .map(|(&c, &p)| (c as f64 - p * total as f64).powi(2) / (p * total as f64))
            .sum()
    };
    let draw = |o: LoaderOptions, total: u64| -> (Vec<u64>, Vec<f64>) {
        let mut l = Loader::open(
            &m,
            LoaderOptions {
                epoch_samples: Some(total),
                batch_size: 1000,
                ..o
            },
        )
        .unwrap();
        let p: Vec<f64> = l.streams().iter().map(|s| s.probability).collect();
        let mut counts = vec![0u64; 3];
        while let Some(batch) = l.next_batch().unwrap() {
            for &d in &batch.dataset {
                counts[d as usize] += 1;
            }
        }
        assert_eq!(counts.iter().sum::<u64>(), total);
        (counts, p)
    };
    let (counts, p) = draw(
        LoaderOptions {
            weighting: Weighting::Datasets(vec![5.0, 3.0, 2.0]),
            ..opts(1)
        },
        100_000,
    );
    assert_eq!(p, vec![0.5, 0.3, 0.2]);
    assert!(chi2(&counts, &p) < 13.82, "{counts:?}");
    // Temperature 2: p ∝ sqrt(n).
    let n: Vec<f64> = [&a, &b, &c].iter().map(|d| rows(d) as f64).collect();
    let s: f64 = n.iter().map(|x| x.sqrt()).sum();
    let (counts, p) = draw(
        LoaderOptions {
            temperature: 2.0,
            ..opts(1)
        },
        30_000,
    );
    for (pi, ni) in p.iter().zip(&n) {
        assert!((pi - ni.sqrt() / s).abs() < 1e-12);
    }
    assert!(chi2(&counts, &p) < 13.82, "{counts:?}");
    // A wrong set of probabilities is rejected by the same test: the check can fail.
    assert!(chi2(&counts, &[0.34, 0.33, 0.33]) > 13.82 || (p[0] - 0.34).abs() < 0.01);
}

#[test]
fn domain_weights_draw_by_domain() {
    let tmp = tempfile::tempdir().unwrap();
    let a = common::dataset(
        &tmp.path().join("a"),
        &["xhand_right"],
        2,
        2.0,
        false,
        16,
        1 << 30,
        Some(Domain::Robot),
        1,
    );
    let b = common::dataset(
        &tmp.path().join("b"),
        &["inspire_right", "xhand_right"],
        1,
        2.0,
        false,
        16,
        1 << 30,
        Some(Domain::Sim),
        2,
    );
    let m = mixture(&[&a, &b]);
    let w: BTreeMap<String, f64> = [("robot".to_string(), 1.0), ("sim".to_string(), 3.0)].into();
    let mut l = Loader::open(
        &m,
        LoaderOptions {
            weighting: Weighting::Domains(w),
            epoch_samples: Some(20_000),
            ..opts(500)
        },
    )
    .unwrap();
    let mut counts = [0u64; 3];
    while let Some(batch) = l.next_batch().unwrap() {
        for &d in &batch.domain {
            counts[d as usize] += 1;
        }
    }
    // 1 degree of freedom: 99.9% quantile 10.83.
    let chi2 = (counts[1] as f64 - 5000.0).powi(2) / 5000.0
        + (counts[2] as f64 - 15000.0).powi(2) / 15000.0;
    assert!(chi2 < 10.83, "{counts:?}");
    // Embodiment weights that name an embodiment the data lacks are an error naming it.
    let w: BTreeMap<String, f64> = [("shadow_right".to_string(), 1.0)].into();
    let err = Loader::open(
        &m,
        LoaderOptions {
            weighting: Weighting::Embodiments(w),
            ..opts(5)
        },
    )
    .err()
    .unwrap();
    assert!(err.to_string().contains("shadow_right"), "{err}");
}

#[test]
fn batches_hold_the_stored_rows_padded() {
    let tmp = tempfile::tempdir().unwrap();
    let d = common::mixed(&tmp.path().join("a"));
    let ds = Dataset::open(&d).unwrap();
    // Every stored sample through the library's general row decoder.
    let mut by_id = HashMap::new();
    for r in ds.readers().unwrap() {
        for b in r.batches(None, 1000).unwrap() {
            let b = b.unwrap();
            let ids = b
                .column_by_name("sample_id")
                .unwrap()
                .as_any()
                .downcast_ref::<arrow_array::UInt64Array>()
                .unwrap()
                .clone();
            for (i, s) in SampleView::new(&b, r.path())
                .samples()
                .unwrap()
                .into_iter()
                .enumerate()
            {
                by_id.insert(ids.value(i) as i64, s);
            }
        }
    }
    let m = mixture(&[&d]);
    let mut l = Loader::open(
        &m,
        LoaderOptions {
            points: Some(16),
            colors: true,
            ..opts(32)
        },
    )
    .unwrap();
    let (t, to, mm) = (8usize, 2usize, 16usize);
    let mut checked = 0;
    let mut saw_padding = false;
    while let Some(b) = l.next_batch().unwrap() {
        let dm = b.max_joints;
        assert_eq!(b.actions.len(), b.size * dm * t);
        assert_eq!(b.points.len(), b.size * to * mm * 3);
        for i in 0..b.size {
            let s = &by_id[&b.sample_id[i]];
            let da = s.tokens.len();
            saw_padding |= da < dm;
            for k in 0..dm {
                let tok = i * dm + k;
                assert_eq!(b.token_mask[tok], k < da);
                if k < da {
                    assert_eq!(
                        &b.actions[tok * t..(tok + 1) * t],
                        &s.actions[k * t..(k + 1) * t]
                    );
                    assert_eq!(b.state[tok], s.state[k]);
                    assert_eq!(
                        &b.ids[tok * 3..tok * 3 + 3],
                        &[
                            i64::from(s.tokens.embodiment[k]),
                            i64::from(s.tokens.function[k]),
                            i64::from(s.tokens.rotation[k])
                        ]
                    );
                } else {
                    assert!(b.actions[tok * t..(tok + 1) * t].iter().all(|&v| v == 0.0));
                    assert_eq!(&b.ids[tok * 3..tok * 3 + 3], &[0, 0, 0]);
                }
            }
            for s2 in 0..t {
                assert_eq!(b.action_mask[i * t + s2], s.action_mask[s2]);
            }
            assert_eq!(b.embodiment[i], i64::from(s.embodiment_id));
            assert_eq!(b.domain[i], s.domain as u8);
            assert_eq!(b.instruction[i].as_deref(), s.instruction.as_deref());
            assert_eq!(
                b.instruction_id[i],
                s.instruction.as_deref().map_or(-1, instruction_id)
            );
            if let Some(clouds) = &s.clouds {
                for (f, c) in clouds.iter().enumerate() {
                    let Some(c) = c else { continue };
                    assert_eq!(b.point_counts[i * to + f] as usize, c.count.min(mm));
                    let got = &b.points[(i * to + f) * mm * 3..(i * to + f + 1) * mm * 3];
                    let want: Vec<f32> = c.xyz[..mm].iter().flatten().copied().collect();
                    assert_eq!(got, &want[..], "the first M points of the FPS order");
                }
            }
            checked += 1;
        }
    }
    assert_eq!(checked as u64, rows(&d));
    assert!(saw_padding);
    // The instruction id is the SHA-256 prefix (`printf %s 'pick up the red ball' | sha256sum`:
    // 5989e00ca028638b...), shifted right by one bit.
    assert_eq!(
        instruction_id("pick up the red ball"),
        (0x5989_e00c_a028_638bu64 >> 1) as i64
    );
}

fn write_normalization(dir: &Path) -> PathBuf {
    // Statistics in the `schemas/normalization-v1.md` layout, from the stored rows (min/max/mean/std/quantiles
    // computed here in the plain way: sort, interpolate).
    let ds = Dataset::open(dir).unwrap();
    let mut pos: BTreeMap<(u16, u16), Vec<f64>> = BTreeMap::new();
    let mut act: BTreeMap<(u16, u16), Vec<f64>> = BTreeMap::new();
    for r in ds.readers().unwrap() {
        for b in r.batches(None, 1000).unwrap() {
            for s in SampleView::new(&b.unwrap(), r.path()).samples().unwrap() {
                let t = s.action_mask.len();
                for (k, &j) in s.tokens.index.iter().enumerate() {
                    pos.entry((s.embodiment_id, j))
                        .or_default()
                        .push(f64::from(s.state[k]));
                    for st in 0..t {
                        if s.action_mask[st] {
                            act.entry((s.embodiment_id, j))
                                .or_default()
                                .push(f64::from(s.actions[k * t + st]));
                        }
                    }
                }
            }
        }
    }
    let block = |v: &Vec<f64>| {
        let mut v = v.clone();
        v.sort_by(f64::total_cmp);
        let q = |p: f64| {
            let x = p * (v.len() - 1) as f64;
            let (lo, hi) = (x.floor() as usize, x.ceil() as usize);
            v[lo] + (v[hi] - v[lo]) * (x - lo as f64)
        };
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let std = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (v.len().max(2) - 1) as f64)
            .sqrt();
        serde_json::json!({"count": v.len(), "min": v[0], "max": v[v.len()-1], "mean": mean, "std": std,
                           "q01": q(0.01), "q50": q(0.5), "q99": q(0.99)})
    };
    let mut embodiments: BTreeMap<u16, Vec<serde_json::Value>> = BTreeMap::new();
    for (&(e, j), v) in &pos {
        embodiments.entry(e).or_default().push(serde_json::json!({
            "index": j, "name": format!("j{j}"), "lower": -1.0, "upper": 1.0,
            "position": block(v), "action": block(&act[&(e, j)])}));
    }
    let doc = serde_json::json!({
        "format": "satdata-normalization", "version": 1, "quantiles": "exact", "datasets": [dir],
        "embodiments": embodiments.iter().map(|(e, j)| serde_json::json!({"id": e, "name": format!("e{e}"), "joints": j})).collect::<Vec<_>>()
    });
    let p = dir.join("stats/normalization.json");
    std::fs::write(&p, serde_json::to_string_pretty(&doc).unwrap()).unwrap();
    p
}

#[test]
fn normalize_then_denormalize_is_the_identity() {
    let tmp = tempfile::tempdir().unwrap();
    let d = common::mixed(&tmp.path().join("a"));
    let stats = write_normalization(&d);
    let m = mixture(&[&d]);
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    let lookup = |e: i64, j: i64, block: &str, key: &str| -> f64 {
        let em = doc["embodiments"]
            .as_array()
            .unwrap()
            .iter()
            .find(|x| x["id"] == e)
            .unwrap();
        let jt = em["joints"]
            .as_array()
            .unwrap()
            .iter()
            .find(|x| x["index"] == j)
            .unwrap();
        jt[block][key].as_f64().unwrap()
    };
    for mode in [
        NormalizationMode::Quantile,
        NormalizationMode::MinMax,
        NormalizationMode::MeanStd,
    ] {
        let mut raw = Loader::open(&m, opts(16)).unwrap();
        let mut norm = Loader::open(
            &m,
            LoaderOptions {
                normalize: Some(mode),
                ..opts(16)
            },
        )
        .unwrap();
        let (mut worst, mut inside) = (0.0f32, 0usize);
        while let Some(r) = raw.next_batch().unwrap() {
            let mut n = norm.next_batch().unwrap().unwrap();
            assert_eq!(n.sample_id, r.sample_id);
            // Forward map against the formula of schemas/normalization-v1.md + the loader docs.
            let t = r.horizon;
            for tok in (0..r.size * r.max_joints).filter(|&k| r.token_mask[k]) {
                let (e, j) = (r.embodiment[tok / r.max_joints], r.joint_index[tok]);
                let (lo, hi) = match mode {
                    NormalizationMode::Quantile => {
                        (lookup(e, j, "action", "q01"), lookup(e, j, "action", "q99"))
                    }
                    NormalizationMode::MinMax => {
                        (lookup(e, j, "action", "min"), lookup(e, j, "action", "max"))
                    }
                    NormalizationMode::MeanStd => {
                        let (mu, sd) = (
                            lookup(e, j, "action", "mean"),
                            lookup(e, j, "action", "std"),
                        );
                        (mu - sd, mu + sd)
                    }
                };
                let x = f64::from(r.actions[tok * t]);
                let want = if hi - lo > 2e-12 {
                    2.0 * (x - lo) / (hi - lo) - 1.0
                } else {
                    x - lo
                };
                assert!(
                    (f64::from(n.actions[tok * t]) - want).abs() < 1e-5 * want.abs().max(1.0),
                    "{x} -> {} vs {want}",
                    n.actions[tok * t]
                );
                if mode == NormalizationMode::MinMax {
                    inside += usize::from(n.actions[tok * t].abs() <= 1.0 + 1e-6);
                }
            }
            norm.denormalize(&mut n).unwrap();
            for (a, b) in n
                .actions
                .iter()
                .zip(&r.actions)
                .chain(n.state.iter().zip(&r.state))
            {
                let ulp = f32::EPSILON * b.abs().max(f32::MIN_POSITIVE);
                worst = worst.max((a - b).abs() / ulp.max(f32::EPSILON * 1e-3));
                assert!(
                    (a - b).abs() <= 4.0 * f32::EPSILON * b.abs() + 1e-7,
                    "{a} vs {b}"
                );
            }
        }
        if mode == NormalizationMode::MinMax {
            assert!(inside > 0);
        }
        eprintln!("{mode:?}: worst round trip {worst:.2} ulp");
    }
    // A joint without statistics is an error naming the embodiment and joint.
    let text = std::fs::read_to_string(&stats).unwrap();
    let mut doc: serde_json::Value = serde_json::from_str(&text).unwrap();
    doc["embodiments"].as_array_mut().unwrap()[0]["joints"]
        .as_array_mut()
        .unwrap()
        .remove(0);
    std::fs::write(&stats, doc.to_string()).unwrap();
    let mut l = Loader::open(
        &m,
        LoaderOptions {
            normalize: Some(NormalizationMode::Quantile),
            ..opts(500)
        },
    )
    .unwrap();
    let err = l.next_batch().unwrap_err();
    assert!(
        matches!(err, LoaderError::MissingStatistics { .. }),
        "{err}"
    );
}

fn corrupt(path: &Path, at: u64) {
    let mut bytes = std::fs::read(path).unwrap();
    let i = (at as usize).min(bytes.len() - 1);
    bytes[i] ^= 0x5a;
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn bad_shards_are_reported_with_their_file_and_skipped_on_request() {
    let tmp = tempfile::tempdir().unwrap();
    let d = common::mixed(&tmp.path().join("a"));
    let ds = Dataset::open(&d).unwrap();
    assert!(ds.manifest.shards.len() >= 3);
    let victim = d.join(&ds.manifest.shards[1].file);
    let victim_rows = ds.manifest.shards[1].rows;
    corrupt(&victim, ds.manifest.shards[1].bytes / 2);
    let m = mixture(&[&d]);
    // Default: fatal, with the file and the reason.
    let err = Loader::open(&m, opts(8)).err().unwrap();
    let text = err.to_string();
    assert!(
        text.contains("shard-00001.parquet") && text.contains("SHA-256"),
        "{text}"
    );
    // Skipped on request, counted, and every other sample still served once.
    let mut l = Loader::open(
        &m,
        LoaderOptions {
            skip_bad_shards: true,
            ..opts(8)
        },
    )
    .unwrap();
    assert_eq!(l.stats().bad_shards.len(), 1);
    assert!(
        l.stats().bad_shards[0]
            .path
            .ends_with("shards/shard-00001.parquet")
    );
    let ids = epoch_ids(&mut l);
    assert_eq!(ids.len() as u64, rows(&d) - victim_rows);
    // Truncated: the size no longer matches the manifest (also without the checksum).
    let bytes = std::fs::read(&victim).unwrap();
    std::fs::write(&victim, &bytes[..bytes.len() / 3]).unwrap();
    for check in [ShardCheck::Sha256, ShardCheck::Footer] {
        let err = Loader::open(&m, LoaderOptions { check, ..opts(8) })
            .err()
            .unwrap();
        assert!(err.to_string().contains("truncated"), "{err}");
    }
    // A corrupt page with the checksum check off and the size intact: a decode error or a row that fails
    // validation, never a panic; with skip_bad_shards the row group is left out and counted.
    std::fs::write(&victim, &bytes).unwrap();
    let size = bytes.len() as u64;
    for k in 1..6 {
        corrupt(&victim, size * k / 8);
    }
    let mut l = Loader::open(
        &m,
        LoaderOptions {
            check: ShardCheck::Footer,
            skip_bad_shards: true,
            ..opts(8)
        },
    );
    if let Ok(l) = &mut l {
        let served = epoch_ids(l).len() as u64;
        assert!(served <= rows(&d));
        assert_eq!(served + l.stats().skipped_samples, rows(&d));
    }
}

#[test]
fn bad_inputs_are_clear_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let a = common::mixed(&tmp.path().join("a"));
    let missing = tmp.path().join("nope");
    let err = Loader::open(&mixture(&[&missing]), opts(4)).err().unwrap();
    assert!(
        err.to_string().contains("nope") && err.to_string().contains("manifest"),
        "{err}"
    );
    // Another format version.
    let v2 = tmp.path().join("v2");
    std::fs::create_dir_all(&v2).unwrap();
    let text = std::fs::read_to_string(a.join("manifest.json")).unwrap();
    std::fs::write(
        v2.join("manifest.json"),
        text.replace("\"format_version\": 1", "\"format_version\": 2"),
    )
    .unwrap();
    let err = Loader::open(&mixture(&[&v2]), opts(4)).err().unwrap();
    assert!(err.to_string().contains("format version 2"), "{err}");
    // Another T: both datasets named.
    let cb = satdata::codebook::Codebook::builtin().unwrap();
    let src = satdata::sources::synthetic::SyntheticSource::new(Default::default(), &cb).unwrap();
    let b = tmp.path().join("t16");
    let mut o = satdata::pipeline::IngestOptions::default();
    o.clouds.points = 64;
    satdata::pipeline::ingest(&[&src], &cb, &b, &o, &satdata::progress::NoProgress).unwrap();
    let err = Loader::open(&mixture(&[&a, &b]), opts(4)).err().unwrap();
    let text = err.to_string();
    assert!(
        text.contains("horizon T") && text.contains("t16") && text.contains(a.to_str().unwrap()),
        "{text}"
    );
    // Options.
    for o in [
        LoaderOptions {
            rank: 2,
            world_size: 2,
            ..opts(4)
        },
        LoaderOptions {
            points: Some(65),
            ..opts(4)
        },
        LoaderOptions {
            batch_size: 0,
            ..opts(4)
        },
        LoaderOptions {
            weighting: Weighting::Datasets(vec![1.0, 2.0]),
            ..opts(4)
        },
    ] {
        let err = Loader::open(&mixture(&[&a]), o).err().unwrap();
        assert!(matches!(err, LoaderError::InvalidOption { .. }), "{err}");
    }
    // A mixture file with weights and relative paths.
    let mix = tmp.path().join("mix.json");
    std::fs::write(
        &mix,
        r#"{"format": "satdata-mixture", "version": 1, "datasets": [{"path": "a", "weight": 2}]}"#,
    )
    .unwrap();
    let m = Mixture::from_paths(std::slice::from_ref(&mix)).unwrap();
    assert_eq!(m.datasets[0].path, tmp.path().join("a"));
    assert_eq!(m.datasets[0].weight, Some(2.0));
    std::fs::write(
        &mix,
        r#"{"format": "satdata-mixture", "version": 3, "datasets": []}"#,
    )
    .unwrap();
    let err = Mixture::from_paths(&[mix]).err().unwrap();
    assert!(err.to_string().contains("version 3"), "{err}");
}

#[test]
fn shuffle_keeps_few_consecutive_samples_of_one_episode() {
    let tmp = tempfile::tempdir().unwrap();
    let d = common::dataset(
        &tmp.path().join("a"),
        &["xhand_right", "inspire_right"],
        8,
        2.0,
        false,
        16,
        1 << 30,
        None,
        4,
    );
    // Episode of every sample, from the stored rows.
    let ds = Dataset::open(&d).unwrap();
    let mut episode = HashMap::new();
    for r in ds.readers().unwrap() {
        for b in r.batches(Some(&["sample_id", "episode_id"]), 1000).unwrap() {
            let b = b.unwrap();
            let v = SampleView::new(&b, r.path());
            let ids = v
                .primitive::<arrow_array::types::UInt64Type>("sample_id")
                .unwrap();
            for (i, e) in v.strings("episode_id").unwrap().into_iter().enumerate() {
                episode.insert(ids.value(i) as i64, e.unwrap());
            }
        }
    }
    let mut l = Loader::open(
        &mixture(&[&d]),
        LoaderOptions {
            window_rows: 128,
            ..opts(64)
        },
    )
    .unwrap();
    let ids = epoch_ids(&mut l);
    let same = ids
        .windows(2)
        .filter(|w| episode[&w[0].1] == episode[&w[1].1])
        .count() as f64
        / (ids.len() - 1) as f64;
    let mut sizes: HashMap<&String, f64> = HashMap::new();
    for e in episode.values() {
        *sizes.entry(e).or_default() += 1.0;
    }
    let n = episode.len() as f64;
    let expected: f64 = sizes.values().map(|&k| k / n * (k - 1.0) / (n - 1.0)).sum();
    eprintln!(
        "same-episode neighbours: {same:.4}, full shuffle {expected:.4}, unshuffled {:.4}",
        1.0 - sizes.len() as f64 / n
    );
    // 16 episodes of 60 samples, windows of 128: about 1/3 of a window's samples share the neighbour's episode
    // at most; unshuffled it would be 0.98.
    assert!(same < 0.3, "{same}");
}

/// Episode (segment suffix removed) of every (dataset 0, sample_id), read with the library's reader.
fn episode_of(dir: &Path) -> HashMap<i64, String> {
    let ds = Dataset::open(dir).unwrap();
    let mut out = HashMap::new();
    for reader in ds.readers().unwrap() {
        for b in reader.batches(None, 1024).unwrap() {
            let b = b.unwrap();
            let v = SampleView::new(&b, reader.path());
            let ids = v
                .primitive::<arrow_array::types::UInt64Type>("sample_id")
                .unwrap();
            for (i, e) in v.strings("episode_id").unwrap().into_iter().enumerate() {
                let e = e.unwrap();
                let key = e.split("#seg").next().unwrap().to_string();
                out.insert(ids.value(i) as i64, key);
            }
        }
    }
    out
}

#[test]
fn episode_filters_split_an_epoch_by_episode() {
    use satdata_trainer::loader::EpisodeFilter;
    use std::collections::BTreeSet;
    let tmp = tempfile::tempdir().unwrap();
    let d = common::mixed(&tmp.path().join("a"));
    let m = mixture(&[&d]);
    let truth = episode_of(&d);
    let all = Loader::open(&m, opts(16)).unwrap();
    let listed = all.episodes().unwrap();
    let expected: BTreeSet<String> = truth.values().cloned().collect();
    assert_eq!(listed, vec![expected.clone()]);
    assert!(expected.len() >= 4, "{expected:?}");
    // Hold out every other episode.
    let held: BTreeSet<(usize, String)> = expected
        .iter()
        .step_by(2)
        .map(|e| (0usize, e.clone()))
        .collect();
    for weighting in [
        Weighting::Natural,
        Weighting::Embodiments(
            ["xhand_right", "inspire_right", "sat_rig"]
                .iter()
                .map(|e| (e.to_string(), 1.0))
                .collect(),
        ),
    ] {
        let open = |f: EpisodeFilter| {
            Loader::open(
                &m,
                LoaderOptions {
                    episodes: Some(f),
                    weighting: weighting.clone(),
                    epoch_samples: Some(200),
                    ..opts(16)
                },
            )
            .unwrap()
        };
        let mut inc = open(EpisodeFilter::include(held.clone()));
        let mut exc = open(EpisodeFilter::exclude(held.clone()));
        let (a, b) = (epoch_ids(&mut inc), epoch_ids(&mut exc));
        assert!(!a.is_empty() && !b.is_empty());
        for (_, s) in &a {
            assert!(held.contains(&(0, truth[s].clone())), "{s} is not held out");
        }
        for (_, s) in &b {
            assert!(!held.contains(&(0, truth[s].clone())), "{s} is held out");
        }
        // The two filters have different fingerprints: a state of one does not resume the other.
        assert!(exc.load_state(&inc.state()).is_err());
    }
    // Natural weighting: include + exclude serve every sample exactly once.
    let open = |f: EpisodeFilter| {
        Loader::open(
            &m,
            LoaderOptions {
                episodes: Some(f),
                ..opts(16)
            },
        )
        .unwrap()
    };
    let mut ids = epoch_ids(&mut open(EpisodeFilter::include(held.clone())));
    ids.extend(epoch_ids(&mut open(EpisodeFilter::exclude(held.clone()))));
    ids.sort();
    let mut want: Vec<(i64, i64)> = truth.keys().map(|&s| (0, s)).collect();
    want.sort();
    assert_eq!(ids, want);
}

#[test]
fn row_groups_read_in_one_piece_equal_the_file_reads() {
    use satdata_format::shard::ShardReader;
    let tmp = tempfile::tempdir().unwrap();
    let d = common::mixed(&tmp.path().join("a"));
    let shard = Dataset::open(&d).unwrap().shard_paths()[0].clone();
    let r = ShardReader::open(&shard).unwrap();
    assert!(r.num_row_groups() > 1);
    let some = ["sample_id", "actions", "points"];
    for g in 0..r.num_row_groups() {
        let footer = r.row_group_footer(g).unwrap();
        assert_eq!((footer.index(), footer.rows()), (g, r.row_group_rows(g)));
        // The footer rebuilt from the reader's compact index reads what the parquet crate reads through
        // the whole footer of the file.
        let direct = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(
            std::fs::File::open(&shard).unwrap(),
        )
        .unwrap()
        .with_row_groups(vec![g])
        .with_batch_size(r.row_group_rows(g) as usize)
        .build()
        .unwrap()
        .next()
        .unwrap()
        .unwrap();
        assert_eq!(direct, r.read_row_group(g, None).unwrap());
        // And each column chunk keeps what readers use from the footer: byte range, value count (buffer
        // sizes), codec and dictionary page.
        let file =
            parquet::file::reader::SerializedFileReader::new(std::fs::File::open(&shard).unwrap())
                .unwrap();
        let whole = parquet::file::reader::FileReader::metadata(&file).row_group(g);
        let rebuilt = footer.parquet().row_group(0);
        assert_eq!(rebuilt.num_columns(), whole.num_columns());
        for (a, b) in rebuilt.columns().iter().zip(whole.columns()) {
            assert_eq!(
                (
                    a.byte_range(),
                    a.num_values(),
                    a.compression(),
                    a.dictionary_page_offset()
                ),
                (
                    b.byte_range(),
                    b.num_values(),
                    b.compression(),
                    b.dictionary_page_offset()
                ),
                "{}",
                b.column_path()
            );
        }
        let all = r.row_group_bytes(g, None).unwrap();
        assert_eq!(
            r.read_row_group_from(&all, &footer, None).unwrap(),
            r.read_row_group(g, None).unwrap()
        );
        let part = r.row_group_bytes(g, Some(&some)).unwrap();
        assert_eq!(
            r.read_row_group_from(&part, &footer, Some(&some)).unwrap(),
            r.read_row_group(g, Some(&some)).unwrap()
        );
    }
    // A column whose chunk was not read is an error, not a misread or a panic.
    let first = r.row_group_bytes(0, Some(&["sample_id"])).unwrap();
    let err = r
        .read_row_group_from(
            &first,
            &r.row_group_footer(0).unwrap(),
            Some(&["instruction"]),
        )
        .unwrap_err()
        .to_string();
    assert!(err.contains("outside the row group's bytes"), "{err}");
    assert!(r.row_group_footer(999).is_err());
    assert!(r.row_group_bytes(999, None).is_err());
    // A shard truncated after its footer was read: the error names the file.
    let bytes = std::fs::read(&shard).unwrap();
    std::fs::write(&shard, &bytes[..bytes.len() / 2]).unwrap();
    let last = r.num_row_groups() - 1;
    let err = r.row_group_bytes(last, None).err().unwrap().to_string();
    assert!(err.contains(&shard.display().to_string()), "{err}");
}
