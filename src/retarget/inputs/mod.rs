//! Hand-tracking inputs, each read into a [`Recording`]: per hand, time-stamped 21-keypoint frames in the
//! right-handed world frame of [`crate::retarget::frames`] (x forward, y left, z up), with invalid frames kept
//! as `None` so tracking gaps stay visible.
//!
//! - [`openxr`]: satdata's OpenXR hand-tracking recording (`.xrhands`; per frame a timestamp and, per hand,
//!   26 joints with position, orientation, radius and validity flags);
//! - [`streamer`]: the text log of the Quest hand-tracking-streamer app (Unity axes);
//! - [`mano`]: MANO-21 keypoint arrays, `.npy` of shape (T, 21, 3).

pub mod mano;
pub mod openxr;
pub mod streamer;

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::{Hand, Keypoints, RetargetError};

/// The input formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum InputFormat {
    /// satdata's OpenXR hand recording.
    OpenXr,
    /// The Quest hand-tracking-streamer text log.
    Streamer,
    /// MANO-21 keypoints in a `.npy` file.
    Mano,
}

impl InputFormat {
    /// Name as on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            InputFormat::OpenXr => "openxr",
            InputFormat::Streamer => "streamer",
            InputFormat::Mano => "mano",
        }
    }
}

impl std::str::FromStr for InputFormat {
    type Err = crate::UnknownValue;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "openxr" => Ok(InputFormat::OpenXr),
            "streamer" => Ok(InputFormat::Streamer),
            "mano" => Ok(InputFormat::Mano),
            other => Err(crate::UnknownValue::new(
                "input format",
                other,
                "openxr, streamer or mano",
            )),
        }
    }
}

/// One hand's track.
#[derive(Debug, Clone, PartialEq)]
pub struct HandTrack {
    /// Which hand.
    pub hand: Hand,
    /// Sample times (s), strictly increasing.
    pub timestamps: Vec<f64>,
    /// Keypoints per sample in the world frame; `None` where the hand was not validly tracked.
    pub keypoints: Vec<Option<Keypoints>>,
}

impl HandTrack {
    /// Number of samples with valid keypoints.
    pub fn valid(&self) -> usize {
        self.keypoints.iter().filter(|k| k.is_some()).count()
    }
}

/// A recording: the tracked hands of one input file.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// The input file.
    pub path: PathBuf,
    /// Its format.
    pub format: InputFormat,
    /// Hands with at least one sample, left before right.
    pub hands: Vec<HandTrack>,
}

impl Recording {
    /// The track of `hand`, if recorded.
    pub fn hand(&self, hand: Hand) -> Option<&HandTrack> {
        self.hands.iter().find(|h| h.hand == hand)
    }
}

/// Settings for inputs that do not carry them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InputOptions {
    /// Sample rate (Hz) for inputs without timestamps (MANO arrays; streamer logs without `t = ...`).
    pub rate: Option<f64>,
    /// The hand of a MANO array.
    pub mano_hand: Hand,
}

impl Default for InputOptions {
    fn default() -> Self {
        Self {
            rate: None,
            mano_hand: Hand::Right,
        }
    }
}

/// Guesses the format: the `.xrhands` magic bytes, a `.npy` file, else a streamer text log.
pub fn detect(path: &Path) -> Result<InputFormat, RetargetError> {
    let mut head = [0u8; 8];
    let n = {
        use std::io::Read;
        let mut f = std::fs::File::open(path).map_err(RetargetError::io(path))?;
        f.read(&mut head).map_err(RetargetError::io(path))?
    };
    if n == 8 && &head == openxr::MAGIC {
        return Ok(InputFormat::OpenXr);
    }
    if n >= 6 && &head[..6] == b"\x93NUMPY" {
        return Ok(InputFormat::Mano);
    }
    Ok(InputFormat::Streamer)
}

/// Reads any input (format detected unless given).
pub fn read(
    path: &Path,
    format: Option<InputFormat>,
    options: &InputOptions,
) -> Result<Recording, RetargetError> {
    let format = match format {
        Some(f) => f,
        None => detect(path)?,
    };
    match format {
        InputFormat::OpenXr => openxr::read(path)?.to_recording(path),
        InputFormat::Streamer => streamer::read(path)?.to_recording(path, options.rate),
        InputFormat::Mano => mano::read(path, options.mano_hand, options.rate),
    }
}

/// Checks that times are finite and strictly increasing; names the first offending sample.
pub(crate) fn check_times(path: &Path, what: &str, times: &[f64]) -> Result<(), RetargetError> {
    for (k, t) in times.iter().enumerate() {
        if !t.is_finite() {
            return Err(RetargetError::input(
                path,
                format!("{what} sample {k}: time {t} is not finite"),
            ));
        }
        if k > 0 && *t <= times[k - 1] {
            return Err(RetargetError::input(
                path,
                format!(
                    "{what} sample {k}: time {t} s is not after the previous sample ({} s)",
                    times[k - 1]
                ),
            ));
        }
    }
    Ok(())
}
