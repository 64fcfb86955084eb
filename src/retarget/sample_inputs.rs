//! The committed retargeting sample inputs (`samples/quest`): an OpenXR recording and a
//! hand-tracking-streamer log of both hands (with tracking gaps), and a MANO-21 keypoint array of a right
//! hand with its ground-truth xHand joint angles (the benchmark's recording). All are made from the xHand
//! models by [`super::synthetic`], deterministically.

use std::path::{Path, PathBuf};

use super::config::RetargetConfig;
use super::inputs::openxr::POSITION_VALID;
use super::synthetic::{self, SyntheticHand, SyntheticOptions};
use super::{Hand, KEYPOINTS, RetargetError};
use crate::codebook::Codebook;

/// Writes the sample inputs into `dir`; returns the files written.
pub fn write(dir: &Path, codebook: &Codebook) -> Result<Vec<PathBuf>, RetargetError> {
    std::fs::create_dir_all(dir).map_err(RetargetError::io(dir))?;
    let mut written = Vec::new();
    let hand = |name: &str,
                hand: Hand,
                frames: usize,
                seed: u64,
                noise: f64|
     -> Result<SyntheticHand, RetargetError> {
        let config = RetargetConfig::builtin(name)?;
        let embodiment = codebook.embodiment(&config.embodiment)?;
        let model = config.load_model(embodiment)?;
        synthetic::synthetic_hand(
            &config,
            &model,
            hand,
            &SyntheticOptions {
                frames,
                rate: 30.0,
                seed,
                noise,
            },
        )
    };

    // Both hands, 2 s at 30 Hz: the right hand loses tracking for 0.4 s (frames 30-41, a gap that splits
    // the episode), the left hand for 0.1 s (frames 20-22, interpolated); 1 mm tracking noise.
    let mut left = hand("xhand_left", Hand::Left, 60, 11, 0.001)?;
    let mut right = hand("xhand_right", Hand::Right, 60, 12, 0.001)?;
    right.valid[30..42].iter_mut().for_each(|v| *v = false);
    left.valid[20..23].iter_mut().for_each(|v| *v = false);
    let mut recording =
        synthetic::openxr_recording(&[&left, &right], "satdata synthetic (xHand models)");
    // One frame where a single keypoint joint (the right index tip) has no valid position: invalid too.
    let index_tip = 10;
    recording.frames[50].hands[1].joints[index_tip].flags &= !POSITION_VALID;
    let p = dir.join("bimanual_pick.xrhands");
    recording.write(&p)?;
    written.push(p);

    // The streamer log: both hands, the right hand untracked for frames 40-44.
    let left = hand("xhand_left", Hand::Left, 60, 21, 0.001)?;
    let mut right = hand("xhand_right", Hand::Right, 60, 22, 0.001)?;
    right.valid[40..45].iter_mut().for_each(|v| *v = false);
    let mut text = String::from(
        "# Quest hand-tracking-streamer log (synthetic, written by `satdata samples generate`)\n",
    );
    text.push_str(&synthetic::streamer_log(
        &[&left, &right],
        1_000_000_000_000,
    ));
    let p = dir.join("bimanual_wave_streamer.log");
    crate::fsio::write_atomic(&p, text.as_bytes()).map_err(RetargetError::io(&p))?;
    written.push(p);

    // The benchmark recording: a right hand, 8 s at 30 Hz, human-sized keypoints in the xHand root
    // frame with 1 mm noise, and the ground truth.
    let bench = hand("xhand_right", Hand::Right, 240, 7, 0.0)?;
    let mut rng = synthetic::SplitMix64(99);
    let keypoints: Vec<f32> = bench
        .robot_frame
        .iter()
        .flat_map(|k| k.iter().flatten().copied().collect::<Vec<f64>>())
        .map(|v| (v + 0.001 * rng.normal()) as f32)
        .collect();
    let p = dir.join("xhand_right_keypoints.npy");
    crate::npy::write(&p, &[bench.robot_frame.len(), KEYPOINTS, 3], &keypoints)?;
    written.push(p);
    // Ground truth in the codebook's (= the xHand SDK's) joint order.
    let config = RetargetConfig::builtin("xhand_right")?;
    let embodiment = codebook.embodiment(&config.embodiment)?;
    let model = config.load_model(embodiment)?;
    let columns: Vec<usize> = embodiment
        .joints
        .iter()
        .map(|j| {
            model
                .dof_index(&j.name)
                .ok_or_else(|| RetargetError::Model {
                    file: config.urdf_path().display().to_string(),
                    message: format!("xHand joint {} is not a degree of freedom", j.name),
                })
        })
        .collect::<Result<_, _>>()?;
    let q: Vec<f32> = bench
        .dofs
        .iter()
        .flat_map(|row| columns.iter().map(|&c| row[c] as f32).collect::<Vec<_>>())
        .collect();
    let p = dir.join("xhand_right_keypoints_q.npy");
    crate::npy::write(&p, &[bench.dofs.len(), columns.len()], &q)?;
    written.push(p);
    Ok(written)
}
