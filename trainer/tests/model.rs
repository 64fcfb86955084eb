//! The Structural Action Transformer: sizes against the paper, padding invariance, the attention mask,
//! overfitting a fixed batch, and loading a T5 encoder.

mod common;

use std::path::PathBuf;

use candle_core::{Device, Tensor};
use satdata_trainer::model::batch::stack;
use satdata_trainer::model::dit::attention_bias;
use satdata_trainer::model::{ActionTarget, ModelBatch, Prediction, Rng, Sat, TauDistribution};
use satdata_trainer::train::source::BatchSource;
use satdata_trainer::train::{MemorySource, RunConfig, Trainer};

fn configs_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("configs")
}

/// Published parameter counts of SAT (paper, model-size table, excluding T5), by d_feat.
const PAPER: [(usize, f64); 5] = [
    (16, 4.71),
    (32, 8.65),
    (64, 19.36),
    (128, 52.08),
    (256, 162.74),
];

#[test]
fn config_parameter_counts_are_within_15_percent_of_the_paper() {
    for (d, paper) in PAPER {
        let cfg = RunConfig::read(&configs_dir().join(format!("sat-d{d}.toml"))).unwrap();
        assert_eq!(cfg.model.d_feat, d);
        let model = Sat::build(&cfg.model, None, &Device::Cpu).unwrap();
        let m = model.parameter_count() as f64 / 1e6;
        let rel = m / paper - 1.0;
        println!(
            "d_feat {d}: {m:.2} M parameters, paper {paper} M ({:+.1}%)",
            rel * 100.0
        );
        assert!(
            rel.abs() < 0.15,
            "d_feat {d}: {m:.2} M vs the paper's {paper} M"
        );
    }
}

#[test]
fn padding_does_not_change_a_samples_loss() {
    let cfg = common::tiny_config();
    let dev = Device::Cpu;
    let model = Sat::new(&cfg, None, &dev, 7).unwrap();
    let mut rng = Rng::new(3);
    let samples: Vec<_> = [12usize, 24, 38, 54]
        .iter()
        .enumerate()
        .map(|(i, &d)| common::sample(&mut rng, &cfg, d, (i == 2).then_some(1)))
        .collect();
    let refs: Vec<_> = samples.iter().collect();
    let batch = stack(&refs).unwrap();
    assert_eq!((batch.batch_size, batch.d_max), (4, 54));
    let t = cfg.horizon;
    let mut noise_rng = Rng::new(11);
    let noise = noise_rng.normals(4 * 54 * t);
    let tau = [0.1f32, 0.5, 0.8, 0.33];
    let mb = ModelBatch::from_host(&batch, cfg.points, &dev).unwrap();
    let mixed = model.flow_loss(&mb, &noise, &tau, None).unwrap();
    let mixed = mixed.per_sample.to_vec1::<f32>().unwrap();
    for (i, s) in samples.iter().enumerate() {
        let d = s.d_max;
        // The same noise on the real tokens; the padded rows had other values.
        let own: Vec<f32> = noise[i * 54 * t..i * 54 * t + d * t].to_vec();
        let one = ModelBatch::from_host(s, cfg.points, &dev).unwrap();
        let alone = model.flow_loss(&one, &own, &tau[i..i + 1], None).unwrap();
        let alone = alone.per_sample.to_vec1::<f32>().unwrap()[0];
        assert!(
            (alone - mixed[i]).abs() < 1e-5,
            "D_a {d}: alone {alone}, padded in the batch {}",
            mixed[i]
        );
    }
    // Changing what sits in the padding changes nothing for the real tokens.
    let mut noisy_pad = batch.clone();
    for (k, v) in noisy_pad.actions.iter_mut().enumerate() {
        if !noisy_pad.token_mask[k / t] {
            *v = 5.0;
        }
    }
    for (k, v) in noisy_pad.state.iter_mut().enumerate() {
        if !noisy_pad.token_mask[k] {
            *v = -3.0;
        }
    }
    let mb2 = ModelBatch::from_host(&noisy_pad, cfg.points, &dev).unwrap();
    let again = model.flow_loss(&mb2, &noise, &tau, None).unwrap();
    let again = again.per_sample.to_vec1::<f32>().unwrap();
    for i in 0..4 {
        assert!((again[i] - mixed[i]).abs() < 1e-5);
    }
}

