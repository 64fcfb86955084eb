//! Frames: device axes to a right-handed world frame, the wrist frame from keypoints 0, 5 and 9, the
//! operator frame, and the robot root frame.
//!
//! - **World** (satdata's): right-handed, x forward, y left, z up, metres.
//! - **OpenXR** spaces are right-handed with x right, y up, z backward: world = `OPENXR_TO_WORLD` * p.
//! - **Unity** (the Quest hand-tracking-streamer app) is left-handed with x right, y up, z forward:
//!   world = `UNITY_TO_WORLD` * p, a reflection (determinant -1); rotations convert as M R M^T.
//! - **Wrist (MANO) frame** from keypoints 0 (wrist), 5 (index MCP), 9 (middle MCP): x from the middle
//!   knuckle to the wrist, y the normal of the plane of the three points, z = x × y, signed so that z points
//!   from the middle toward the index knuckle (as `dex_retargeting` estimates it from MediaPipe keypoints).
//! - **Operator frame** = wrist frame times `OPERATOR2MANO` of the hand: x out of the palm, y toward the
//!   thumb side of a right hand (the little-finger side of a left hand), z from the wrist to the fingers.
//! - **Robot root frame**: the operator frame rotated by the config's root rotation.

use nalgebra::{Matrix3, Vector3};

use super::config::{RetargetConfig, RootFrame};
use super::kinematics::RobotModel;
use super::{Hand, KEYPOINTS, Keypoints, RetargetError};

/// Unity (left-handed: x right, y up, z forward) to world (x forward, y left, z up).
pub fn unity_to_world() -> Matrix3<f64> {
    Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0)
}

/// OpenXR (right-handed: x right, y up, z backward) to world (x forward, y left, z up).
pub fn openxr_to_world() -> Matrix3<f64> {
    Matrix3::new(0.0, 0.0, -1.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0)
}

/// `OPERATOR2MANO` of `dex_retargeting`: operator coordinates = (wrist-frame coordinates) * this.
pub fn operator_to_mano(hand: Hand) -> Matrix3<f64> {
    match hand {
        Hand::Right => Matrix3::new(0.0, 0.0, -1.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0),
        Hand::Left => Matrix3::new(0.0, 0.0, -1.0, 1.0, 0.0, 0.0, 0.0, -1.0, 0.0),
    }
}

fn v(p: &[f64; 3]) -> Vector3<f64> {
    Vector3::new(p[0], p[1], p[2])
}

/// The wrist frame (columns: x, plane normal, z) from keypoints 0, 5 and 9, or `None` when the three
/// points are (nearly) collinear.
pub fn wrist_frame(keypoints: &Keypoints) -> Option<Matrix3<f64>> {
    let p0 = v(&keypoints[0]);
    let p5 = v(&keypoints[5]);
    let p9 = v(&keypoints[9]);
    let normal = (p5 - p0).cross(&(p9 - p0));
    let scale = (p5 - p0).norm() * (p9 - p0).norm();
    if normal.norm() <= 1e-9 * scale.max(1e-12) || !normal.norm().is_finite() || !scale.is_finite()
    {
        return None;
    }
    let mut normal = normal.normalize();
    let x = p0 - p9;
    let x = (x - normal * x.dot(&normal)).try_normalize(1e-12)?;
    let mut z = x.cross(&normal);
    if z.dot(&(p5 - p9)) < 0.0 {
        normal = -normal;
        z = -z;
    }
    Some(Matrix3::from_columns(&[x, normal, z]))
}

/// Rotation from world coordinates to operator coordinates for these keypoints.
pub fn world_to_operator(keypoints: &Keypoints, hand: Hand) -> Option<Matrix3<f64>> {
    wrist_frame(keypoints).map(|f| operator_to_mano(hand).transpose() * f.transpose())
}

/// Keypoints in the operator frame, the wrist at the origin; `None` for a degenerate hand.
pub fn to_operator(keypoints: &Keypoints, hand: Hand) -> Option<Keypoints> {
    let r = world_to_operator(keypoints, hand)?;
    let p0 = v(&keypoints[0]);
    let mut out = [[0.0; 3]; KEYPOINTS];
    for (o, k) in out.iter_mut().zip(keypoints) {
        let p = r * (v(k) - p0);
        *o = [p.x, p.y, p.z];
    }
    Some(out)
}

