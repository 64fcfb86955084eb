//! An estimate of the floating-point work of one forward pass, from the layer shapes (2 FLOPs per
//! multiply-add of every linear layer and of the attention products; element-wise work is left out).

use super::config::SatConfig;

/// Forward FLOPs for a batch of `b` samples with `d_max` action tokens and `lang` language tokens.
pub fn forward_flops(cfg: &SatConfig, b: usize, d_max: usize, lang: usize) -> f64 {
    let (to, g, k, m) = (cfg.obs_horizon, cfg.groups, cfg.group_size, cfg.points);
    let (d, w, c, t) = (cfg.d_feat, cfg.width(), cfg.cond_dim, cfg.horizon);
    let ff = cfg.frame_feat();
    let mut pn = 0.0;
    let mut prev = 3usize;
    for &h in &cfg.pointnet {
        pn += (prev * h) as f64;
        prev = h;
    }
    let last = prev as f64;
    let bt = (b * to) as f64;
    let mut macs = 0.0;
    macs += bt * (g * k) as f64 * pn + bt * g as f64 * last * ff as f64; // local PointNet
    macs += bt * m as f64 * pn + bt * last * ff as f64; // global PointNet
    macs += bt * g as f64 * (3 * cfg.centre_hidden + cfg.centre_hidden * ff) as f64; // centre MLP
    macs += bt * (g * m * 3) as f64; // kNN distances
    let obs = 1 + g;
    macs += (b * obs * d * w) as f64; // obs projection
    macs += (b * d_max) as f64 * ((t * cfg.action_hidden + cfg.action_hidden * d) + d * w) as f64;
    macs += b as f64 * (cfg.time_freqs * c + c * c) as f64;
    let s = (obs + lang + d_max) as f64;
    let bs = b as f64 * s;
    let per_block = bs * (4 * w * w + 2 * cfg.mlp_ratio * w * w) as f64 // qkv, proj, MLP
        + 2.0 * b as f64 * s * s * w as f64 // QK^T and PV
        + b as f64 * (c * 6 * w) as f64; // adaLN
    macs += cfg.depth as f64 * per_block;
    macs += b as f64 * (c * 2 * w) as f64 + (b * d_max) as f64 * (w * w + w * t) as f64;
    2.0 * macs
}