#[test]
fn attention_mask_follows_the_structural_rules() {
    // Rules from the paper (as issue 12 states them): observation tokens attend only to observation tokens;
    // action tokens attend to every observation token and every real action token; padded tokens are masked.
    // Layout: 3 observation tokens (the second one invalid: an empty cloud), then 3 action tokens, the last
    // one padding.
    let valid = [true, false, true, true, true, false];
    let bias = attention_bias(&valid, 1, 6, 3, &Device::Cpu).unwrap();
    let got: Vec<Vec<f32>> = bias
        .squeeze(0)
        .unwrap()
        .squeeze(0)
        .unwrap()
        .to_vec2()
        .unwrap();
    let expected: [[u8; 6]; 6] = [
        [1, 0, 1, 0, 0, 0],
        [1, 0, 1, 0, 0, 0],
        [1, 0, 1, 0, 0, 0],
        [1, 0, 1, 1, 1, 0],
        [1, 0, 1, 1, 1, 0],
        [1, 0, 1, 1, 1, 0],
    ];
    for i in 0..6 {
        for j in 0..6 {
            let allowed = got[i][j] == 0.0;
            assert_eq!(allowed, expected[i][j] == 1, "query {i}, key {j}");
        }
    }
}

#[test]
fn empty_clouds_are_masked() {
    // A frame with point_counts 0 contributes nothing: whatever its points hold, the loss is the same.
    let cfg = common::tiny_config();
    let dev = Device::Cpu;
    let model = Sat::new(&cfg, None, &dev, 5).unwrap();
    let mut rng = Rng::new(9);
    let s = common::sample(&mut rng, &cfg, 12, Some(0));
    let mut garbage = s.clone();
    let m = cfg.points;
    for v in &mut garbage.points[..m * 3] {
        *v = 7.5;
    }
    let noise = Rng::new(2).normals(12 * cfg.horizon);
    let a = model
        .flow_loss(
            &ModelBatch::from_host(&s, m, &dev).unwrap(),
            &noise,
            &[0.4],
            None,
        )
        .unwrap();
    let b = model
        .flow_loss(
            &ModelBatch::from_host(&garbage, m, &dev).unwrap(),
            &noise,
            &[0.4],
            None,
        )
        .unwrap();
    let (a, b) = (
        a.loss.to_scalar::<f32>().unwrap(),
        b.loss.to_scalar::<f32>().unwrap(),
    );
    assert_eq!(a, b);
}

fn mean_eval_loss(model: &Sat, batch: &ModelBatch, draws: usize, dist: TauDistribution) -> f32 {
    let (b, d, t) = batch.actions.dims3().unwrap();
    let mut rng = Rng::new(1234);
    let mut sum = 0.0;
    for _ in 0..draws {
        let noise = rng.normals(b * d * t);
        let tau: Vec<f32> = (0..b).map(|_| dist.draw(&mut rng)).collect();
        sum += model
            .flow_loss(batch, &noise, &tau, None)
            .unwrap()
            .loss
            .to_scalar::<f32>()
            .unwrap();
    }
    sum / draws as f32
}