/// The robot's keypoint points (config `[[keypoints]]`) at degrees of freedom `q`, in the root frame.
pub fn robot_keypoints(
    config: &RetargetConfig,
    model: &RobotModel,
    q: &[f64],
) -> Result<Keypoints, RetargetError> {
    if config.keypoints.len() != KEYPOINTS {
        return Err(RetargetError::Config {
            file: config.file.clone(),
            message: "no [[keypoints]] table (21 robot points)".into(),
        });
    }
    let mut ws = model.workspace();
    model.forward(q, &mut ws);
    let mut out = [[0.0; 3]; KEYPOINTS];
    for (o, k) in out.iter_mut().zip(&config.keypoints) {
        let link = model
            .link_index(&k.link)
            .ok_or_else(|| RetargetError::Config {
                file: config.file.clone(),
                message: format!("keypoint link `{}` is not in the robot model", k.link),
            })?;
        let p = model.link_pose(link, &ws) * nalgebra::Point3::from(v(&k.offset));
        *o = [p.x, p.y, p.z];
    }
    Ok(out)
}

/// The degrees of freedom at zero, clamped into their limits.
pub fn neutral_dofs(model: &RobotModel) -> Vec<f64> {
    model
        .dofs()
        .iter()
        .map(|d| 0.0f64.clamp(d.lower, d.upper))
        .collect()
}

/// Rotation from operator coordinates to robot root coordinates for `config`.
pub fn root_rotation(
    config: &RetargetConfig,
    model: &RobotModel,
    hand: Hand,
) -> Result<Matrix3<f64>, RetargetError> {
    if let Some(r) = config.root_rotation {
        return Ok(r);
    }
    match config.root_frame {
        RootFrame::Operator => Ok(Matrix3::identity()),
        RootFrame::Keypoints => {
            let k = robot_keypoints(config, model, &neutral_dofs(model))?;
            let to_op = world_to_operator(&k, hand).ok_or_else(|| RetargetError::Config {
                file: config.file.clone(),
                message: "keypoints 0, 5 and 9 of [[keypoints]] are collinear: no wrist frame"
                    .into(),
            })?;
            Ok(to_op.transpose())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn device_axes_map_to_world_as_documented() {
        // OpenXR forward is -z; Unity forward is +z; both are world +x. Up is y in both, world z.
        assert_eq!(
            openxr_to_world() * Vector3::new(0.0, 0.0, -1.0),
            Vector3::x()
        );
        assert_eq!(unity_to_world() * Vector3::new(0.0, 0.0, 1.0), Vector3::x());
        assert_eq!(openxr_to_world() * Vector3::y(), Vector3::z());
        assert_eq!(unity_to_world() * Vector3::y(), Vector3::z());
        // OpenXR right (+x) and Unity right (+x) are world -y (y points left).
        assert_eq!(openxr_to_world() * Vector3::x(), -Vector3::y());
        assert_eq!(unity_to_world() * Vector3::x(), -Vector3::y());
        assert!((openxr_to_world().determinant() - 1.0).abs() < 1e-12);
        assert!((unity_to_world().determinant() + 1.0).abs() < 1e-12);
    }

    #[test]
    fn operator_frame_of_a_right_hand() {
        // A flat right hand, palm facing world -z (down), fingers along world +x, thumb toward +y.
        let mut k = [[0.0; 3]; KEYPOINTS];
        k[5] = [0.09, 0.025, 0.0]; // index knuckle, toward the thumb
        k[9] = [0.095, 0.0, 0.0]; // middle knuckle
        k[4] = [0.05, 0.08, -0.01]; // thumb tip
        let op = to_operator(&k, Hand::Right).unwrap();
        // Operator: z along the fingers, y toward the thumb, x out of the palm (world -z).
        assert!((op[9][2] - 0.095).abs() < 1e-12 && op[9][0].abs() < 1e-12);
        assert!(op[5][1] > 0.02);
        assert!(op[4][1] > 0.07 && (op[4][0] - 0.01).abs() < 1e-12);
        // The mirrored left hand: y then points to the little finger, so the thumb has y < 0.
        let mut l = k;
        for p in l.iter_mut() {
            p[1] = -p[1];
        }
        let op = to_operator(&l, Hand::Left).unwrap();
        assert!(op[4][1] < -0.07 && (op[4][0] - 0.01).abs() < 1e-12);
        // Degenerate: all points on a line.
        let mut d = [[0.0; 3]; KEYPOINTS];
        d[5] = [0.1, 0.0, 0.0];
        d[9] = [0.2, 0.0, 0.0];
        assert!(to_operator(&d, Hand::Right).is_none());
    }
}
