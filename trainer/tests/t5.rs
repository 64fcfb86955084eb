//! Loading a T5 encoder: a tiny T5 (config + safetensors + tokenizer.json) written by the test.

mod common;

use std::collections::HashMap;
use std::path::Path;

use candle_core::{DType, Device, Tensor};
use satdata_trainer::model::batch::stack;
use satdata_trainer::model::language::Language;
use satdata_trainer::model::{ModelBatch, Rng, Sat};

const VOCAB: [&str; 8] = [
    "<pad>", "</s>", "<unk>", "open", "the", "door", "close", "laptop",
];
const D_MODEL: usize = 16;

/// Writes a 2-layer T5 encoder. With `zero_blocks`, every attention and feed-forward weight is 0, so by T5's
/// architecture (pre-norm residual blocks, RMS layer norm without mean subtraction, Raffel et al. 2020) the
/// encoder output of token i is exactly rms_norm(shared[i]) * final_layer_norm.weight.
fn write_t5(dir: &Path, zero_blocks: bool) -> (Tensor, Tensor) {
    std::fs::create_dir_all(dir).unwrap();
    let config = serde_json::json!({
        "vocab_size": VOCAB.len(), "d_model": D_MODEL, "d_kv": 8, "d_ff": 32, "num_layers": 2, "num_heads": 2,
        "relative_attention_num_buckets": 8, "relative_attention_max_distance": 16, "dropout_rate": 0.0,
        "layer_norm_epsilon": 1e-6, "initializer_factor": 1.0, "feed_forward_proj": "relu",
        "is_encoder_decoder": true, "pad_token_id": 0, "eos_token_id": 1, "decoder_start_token_id": 0
    });
    std::fs::write(dir.join("config.json"), config.to_string()).unwrap();
    let dev = Device::Cpu;
    let mut rng = Rng::new(99);
    let mut rand = |shape: &[usize], zero: bool| {
        let n: usize = shape.iter().product();
        let v: Vec<f32> = if zero {
            vec![0.0; n]
        } else {
            (0..n).map(|_| rng.normal() as f32 * 0.3).collect()
        };
        Tensor::from_vec(v, shape, &dev).unwrap()
    };
    let mut t: HashMap<String, Tensor> = HashMap::new();
    let shared = rand(&[VOCAB.len(), D_MODEL], false);
    t.insert("shared.weight".into(), shared.clone());
    for i in 0..2 {
        let p = format!("encoder.block.{i}.layer");
        for w in ["q", "k", "v"] {
            t.insert(
                format!("{p}.0.SelfAttention.{w}.weight"),
                rand(&[16, D_MODEL], zero_blocks),
            );
        }
        t.insert(
            format!("{p}.0.SelfAttention.o.weight"),
            rand(&[D_MODEL, 16], zero_blocks),
        );
        if i == 0 {
            t.insert(
                format!("{p}.0.SelfAttention.relative_attention_bias.weight"),
                rand(&[8, 2], false),
            );
        }
        t.insert(format!("{p}.0.layer_norm.weight"), rand(&[D_MODEL], false));
        t.insert(
            format!("{p}.1.DenseReluDense.wi.weight"),
            rand(&[32, D_MODEL], zero_blocks),
        );
        t.insert(
            format!("{p}.1.DenseReluDense.wo.weight"),
            rand(&[D_MODEL, 32], zero_blocks),
        );
        t.insert(format!("{p}.1.layer_norm.weight"), rand(&[D_MODEL], false));
    }
    let final_ln = rand(&[D_MODEL], false);
    t.insert("encoder.final_layer_norm.weight".into(), final_ln.clone());
    candle_core::safetensors::save(&t, dir.join("model.safetensors")).unwrap();
    // A word-level tokenizer in the `tokenizers` JSON format, with T5's </s> appended after every text.
    let vocab: serde_json::Map<String, serde_json::Value> = VOCAB
        .iter()
        .enumerate()
        .map(|(i, w)| (w.to_string(), i.into()))
        .collect();
    let tok = serde_json::json!({
        "version": "1.0", "truncation": null, "padding": null, "added_tokens": [], "normalizer": null,
        "pre_tokenizer": {"type": "Whitespace"},
        "post_processor": {"type": "TemplateProcessing",
            "single": [{"Sequence": {"id": "A", "type_id": 0}}, {"SpecialToken": {"id": "</s>", "type_id": 0}}],
            "pair": [{"Sequence": {"id": "A", "type_id": 0}}, {"Sequence": {"id": "B", "type_id": 1}}],
            "special_tokens": {"</s>": {"id": "</s>", "ids": [1], "tokens": ["</s>"]}}},
        "decoder": null,
        "model": {"type": "WordLevel", "vocab": vocab, "unk_token": "<unk>"}
    });
    std::fs::write(dir.join("tokenizer.json"), tok.to_string()).unwrap();
    (shared, final_ln)
}

