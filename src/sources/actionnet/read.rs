//! The HDF5 side of the ActionNet source (the `hdf5` feature): shapes are checked before reading.

use std::path::Path;

use hdf5::File;

use super::{ActionnetArrays, MAX_FRAMES};
use crate::sources::SourceError;

fn bad(file: &Path, key: &str, message: impl std::fmt::Display) -> SourceError {
    SourceError::format(file, format!("{key}: {message}"))
}

/// Reads `key` as (T, D) with D one of `widths`; a (D, T) array (as DATASET.md draws them) is transposed.
fn read_matrix(
    f: &File,
    file: &Path,
    key: &str,
    widths: &[usize],
    what: &str,
) -> Result<(Vec<f64>, usize, usize), SourceError> {
    let ds = f
        .dataset(key)
        .map_err(|e| bad(file, key, format!("missing or not a dataset: {e}")))?;
    let shape = ds.shape();
    if shape.len() != 2 {
        return Err(bad(
            file,
            key,
            format!("shape {shape:?}, expected (T, {what})"),
        ));
    }
    let (t, d, transposed) = if widths.contains(&shape[1]) {
        (shape[0], shape[1], false)
    } else if widths.contains(&shape[0]) {
        (shape[1], shape[0], true)
    } else {
        return Err(bad(
            file,
            key,
            format!("shape {shape:?}, expected (T, {what})"),
        ));
    };
    if t > MAX_FRAMES {
        return Err(bad(
            file,
            key,
            format!("{t} frames, more than the {MAX_FRAMES} read"),
        ));
    }
    let raw = ds.read_raw::<f64>().map_err(|e| bad(file, key, e))?;
    if raw.len() != t * d {
        return Err(bad(file, key, "short read"));
    }
    let v = if transposed {
        let mut v = vec![0.0; t * d];
        for c in 0..d {
            for k in 0..t {
                v[k * d + c] = raw[c * t + k];
            }
        }
        v
    } else {
        raw
    };
    Ok((v, t, d))
}

/// Reads one `<ULID>.hdf5`.
pub fn read_arrays(file: &Path) -> Result<ActionnetArrays, SourceError> {
    let f = File::open(file).map_err(|e| bad(file, "/", format!("cannot open as HDF5: {e}")))?;
    let robot_widths = [32, 29];
    let (state_robot, t, robot_width) = read_matrix(
        &f,
        file,
        "/state/robot",
        &robot_widths,
        "32 (GR1) or 29 (GR2)",
    )?;
    let hand_what = "12 (two 6-DoF hands)";
    let hand_shape = f
        .dataset("/state/hand")
        .map_err(|e| {
            bad(
                file,
                "/state/hand",
                format!("missing or not a dataset: {e}"),
            )
        })?
        .shape();
    if hand_shape.len() == 2
        && (hand_shape[1] == 24 || (hand_shape[0] == 24 && hand_shape[1] != 12))
    {
        return Err(bad(
            file,
            "/state/hand",
            "24 columns: the 12-DoF Fourier hand has no codebook embodiment yet (only the 6-DoF hand, 12 columns)",
        ));
    }
    let (state_hand, th, hand_width) = read_matrix(&f, file, "/state/hand", &[12], hand_what)?;
    let check_t = |key: &str, n: usize| -> Result<(), SourceError> {
        if n != t {
            return Err(bad(
                file,
                key,
                format!("{n} frames, but /state/robot has {t}"),
            ));
        }
        Ok(())
    };
    check_t("/state/hand", th)?;
    let ts = f
        .dataset("timestamp")
        .map_err(|e| bad(file, "/timestamp", format!("missing or not a dataset: {e}")))?;
    let shape = ts.shape();
    if !(shape.len() == 1 || (shape.len() == 2 && shape[1] == 1)) || shape[0] != t {
        return Err(bad(
            file,
            "/timestamp",
            format!("shape {shape:?}, expected ({t},)"),
        ));
    }
    let timestamp = ts
        .read_raw::<f64>()
        .map_err(|e| bad(file, "/timestamp", e))?;
    if f.link_exists("/state/pose") {
        let (_, tp, _) = read_matrix(&f, file, "/state/pose", &[27], "27")?;
        check_t("/state/pose", tp)?;
    }
    let action_robot = if f.link_exists("/action/robot") {
        let (v, n, w) = read_matrix(&f, file, "/action/robot", &robot_widths, "32 or 29")?;
        check_t("/action/robot", n)?;
        if w != robot_width {
            return Err(bad(
                file,
                "/action/robot",
                format!("{w} columns, but /state/robot has {robot_width}"),
            ));
        }
        Some(v)
    } else {
        None
    };
    let action_hand = if f.link_exists("/action/hand") {
        let (v, n, _) = read_matrix(&f, file, "/action/hand", &[12], hand_what)?;
        check_t("/action/hand", n)?;
        Some(v)
    } else {
        None
    };
    Ok(ActionnetArrays {
        frames: t,
        robot_width,
        hand_width,
        state_robot,
        action_robot,
        state_hand,
        action_hand,
        timestamp,
    })
}