/// Learning test: a fixed batch of 8 samples (D_a 12 to 38) must reach a flow loss below 0.05 (see
/// trainer/README.md, "Tests"): the tests' tiny model with the shipped configs' flow (relative target,
/// x-prediction head, pi0's tau distribution), AdamW at a peak of 3e-3 (30x the paper's, for one fixed
/// batch) after 20 warm-up steps, cosine over the 1,000-step bound, the loss (mean of 4 noise and tau
/// draws) checked every 25 steps. It fails if the model cannot fit (a broken tokenizer, mask or head), the
/// loss does not point at A_1 - A_0, or the optimizer does not descend: the loss starts above 0.5 and must
/// fall by more than 10x.
#[test]
fn overfits_a_fixed_batch_of_8() {
    let mut cfg = RunConfig {
        model: common::tiny_config(),
        train: Default::default(),
    };
    cfg.model.action_target = ActionTarget::Relative;
    cfg.model.prediction = Prediction::Sample;
    cfg.train.tau_distribution = TauDistribution::Beta;
    cfg.train.lr = 3e-3;
    cfg.train.min_lr = 1.5e-4;
    cfg.train.warmup = 20;
    cfg.train.steps = 1000;
    cfg.train.batch_size = 8;
    cfg.train.seed = 1;
    let dist = cfg.train.tau_distribution;
    let mut rng = Rng::new(21);
    let samples: Vec<_> = [12usize, 24, 12, 38, 24, 12, 20, 16]
        .iter()
        .map(|&d| common::sample(&mut rng, &cfg.model, d, None))
        .collect();
    let mut source = MemorySource::new(samples, 8, 0).unwrap();
    let fixed = source.next_batch().unwrap();
    let dev = Device::Cpu;
    let mut trainer = Trainer::new(cfg.clone(), None, &dev, "").unwrap();
    let eval = ModelBatch::from_host(&fixed, cfg.model.points, &dev).unwrap();
    let start = mean_eval_loss(&trainer.model, &eval, 4, dist);
    assert!(start > 0.5, "an untrained model already fits: {start}");
    let t0 = std::time::Instant::now();
    let mut reached = None;
    for step in 1..=cfg.train.steps {
        trainer.train_step(&fixed).unwrap();
        if step % 25 == 0 {
            let l = mean_eval_loss(&trainer.model, &eval, 4, dist);
            println!("step {step}: held-fixed flow loss {l:.4}");
            if l < 0.05 {
                reached = Some((step, l));
                break;
            }
        }
    }
    let (step, loss) = reached.unwrap_or_else(|| {
        panic!(
            "flow loss did not fall below 0.05 in {} steps (start {start})",
            cfg.train.steps
        )
    });
    println!(
        "overfit: {start:.3} -> {loss:.4} in {step} steps, {:.1} s",
        t0.elapsed().as_secs_f64()
    );
}

#[test]
fn sampler_runs_with_one_and_ten_steps() {
    let cfg = common::tiny_config();
    let dev = Device::Cpu;
    let model = Sat::new(&cfg, None, &dev, 4).unwrap();
    let mut rng = Rng::new(5);
    let a = common::sample(&mut rng, &cfg, 12, None);
    let b = common::sample(&mut rng, &cfg, 24, None);
    let batch = stack(&[&a, &b]).unwrap();
    let mb = ModelBatch::from_host(&batch, cfg.points, &dev).unwrap();
    for k in [1, 10] {
        let out = model.sample(&mb, k, 1.0, &mut Rng::new(1)).unwrap();
        assert_eq!(out.dims(), &[2, 24, cfg.horizon]);
        let v: Vec<Vec<Vec<f32>>> = out.to_vec3().unwrap();
        assert!(
            v[0][12..].iter().flatten().all(|&x| x == 0.0),
            "padded tokens are zero"
        );
        assert!(v.iter().flatten().flatten().all(|x| x.is_finite()));
    }
    // Same generator seed, same samples.
    let x = model.sample(&mb, 3, 1.0, &mut Rng::new(8)).unwrap();
    let y = model.sample(&mb, 3, 1.0, &mut Rng::new(8)).unwrap();
    assert_eq!(x.to_vec3::<f32>().unwrap(), y.to_vec3::<f32>().unwrap());
    // Another seed, other samples; with the noise scaled to 0 the seed no longer matters, and the one-step
    // sample is the velocity at (A_0 = 0, tau = 0).
    let other = model.sample(&mb, 3, 1.0, &mut Rng::new(9)).unwrap();
    assert_ne!(x.to_vec3::<f32>().unwrap(), other.to_vec3::<f32>().unwrap());
    let zero = |seed: u64, k: usize| {
        model
            .sample(&mb, k, 0.0, &mut Rng::new(seed))
            .unwrap()
            .to_vec3::<f32>()
            .unwrap()
    };
    assert_eq!(zero(8, 3), zero(9, 3));
    let zeros = Tensor::zeros(mb.actions.dims(), candle_core::DType::F32, &dev).unwrap();
    let v = model.velocity(&mb, &zeros, &[0.0, 0.0], None).unwrap();
    let one_step = v
        .broadcast_mul(&mb.token_mask.unsqueeze(2).unwrap())
        .unwrap();
    let diff = (one_step - model.sample(&mb, 1, 0.0, &mut Rng::new(3)).unwrap())
        .unwrap()
        .abs()
        .unwrap()
        .max_all()
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    assert!(diff < 1e-6, "{diff}");
    let _ = Tensor::zeros(1, candle_core::DType::F32, &dev);
}