#[test]
fn t5_encoder_loads_and_gives_the_architectures_output() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("t5");
    let (shared, final_ln) = write_t5(&dir, true);
    let cfg = common::tiny_config();
    let dev = Device::Cpu;
    let model = Sat::new(&cfg, Some(&dir), &dev, 3).unwrap();
    let Language::T5(_) = model_language(&model) else {
        panic!("not a T5 language model")
    };
    // The projection's weights, to compute the expected tokens by hand.
    let vars = model.varmap.data().lock().unwrap();
    let w = vars["language.t5_proj.weight"].as_tensor().clone();
    let b = vars["language.t5_proj.bias"].as_tensor().clone();
    drop(vars);
    let lang = model_language(&model);
    let ids = Tensor::new(&[0u32, 0], &dev).unwrap();
    let texts = vec![
        Some("open the door".to_string()),
        Some("close laptop".to_string()),
    ];
    let out = lang.forward(&[0, 0], &ids, Some(&texts)).unwrap();
    // "open the door" + </s> = 4 tokens, "close laptop" + </s> = 3 (padded to 4).
    assert_eq!(out.len, 4);
    assert_eq!(
        out.valid,
        vec![true, true, true, true, true, true, true, false]
    );
    let got: Vec<Vec<Vec<f32>>> = out.tokens.to_vec3().unwrap();
    for (row, token_ids) in [vec![3u32, 4, 5, 1], vec![6, 7, 1]].iter().enumerate() {
        for (k, &id) in token_ids.iter().enumerate() {
            let e = shared.get(id as usize).unwrap();
            let rms = (e.sqr().unwrap().mean_all().unwrap() + 1e-6)
                .unwrap()
                .sqrt()
                .unwrap();
            let h = e.broadcast_div(&rms).unwrap().mul(&final_ln).unwrap();
            let want = h
                .unsqueeze(0)
                .unwrap()
                .matmul(&w.t().unwrap())
                .unwrap()
                .squeeze(0)
                .unwrap()
                .add(&b)
                .unwrap();
            let want: Vec<f32> = want.to_vec1().unwrap();
            for (a, b) in got[row][k].iter().zip(&want) {
                assert!(
                    (a - b).abs() < 1e-4,
                    "instruction {row} token {k}: {a} vs {b}"
                );
            }
        }
    }
}

fn model_language(model: &Sat) -> &Language {
    model.language()
}

#[test]
fn t5_language_trains_and_keeps_padding_invariance() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("t5");
    write_t5(&dir, false);
    let cfg = common::tiny_config();
    let dev = Device::Cpu;
    let model = Sat::new(&cfg, Some(&dir), &dev, 3).unwrap();
    let mut rng = Rng::new(4);
    let mut a = common::sample(&mut rng, &cfg, 12, None);
    a.instruction = vec![Some("close laptop".into())];
    let b = common::sample(&mut rng, &cfg, 24, None);
    let batch = stack(&[&a, &b]).unwrap();
    let noise = Rng::new(1).normals(2 * 24 * cfg.horizon);
    let mb = ModelBatch::from_host(&batch, cfg.points, &dev).unwrap();
    let both = model.flow_loss(&mb, &noise, &[0.3, 0.6], None).unwrap();
    let both: Vec<f32> = both.per_sample.to_vec1().unwrap();
    let own: Vec<f32> = noise[..12 * cfg.horizon].to_vec();
    let alone = model
        .flow_loss(
            &ModelBatch::from_host(&a, cfg.points, &dev).unwrap(),
            &own,
            &[0.3],
            None,
        )
        .unwrap();
    let alone = alone.per_sample.to_vec1::<f32>().unwrap()[0];
    assert!((alone - both[0]).abs() < 1e-5, "{alone} vs {}", both[0]);
    // T5's weights are frozen: only the projection is trainable.
    let names: Vec<String> = model
        .varmap
        .data()
        .lock()
        .unwrap()
        .keys()
        .cloned()
        .collect();
    assert!(names.iter().any(|n| n == "language.t5_proj.weight"));
    assert!(!names.iter().any(|n| n.contains("SelfAttention")));
    let _ = DType::F32;
}

#[test]
fn a_broken_t5_directory_is_refused_with_the_file_named() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("t5");
    write_t5(&dir, false);
    // Drop one tensor of the encoder.
    let mut t =
        candle_core::safetensors::load(dir.join("model.safetensors"), &Device::Cpu).unwrap();
    t.remove("encoder.block.1.layer.1.DenseReluDense.wo.weight");
    candle_core::safetensors::save(&t, dir.join("model.safetensors")).unwrap();
    let e = Sat::new(&common::tiny_config(), Some(&dir), &Device::Cpu, 0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("model.safetensors"), "{e}");
    let e = Sat::new(
        &common::tiny_config(),
        Some(&tmp.path().join("none")),
        &Device::Cpu,
        0,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("config.json"), "{e}");
}
