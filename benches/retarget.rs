//! Vector retargeting of a synthetic xHand recording (`samples/quest/xhand_right_keypoints.npy`: 240 frames
//! of human-sized keypoints in the xHand root frame with 1 mm noise, made from xHand motion whose joint
//! angles are in `xhand_right_keypoints_q.npy`), with the `xhand_right` config (5 wrist-to-fingertip
//! vectors, scaling 1.1, Huber delta 0.02, smoothing 0.004, no output filter): frames per second on one
//! thread and on all cores, and the fingertip-vector error. `bench/retarget_compare.py` runs
//! `dex_retargeting` on the same recording.

use std::hint::black_box;
use std::sync::Arc;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rayon::prelude::*;
use satdata::codebook::Codebook;
use satdata::retarget::config::RetargetConfig;
use satdata::retarget::kinematics::RobotModel;
use satdata::retarget::retargeter::Retargeter;
use satdata::retarget::trajectory::Stats;
use satdata::retarget::{KEYPOINTS, Keypoints};

struct Setup {
    config: RetargetConfig,
    model: Arc<RobotModel>,
    embodiment: satdata::codebook::Embodiment,
    frames: Vec<Keypoints>,
    truth: Vec<f64>,
}

fn setup() -> Setup {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("samples/quest");
    let satdata::npy::NpyArray { shape, values } =
        satdata::npy::read(&root.join("xhand_right_keypoints.npy")).expect("keypoints");
    assert_eq!(&shape[1..], &[KEYPOINTS, 3]);
    let frames = values
        .chunks_exact(3 * KEYPOINTS)
        .map(|f| {
            let mut k = [[0.0; 3]; KEYPOINTS];
            for (o, c) in k.iter_mut().zip(f.chunks_exact(3)) {
                *o = [c[0], c[1], c[2]];
            }
            k
        })
        .collect();
    let truth = satdata::npy::read(&root.join("xhand_right_keypoints_q.npy"))
        .expect("truth")
        .values;
    let cb = Codebook::builtin().expect("codebook");
    let mut config = RetargetConfig::builtin("xhand_right").expect("config");
    config.low_pass_alpha = 1.0;
    let embodiment = cb.embodiment(&config.embodiment).expect("xhand").clone();
    let model = Arc::new(config.load_model(&embodiment).expect("model"));
    Setup {
        config,
        model,
        embodiment,
        frames,
        truth,
    }
}

fn retargeter(s: &Setup) -> Retargeter {
    Retargeter::new(&s.config, s.model.clone(), &s.embodiment, None).expect("retargeter")
}

/// Retargets the whole recording from a fresh start; returns the summed objective (kept alive).
fn run(r: &mut Retargeter, frames: &[Keypoints]) -> f64 {
    r.reset();
    frames
        .iter()
        .map(|k| r.retarget_robot_frame(k).objective)
        .sum()
}

fn report_accuracy(s: &Setup) {
    let mut r = retargeter(s);
    r.reset();
    let mut errors = Vec::new();
    let mut joint_errors = Vec::new();
    let mut iterations = 0;
    let mut objective = 0.0;
    let mut data_term = 0.0;
    let delta = s.config.huber_delta;
    let d = s.embodiment.joints.len();
    for (k, frame) in s.frames.iter().enumerate() {
        let res = r.retarget_robot_frame(frame);
        iterations += res.iterations;
        objective += res.objective;
        let n = r.targets().len() as f64;
        for (robot, target) in r.robot_vectors().iter().zip(r.targets()) {
            let e = (robot - target).norm();
            errors.push(e * 1000.0);
            // torch SmoothL1Loss(beta=delta), averaged over the vectors: dex_retargeting's value.
            data_term += if e < delta {
                0.5 * e * e / delta
            } else {
                e - 0.5 * delta
            } / n;
        }
        for (j, q) in r.joints().iter().enumerate() {
            joint_errors.push((q - s.truth[k * d + j]).abs());
        }
    }
    let e = Stats::of(&errors);
    let j = Stats::of(&joint_errors);
    let frames = s.frames.len() as f64;
    println!(
        "retarget/xhand_right accuracy: fingertip-vector error mean {:.3} mm, p95 {:.3} mm, max {:.3} mm over {} vectors; joint error vs truth mean {:.4} rad, p95 {:.4} rad; mean objective {:.4e} (data term {:.4e}); {:.2} iterations/frame",
        e.mean,
        e.p95,
        e.max,
        errors.len(),
        j.mean,
        j.p95,
        objective / frames,
        data_term / frames,
        iterations as f64 / frames
    );
}

fn bench(c: &mut Criterion) {
    let s = setup();
    report_accuracy(&s);
    let n = s.frames.len();
    let mut group = c.benchmark_group("retarget");
    group.throughput(Throughput::Elements(n as u64));
    let mut r = retargeter(&s);
    group.bench_function("xhand_right/one_thread", |b| {
        b.iter(|| black_box(run(&mut r, &s.frames)))
    });
    // All cores: one independent copy of the recording per thread (hands are independent).
    let copies = rayon::current_num_threads();
    let mut pool: Vec<Retargeter> = (0..copies).map(|_| retargeter(&s)).collect();
    group.throughput(Throughput::Elements((n * copies) as u64));
    group.bench_function(format!("xhand_right/all_cores_{copies}_threads"), |b| {
        b.iter(|| black_box(pool.par_iter_mut().map(|r| run(r, &s.frames)).sum::<f64>()))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