/// The relative action target (`action_target = "relative"`): the flow models the chunk minus the anchor
/// position (`hold`), so its loss on a batch is the absolute model's loss on the chunks with the position
/// subtracted, and the sampler adds the position back (the network never reads `hold`).
#[test]
fn relative_target_is_the_chunk_minus_the_anchor_position() {
    let abs_cfg = common::tiny_config();
    let mut rel_cfg = abs_cfg.clone();
    rel_cfg.action_target = ActionTarget::Relative;
    let dev = Device::Cpu;
    let (abs, rel) = (
        Sat::new(&abs_cfg, None, &dev, 9).unwrap(),
        Sat::new(&rel_cfg, None, &dev, 9).unwrap(),
    );
    let mut rng = Rng::new(17);
    let mut a = common::sample(&mut rng, &abs_cfg, 12, None);
    let b = common::sample(&mut rng, &abs_cfg, 20, None);
    // A hold that differs from the state, so the test tells the two apart.
    for (k, h) in a.hold.iter_mut().enumerate() {
        *h = 0.1 * k as f32 - 0.4;
    }
    let batch = stack(&[&a, &b]).unwrap();
    let t = abs_cfg.horizon;
    let mut shifted = batch.clone();
    for (k, v) in shifted.actions.iter_mut().enumerate() {
        if batch.token_mask[k / t] {
            *v -= batch.hold[k / t];
        }
    }
    let noise = Rng::new(2).normals(2 * 20 * t);
    let tau = [0.3f32, 0.7];
    let mb = ModelBatch::from_host(&batch, abs_cfg.points, &dev).unwrap();
    let ms = ModelBatch::from_host(&shifted, abs_cfg.points, &dev).unwrap();
    let l_rel = rel.flow_loss(&mb, &noise, &tau, None).unwrap().per_sample;
    let l_abs = abs.flow_loss(&ms, &noise, &tau, None).unwrap().per_sample;
    let (l_rel, l_abs) = (
        l_rel.to_vec1::<f32>().unwrap(),
        l_abs.to_vec1::<f32>().unwrap(),
    );
    for (r, a) in l_rel.iter().zip(&l_abs) {
        assert!((r - a).abs() < 1e-6, "{l_rel:?} vs {l_abs:?}");
    }
    let s_rel: Vec<Vec<Vec<f32>>> = rel
        .sample(&mb, 2, 1.0, &mut Rng::new(4))
        .unwrap()
        .to_vec3()
        .unwrap();
    let s_abs: Vec<Vec<Vec<f32>>> = abs
        .sample(&mb, 2, 1.0, &mut Rng::new(4))
        .unwrap()
        .to_vec3()
        .unwrap();
    let rows = s_rel.iter().flatten().zip(s_abs.iter().flatten());
    for (tok, (rel_row, abs_row)) in rows.enumerate() {
        let real = batch.token_mask[tok];
        for (s, (x, y)) in rel_row.iter().zip(abs_row).enumerate() {
            let want = if real { y + batch.hold[tok] } else { 0.0 };
            assert!(
                (x - want).abs() < 1e-5,
                "token {tok} step {s}: {x} vs {want}"
            );
        }
    }
    assert!(s_abs[0][0][0] != s_rel[0][0][0]);
}

/// Random inputs of `shapes` as variables of `dtype`, from `rng`.
fn random_vars(
    rng: &mut Rng,
    shapes: &[&[usize]],
    dtype: candle_core::DType,
    dev: &Device,
) -> Vec<candle_core::Var> {
    shapes
        .iter()
        .map(|s| {
            let n: usize = s.iter().product();
            let v: Vec<f32> = (0..n).map(|_| (rng.normal() * 1.5) as f32).collect();
            let t = Tensor::from_vec(v, *s, dev)
                .unwrap()
                .to_dtype(dtype)
                .unwrap();
            candle_core::Var::from_tensor(&t).unwrap()
        })
        .collect()
}

type Kernel = Box<dyn Fn(&[Tensor]) -> candle_core::Result<Tensor>>;

/// Runs `fast` and `reference` on the same random inputs, and compares their values and the gradients of
/// a random weighted sum of the output with respect to the inputs marked in `differentiable`. `fast` runs
/// twice: on f32 inputs (the fused CPU kernel) and on f64 inputs, which take its composed path (the one
/// other devices run).
fn compare_kernels(
    name: &str,
    shapes: &[&[usize]],
    differentiable: &[bool],
    fast: Kernel,
    reference: Kernel,
    rng: &mut Rng,
) {
    use candle_core::DType;
    let dev = Device::Cpu;
    let seed = rng.next_u64();
    let mut out = Vec::new();
    for (op, dtype) in [
        (&reference, DType::F32),
        (&fast, DType::F32),
        (&fast, DType::F64),
    ] {
        let mut r = Rng::new(seed);
        let vars = random_vars(&mut r, shapes, dtype, &dev);
        let inputs: Vec<Tensor> = vars.iter().map(|v| v.as_tensor().clone()).collect();
        let y = op(&inputs).unwrap();
        assert_eq!(y.dtype(), dtype, "{name}");
        let n = y.elem_count();
        let weights: Vec<f32> = (0..n).map(|_| r.normal() as f32).collect();
        let w = Tensor::from_vec(weights, y.shape(), &dev)
            .unwrap()
            .to_dtype(dtype)
            .unwrap();
        // A weighted sum, so every output's gradient differs.
        let grads = (&y * &w).unwrap().sum_all().unwrap().backward().unwrap();
        let flat = |t: &Tensor| {
            t.flatten_all()
                .unwrap()
                .to_dtype(DType::F32)
                .unwrap()
                .to_vec1::<f32>()
                .unwrap()
        };
        let mut values = vec![flat(&y)];
        for (v, &d) in inputs.iter().zip(differentiable) {
            if d {
                let g = grads
                    .get(v)
                    .unwrap_or_else(|| panic!("{name}: no gradient"));
                values.push(flat(g));
            }
        }
        out.push(values);
    }
    for (path, fast) in [("fused", &out[1]), ("composed", &out[2])] {
        for (k, (a, b)) in fast.iter().zip(&out[0]).enumerate() {
            let what = if k == 0 {
                "value".to_string()
            } else {
                format!("gradient {k}")
            };
            assert_eq!(a.len(), b.len(), "{name} {what}: sizes");
            for (i, (x, y)) in a.iter().zip(b.iter()).enumerate() {
                assert!(
                    (x - y).abs() < 1e-4 * (1.0 + y.abs()),
                    "{name} {what} {i} of {shapes:?}: {path} {x}, reference {y}"
                );
            }
        }
    }
}

/// The fused CPU kernels (`model::fused`) against candle's composed ops, values and every input's
/// gradient: the composed versions are candle's own `gelu`, `relu`, broadcast ops, reshapes, transposes,
/// `max` and candle-nn's differentiable `softmax`, with the layer norm written in candle tensor ops, all
/// differentiated by candle's autograd. Two sizes each: one the kernels run on the calling thread, one above their parallel
/// threshold.
#[test]
fn fused_kernels_match_candles_composed_ops() {
    use satdata_trainer::model::fused;
    use satdata_trainer::model::nn::layer_norm_composed;
    let mut rng = Rng::new(31);
    for big in [false, true] {
        // (rows, cols) of element-wise inputs; (B, S, W) of modulated activations.
        let (r, c) = if big { (600, 120) } else { (6, 40) };
        let (b, s, w) = if big { (5, 70, 128) } else { (2, 3, 8) };
        type Binary = fn(&Tensor, &Tensor) -> candle_core::Result<Tensor>;
        let activations: [(&str, Binary, Binary); 2] = [
            ("bias + gelu", fused::bias_gelu, |x, b| {
                x.broadcast_add(b)?.gelu()
            }),
            ("bias + relu", fused::bias_relu, |x, b| {
                x.broadcast_add(b)?.relu()
            }),
        ];
        for (name, fast, reference) in activations {
            compare_kernels(
                name,
                &[&[r, c], &[c]],
                &[true, true],
                Box::new(move |t| fast(&t[0], &t[1])),
                Box::new(move |t| reference(&t[0], &t[1])),
                &mut rng,
            );
        }
        // The blocks' [B * S, W] rows with [B, W] conditioning, against the [B, S, W] composed ops.
        compare_kernels(
            "layer norm + modulate, rows",
            &[&[b * s, w], &[b, w], &[b, w]],
            &[true, true, true],
            Box::new(|t| fused::layer_norm_modulate(&t[0], &t[1], &t[2], 1e-6)),
            Box::new(move |t| {
                layer_norm_composed(&t[0].reshape((b, s, w))?, 1e-6)?
                    .broadcast_mul(&(&t[2] + 1.0)?.unsqueeze(1)?)?
                    .broadcast_add(&t[1].unsqueeze(1)?)?
                    .reshape((b * s, w))
            }),
            &mut rng,
        );
        compare_kernels(
            "gated residual, rows",
            &[&[b * s, w], &[b, w], &[b * s, w]],
            &[true, true, true],
            Box::new(|t| fused::gated_residual(&t[0], &t[1], &t[2])),
            Box::new(move |t| {
                let gated = t[1]
                    .unsqueeze(1)?
                    .broadcast_mul(&t[2].reshape((b, s, w))?)?;
                &t[0] + gated.reshape((b * s, w))?
            }),
            &mut rng,
        );
        let heads = 4;
        compare_kernels(
            "split heads",
            &[&[b * s, w], &[w]],
            &[true, true],
            Box::new(move |t| fused::split_heads(&t[0], &t[1], b, heads)),
            Box::new(move |t| {
                t[0].broadcast_add(&t[1])?
                    .reshape((b, s, heads, w / heads))?
                    .transpose(1, 2)?
                    .contiguous()
            }),
            &mut rng,
        );
        compare_kernels(
            "merge heads",
            &[&[b, heads, s, w / heads]],
            &[true],
            Box::new(|t| fused::merge_heads(&t[0])),
            Box::new(move |t| t[0].transpose(1, 2)?.reshape((b * s, w))),
            &mut rng,
        );
        compare_kernels(
            "layer norm + modulate",
            &[&[b, s, w], &[b, 1, w], &[b, 1, w]],
            &[true, true, true],
            Box::new(|t| fused::layer_norm_modulate(&t[0], &t[1], &t[2], 1e-6)),
            Box::new(|t| {
                layer_norm_composed(&t[0], 1e-6)?
                    .broadcast_mul(&(&t[2] + 1.0)?)?
                    .broadcast_add(&t[1])
            }),
            &mut rng,
        );
        compare_kernels(
            "gated residual",
            &[&[b, s, w], &[b, 1, w], &[b, s, w]],
            &[true, true, true],
            Box::new(|t| fused::gated_residual(&t[0], &t[1], &t[2])),
            Box::new(|t| &t[0] + t[1].broadcast_mul(&t[2])?),
            &mut rng,
        );
        compare_kernels(
            "bias",
            &[&[b, s, w], &[w]],
            &[true, true],
            Box::new(|t| fused::add_bias(&t[0], &t[1])),
            Box::new(|t| t[0].broadcast_add(&t[1])),
            &mut rng,
        );
        let groups = if big { [350, 16, 128] } else { [2, 3, 8] };
        compare_kernels(
            "max-pool",
            &[&groups],
            &[true],
            Box::new(|t| fused::max_pool(&t[0])),
            Box::new(|t| t[0].max(1)),
            &mut rng,
        );
        // Scores [B, H, Q, K] with a mask that leaves each query a random, non-empty set of keys.
        let (h, q, k) = if big { (4, 60, 60) } else { (2, 3, 5) };
        let mut mask = vec![0f32; b * q * k];
        for (i, m) in mask.iter_mut().enumerate() {
            if i % k != 0 && rng.uniform() < 0.4 {
                *m = -1e9;
            }
        }
        let mask = Tensor::from_vec(mask, (b, 1, q, k), &Device::Cpu).unwrap();
        let m2 = mask.clone();
        let scale = 0.3;
        compare_kernels(
            "masked softmax",
            &[&[b, h, q, k]],
            &[true],
            Box::new(move |t| fused::masked_softmax(&t[0], &mask.to_dtype(t[0].dtype())?, scale)),
            Box::new(move |t| {
                candle_nn::ops::softmax(
                    &(&t[0] * scale)?.broadcast_add(&m2)?,
                    candle_core::D::Minus1,
                )
            }),
            &mut rng,
        );
    }
}

/// Every parameter's gradient against central finite differences of the flow loss itself (no autograd), on
/// a model whose weights are all random (so the adaLN-Zero gates are open): for each variable, the element
/// with the largest gradient, and for the attention's query and key rows theirs too. candle-nn's
/// forward-only `softmax_last_dim` once gave the query and key weights a zero gradient, so they never
/// learned; any other op that cuts or bends the gradient fails here.
#[test]
fn every_parameter_gets_the_finite_difference_gradient() {
    let cfg = common::tiny_config();
    let dev = Device::Cpu;
    let model = Sat::new(&cfg, None, &dev, 5).unwrap();
    let mut rng = Rng::new(17);
    let vars: Vec<(String, candle_core::Var)> = {
        let data = model.varmap.data().lock().unwrap();
        let mut v: Vec<_> = data.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v
    };
    for (_, var) in &vars {
        let n = var.elem_count();
        let v: Vec<f32> = (0..n).map(|_| (rng.normal() * 0.2) as f32).collect();
        var.set(&Tensor::from_vec(v, var.shape(), &dev).unwrap())
            .unwrap();
    }
    let samples: Vec<_> = [12usize, 24]
        .iter()
        .map(|&d| common::sample(&mut rng, &cfg, d, None))
        .collect();
    let refs: Vec<_> = samples.iter().collect();
    let batch = stack(&refs).unwrap();
    let mb = ModelBatch::from_host(&batch, cfg.points, &dev).unwrap();
    let noise = rng.normals(batch.batch_size * batch.d_max * cfg.horizon);
    let tau = [0.3f32, 0.7];
    let loss = || -> f64 {
        let l = model.flow_loss(&mb, &noise, &tau, None).unwrap().loss;
        l.to_scalar::<f32>().unwrap() as f64
    };
    let grads = model
        .flow_loss(&mb, &noise, &tau, None)
        .unwrap()
        .loss
        .backward()
        .unwrap();
    let w = cfg.width();
    let mut checked = 0;
    for (name, var) in &vars {
        let grad: Vec<f32> = grads
            .get(var.as_tensor())
            .unwrap_or_else(|| panic!("{name}: no gradient"))
            .flatten_all()
            .unwrap()
            .to_vec1()
            .unwrap();
        // Which flat ranges to take the largest gradient from: the whole variable, and for the attention's
        // qkv weights [3w, w] the query rows and the key rows on their own.
        let ranges = if name.ends_with("qkv.weight") {
            vec![(0, w * w), (w * w, 2 * w * w)]
        } else {
            vec![(0, grad.len())]
        };
        for range in ranges {
            let at = (range.0..range.1)
                .max_by(|&a, &b| grad[a].abs().total_cmp(&grad[b].abs()))
                .unwrap_or(0);
            let g = grad[at] as f64;
            assert!(g.abs() > 1e-5, "{name} {range:?}: no gradient ({g})");
            let original: Vec<f32> = var.as_tensor().flatten_all().unwrap().to_vec1().unwrap();
            let shifted = |delta: f32| {
                let mut v = original.clone();
                v[at] += delta;
                var.set(&Tensor::from_vec(v, var.shape(), &dev).unwrap())
                    .unwrap();
                loss()
            };
            let step = 3e-3f32;
            let fd = (shifted(step) - shifted(-step)) / (2.0 * step as f64);
            var.set(&Tensor::from_vec(original, var.shape(), &dev).unwrap())
                .unwrap();
            assert!(
                (fd - g).abs() < 0.05 * g.abs() + 3e-4,
                "{name} element {at}: autograd {g}, finite difference {fd}"
            );
            checked += 1;
        }
    }
    assert!(checked > 40, "{checked} checks");
}

/// pi0's flow-time distribution (`tau_distribution = "beta"`): tau = 0.999 (1 - u) with u ~ Beta(1.5, 1),
/// whose published mean is 1.5 / 2.5 = 0.6 and CDF u^1.5; 100,000 draws against both.
#[test]
fn beta_flow_times_follow_pi0s_distribution() {
    let mut rng = Rng::new(77);
    let n = 100_000;
    let draws: Vec<f64> = (0..n)
        .map(|_| TauDistribution::Beta.draw(&mut rng) as f64)
        .collect();
    assert!(draws.iter().all(|&t| (0.0..=0.999).contains(&t)));
    let mean = draws.iter().sum::<f64>() / n as f64;
    assert!((mean - 0.999 * (1.0 - 0.6)).abs() < 0.005, "mean {mean}");
    for x in [0.1, 0.3, 0.5, 0.8, 0.95] {
        // P(tau <= x) = P(u >= 1 - x / 0.999) = 1 - (1 - x / 0.999)^1.5.
        let want = 1.0 - (1.0 - x / 0.999f64).powf(1.5);
        let got = draws.iter().filter(|&&t| t <= x).count() as f64 / n as f64;
        assert!(
            (got - want).abs() < 0.01,
            "P(tau <= {x}) = {got}, expected {want}"
        );
    }
}
