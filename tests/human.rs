//! `satdata ingest human`: the MANO and keypoint paths agree on a motion made from known joint angles, each
//! upstream layout ingests (committed samples, and the real Aria and DexCap files when ../shared is there),
//! bad input names the file and frame, and Python's pickles and numpy read what the project writes.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use glam::{DMat3, DMat4, DQuat, DVec3};
use satdata::codebook::Codebook;
use satdata::fixtures::human as samples;
use satdata::shard::{Dataset, SampleView};
use satdata::sources::Source;
use satdata::sources::human::hand_model::{self, JOINTS, Side};
use satdata::sources::human::mano::{NpzArray, write_npz};
use satdata::sources::human::pickle::{self, PyValue};
use satdata::sources::human::{HumanFormat, HumanOptions, HumanSource};

fn ingest(inputs: &[PathBuf], options: HumanOptions, out: &Path) -> satdata::pipeline::RunSummary {
    let src = HumanSource::new(inputs.to_vec(), options).unwrap();
    let mut o = common::small_options();
    o.clouds.points = 64;
    common::build(&[&src], out, &o)
}

fn samples_dir() -> PathBuf {
    common::root().join("samples/human")
}

// ---- MANO's own kinematic tree, written here independently of the library ---------------------------

/// MANO_RIGHT.pkl's mean-shape rest joints (J_regressor . v_template, metres, MANO joint order), as
/// printed by public smplx users of the model (the `default` table of a smplx MANO inverse-kinematics
/// script; the wrist row is also the `t_mano` / `BIAS` constant of several MANO repositories).
const MANO_J: [[f64; 3]; 16] = [
    [0.09566994, 0.00638343, 0.0061863],
    [0.00757268, 0.00118307, 0.0268723],
    [-0.02510622, 0.00519243, 0.02908936],
    [-0.04726213, 0.003894, 0.02897524],
    [0.00100949, 0.00490447, 0.00282876],
    [-0.03017318, 0.00676579, -0.00276574],
    [-0.05307782, 0.00551369, -0.00671026],
    [0.02688296, -0.0035569, -0.03702303],
    [0.00986855, -0.00349507, -0.04952181],
    [-0.00599835, -0.00418623, -0.05985371],
    [0.01393437, 0.00242601, -0.02048689],
    [-0.0143799, 0.00449301, -0.02558542],
    [-0.03790042, 0.0028049, -0.03321924],
    [0.07158022, -0.00913891, 0.03199915],
    [0.05194698, -0.00824762, 0.0556987],
    [0.02972924, -0.01368059, 0.07022282],
];

/// Fingertips (index, middle, pinky, ring, thumb): the DIP (thumb IP) joint plus the origin of the fixed
/// `right_<finger>_tip` joint of ArtiGrasp's MANO URDF (zdchan/artigrasp@b575b6f
/// rsc/mano_double/rhand_mano.urdf; see human/hand_skeleton.toml).
const URDF_TIP_OFFSETS: [[f64; 3]; 5] = [
    [
        -0.025482177734375,
        0.001184116583317518,
        -0.0005013830959796906,
    ],
    [
        -0.0256921648979187,
        0.003846850246191025,
        -0.004136247560381889,
    ],
    [
        -0.01709342189133167,
        0.001548676285892725,
        -0.01031537726521492,
    ],
    [
        -0.02443568781018257,
        0.003858924377709627,
        -0.007340483367443085,
    ],
    [
        -0.02601354569196701,
        -0.002678442746400833,
        0.02388214319944382,
    ],
];

fn mano_tip(finger: usize) -> DVec3 {
    DVec3::from(MANO_J[3 + finger * 3]) + DVec3::from(URDF_TIP_OFFSETS[finger])
}

/// The tip source is built on the same template: some of the URDF's joint origins (child minus parent,
/// `right_index1_x`, `right_index2_x`, `right_index3_x`, `right_pinky2_x`, `right_thumb3_x`) against the
/// joint table, and the library's tips against the test's own sum.
#[test]
fn template_tips_come_from_a_urdf_on_the_same_template() {
    let j = |i: usize| DVec3::from(MANO_J[i]);
    let origins = [
        (
            1,
            0,
            [
                -0.08809725940227509,
                -0.005200356710702181,
                0.02068599313497543,
            ],
        ),
        (
            2,
            1,
            [
                -0.03267890214920044,
                0.004009355790913105,
                0.002217065542936325,
            ],
        ),
        (
            3,
            2,
            [
                -0.02215591073036194,
                -0.001298423390835524,
                -0.000114118680357933,
            ],
        ),
        (
            8,
            7,
            [
                -0.01701441034674644,
                6.182515062391758e-05,
                -0.01249878108501434,
            ],
        ),
        (
            15,
            14,
            [
                -0.02221773564815521,
                -0.005432971753180027,
                0.01452412083745003,
            ],
        ),
    ];
    for (child, parent, o) in origins {
        let d = (j(child) - j(parent) - DVec3::from(o)).abs().max_element();
        assert!(d < 1e-8, "joint {child}: {d}");
    }
    let lib = satdata::sources::human::hand_model::HandSkeleton::template_geometry();
    for f in 0..5 {
        let d = (lib.tips[f] - mano_tip(f)).length();
        assert!(d < 1e-8, "tip {f}: {} vs {}", lib.tips[f], mano_tip(f));
    }
}

/// Rodrigues' formula.
fn rodrigues(v: DVec3) -> DMat3 {
    let theta = v.length();
    if theta < 1e-15 {
        return DMat3::IDENTITY;
    }
    let k = v / theta;
    let kx = DMat3::from_cols(
        DVec3::new(0.0, k.z, -k.y),
        DVec3::new(-k.z, 0.0, k.x),
        DVec3::new(k.y, -k.x, 0.0),
    );
    DMat3::IDENTITY + kx * theta.sin() + kx * kx * (1.0 - theta.cos())
}

/// Axis-angle of a rotation matrix (angle below pi).
fn log_rotation(r: &DMat3) -> DVec3 {
    let c = ((r.x_axis.x + r.y_axis.y + r.z_axis.z - 1.0) / 2.0).clamp(-1.0, 1.0);
    let theta = c.acos();
    let w = DVec3::new(
        r.y_axis.z - r.z_axis.y,
        r.z_axis.x - r.x_axis.z,
        r.x_axis.y - r.y_axis.x,
    );
    if theta < 1e-12 {
        return w / 2.0;
    }
    w * (theta / (2.0 * theta.sin()))
}

/// The documented anatomical frame of MANO joint `j` (1..=15) of the right template: x along the rest
/// bone, z the palm normal (fingers) or minus the palm's long axis (thumb) made orthogonal to x.
fn anatomical_frame(j: usize) -> DMat3 {
    anatomical_frame_in(&template_geometry(), j)
}

/// A right hand's rest joints (MANO order) and tips (MANO finger order).
struct Geometry {
    joints: [DVec3; 16],
    tips: [DVec3; 5],
}

fn template_geometry() -> Geometry {
    Geometry {
        joints: MANO_J.map(DVec3::from),
        tips: std::array::from_fn(mano_tip),
    }
}

/// [`anatomical_frame`] on any rest geometry.
fn anatomical_frame_in(g: &Geometry, j: usize) -> DMat3 {
    let p = |i: usize| g.joints[i];
    let finger = (j - 1) / 3;
    let child = if (j - 1) % 3 == 2 {
        g.tips[finger]
    } else {
        p(j + 1)
    };
    let x = (child - p(j)).normalize();
    let long = (p(4) - p(0)).normalize();
    let normal = {
        let n = (p(7) - p(0)).cross(p(1) - p(0));
        (n - long * n.dot(long)).normalize()
    };
    let reference = if finger == 4 { -long } else { normal };
    let z = (reference - x * reference.dot(x)).normalize();
    DMat3::from_cols(x, z.cross(x), z)
}

const MIRROR_X: DMat3 = DMat3::from_cols(DVec3::NEG_X, DVec3::Y, DVec3::Z);

/// Posed MANO joints (+ tips) in MediaPipe order for `theta` (15 axis-angles relative to the parent, in
/// the canonical frame), `global` and `trans`: every point rotates about the rest wrist J_0, then trans.
fn mano_keypoints(theta: &[DVec3; 15], global: DVec3, trans: DVec3, left: bool) -> [DVec3; 21] {
    mano_keypoints_in(&template_geometry(), theta, global, trans, left)
}

/// [`mano_keypoints`] on any rest geometry.
fn mano_keypoints_in(
    geometry: &Geometry,
    theta: &[DVec3; 15],
    global: DVec3,
    trans: DVec3,
    left: bool,
) -> [DVec3; 21] {
    let m = |v: DVec3| if left { MIRROR_X * v } else { v };
    let rest = |i: usize| m(geometry.joints[i]);
    let g0 = rodrigues(global);
    let wrist = rest(0) + trans;
    // MediaPipe keypoints of MANO finger f (index, middle, pinky, ring, thumb).
    let kp = [
        [5, 6, 7, 8],
        [9, 10, 11, 12],
        [17, 18, 19, 20],
        [13, 14, 15, 16],
        [1, 2, 3, 4],
    ];
    let mut out = [DVec3::ZERO; 21];
    out[0] = wrist;
    for f in 0..5 {
        let mut g = g0;
        let mut pos = wrist;
        let mut parent_rest = rest(0);
        for k in 0..3 {
            let j = 1 + f * 3 + k;
            pos += g * (rest(j) - parent_rest);
            out[kp[f][k]] = pos;
            g *= rodrigues(theta[j - 1]);
            parent_rest = rest(j);
        }
        out[kp[f][3]] = pos + g * (m(geometry.tips[f]) - parent_rest);
    }
    out
}

/// A small deterministic generator (xorshift) of uniform numbers.
struct Rng(u64);
impl Rng {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// Random anatomically plausible angles (degrees in the ranges below, radians out), fists included:
/// every third frame is a fist (MCP 75-90, PIP 90-110).
fn plausible_angles(rng: &mut Rng, fist: bool) -> [[f64; 3]; 15] {
    let d = f64::to_radians;
    std::array::from_fn(|j| {
        let (finger, k) = (j / 3, j % 3);
        let mut u = |lo: f64, hi: f64| d(rng.uniform(lo, hi));
        if finger == 4 {
            match k {
                0 => [u(-20.0, 50.0), u(-10.0, 50.0), u(-20.0, 20.0)],
                1 => [u(0.0, 60.0), u(-5.0, 5.0), u(-5.0, 5.0)],
                _ => [u(-10.0, 80.0), u(-5.0, 5.0), u(-5.0, 5.0)],
            }
        } else {
            match (k, fist) {
                (0, false) => [u(-10.0, 90.0), u(-15.0, 15.0), u(-10.0, 10.0)],
                (0, true) => [u(75.0, 90.0), u(-10.0, 10.0), u(-10.0, 10.0)],
                (1, false) => [u(0.0, 110.0), u(-5.0, 5.0), u(-5.0, 5.0)],
                (1, true) => [u(90.0, 110.0), u(-5.0, 5.0), u(-5.0, 5.0)],
                _ => [u(0.0, 80.0), u(-5.0, 5.0), u(-5.0, 5.0)],
            }
        }
    })
}

/// The error statistics of one channel kind.
#[derive(Default)]
struct Errors(Vec<f64>);
impl Errors {
    fn mean(&self) -> f64 {
        self.0.iter().sum::<f64>() / self.0.len() as f64
    }
    fn quantile(&self, q: f64) -> f64 {
        let mut v = self.0.clone();
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * q).round() as usize]
    }
    fn max(&self) -> f64 {
        self.0.iter().copied().fold(0.0, f64::max)
    }
}

fn rotation_from_6d(v: &[f64]) -> DMat3 {
    let x = DVec3::new(v[0], v[1], v[2]).normalize();
    let y = DVec3::new(v[3], v[4], v[5]);
    let y = (y - x * y.dot(x)).normalize();
    DMat3::from_cols(x, y, x.cross(y))
}

/// Both paths against ground truth that the library did not make: poses drawn in the documented joint
/// frames of MANO's published template, turned into MANO axis-angles and posed with MANO's own
/// kinematic tree (Rodrigues per joint, twist included, rotation about J_0 then trans), written as a
/// MANO npz and as keypoint npy files, and read back by `ingest human`.
#[test]
fn mano_tree_poses_come_back_on_both_paths() {
    let dir = tempfile::tempdir().unwrap();
    let n = 600;
    let times: Vec<f64> = (0..n).map(|k| k as f64 / 30.0).collect();
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let mut truth: Vec<(Side, Vec<[[f64; 3]; 15]>)> = Vec::new();
    let mut arrays = Vec::new();
    let kp_dir = dir.path().join("kp");
    std::fs::create_dir_all(&kp_dir).unwrap();
    let mut wrists: BTreeMap<(&str, usize), (DVec3, DMat3)> = BTreeMap::new();
    for side in [Side::Right, Side::Left] {
        let left = side == Side::Left;
        let s = side.as_str();
        let (mut g_all, mut p_all, mut t_all, mut kp_all) = (vec![], vec![], vec![], vec![]);
        let mut angles_all = Vec::new();
        for f in 0..n {
            let angles = plausible_angles(&mut rng, f % 3 == 0);
            let theta: [DVec3; 15] = std::array::from_fn(|j| {
                let a = anatomical_frame(j + 1);
                let [b, sp, tw] = angles[j];
                let local = DMat3::from_rotation_y(b)
                    * DMat3::from_rotation_z(sp)
                    * DMat3::from_rotation_x(tw);
                let r = a * local * a.transpose();
                log_rotation(&if left { MIRROR_X * r * MIRROR_X } else { r })
            });
            let global = DVec3::new(
                rng.uniform(-2.0, 2.0),
                rng.uniform(-2.0, 2.0),
                rng.uniform(-2.0, 2.0),
            );
            let trans = DVec3::new(
                rng.uniform(-0.3, 0.3),
                rng.uniform(-0.3, 0.3),
                rng.uniform(0.2, 0.8),
            );
            let kp = mano_keypoints(&theta, global, trans, left);
            // The documented wrist frame, from the posed palm.
            let x = (kp[9] - kp[0]).normalize();
            let (index, pinky) = (kp[5] - kp[0], kp[17] - kp[0]);
            let dorsal = if left {
                index.cross(pinky)
            } else {
                pinky.cross(index)
            };
            let z = (dorsal - x * dorsal.dot(x)).normalize();
            wrists.insert((s, f), (kp[0], DMat3::from_cols(x, z.cross(x), z)));
            g_all.extend(global.to_array());
            p_all.extend(theta.iter().flat_map(|v| v.to_array()));
            t_all.extend(trans.to_array());
            kp_all.extend(kp.iter().flat_map(|v| v.to_array()));
            angles_all.push(angles);
        }
        arrays.push((format!("{s}_global_orient"), vec![n, 3], g_all));
        arrays.push((format!("{s}_pose"), vec![n, 45], p_all));
        arrays.push((format!("{s}_trans"), vec![n, 3], t_all));
        let kp_path = kp_dir.join(format!("fist_{s}.npy"));
        satdata::npy_format::write(&kp_path, &[n, 21, 3], &kp_all).unwrap();
        satdata::npy_format::write(
            &kp_dir.join(format!("fist_{s}.timestamps.npy")),
            &[n],
            &times,
        )
        .unwrap();
        truth.push((side, angles_all));
    }
    arrays.push(("timestamps".into(), vec![n], times.clone()));
    let npz = dir.path().join("fist.npz");
    let entries: Vec<NpzArray> = arrays
        .iter()
        .map(|(name, shape, v)| NpzArray::F64(name, shape.clone(), v.clone()))
        .collect();
    write_npz(&npz, &entries).unwrap();

    let load = |input: &Path| -> Vec<satdata::episode::Episode> {
        let src = HumanSource::new(vec![input.to_path_buf()], HumanOptions::default()).unwrap();
        src.list()
            .unwrap()
            .iter()
            .flat_map(|k| src.load(k).unwrap())
            .collect()
    };
    let mano = load(&npz);
    let kp = load(&kp_dir);
    assert_eq!((mano.len(), kp.len()), (2, 2));
    let (mut mano_err, mut bend, mut splay) =
        (Errors::default(), Errors::default(), Errors::default());
    let (mut wrist_mm, mut wrist_deg) = (0.0f64, 0.0f64);
    for (side, angles) in &truth {
        let s = side.as_str();
        let m = mano
            .iter()
            .find(|e| e.embodiment == side.embodiment())
            .unwrap();
        let k = kp
            .iter()
            .find(|e| e.embodiment == side.embodiment())
            .unwrap();
        assert_eq!(m.joint_names.len(), 54);
        // Keypoints: wrist, MCP/CMC bend + splay, PIP/DIP bend: nothing keypoints do not determine.
        assert_eq!(k.joint_names.len(), 9 + 5 * 4);
        assert!(
            !k.joint_names
                .iter()
                .any(|n| n.ends_with(".twist") || n == "index2.splay")
        );
        assert_eq!((m.positions.frames(), k.positions.frames()), (n, n));
        let col = |e: &satdata::episode::Episode, name: &str| {
            e.joint_names.iter().position(|x| x == name)
        };
        for (f, want) in angles.iter().enumerate() {
            let (mrow, krow) = (m.positions.frame(f), k.positions.frame(f));
            for (j, want_j) in want.iter().enumerate() {
                for (c, &truth) in want_j.iter().enumerate() {
                    let name = hand_model::joint_name(j, c);
                    let i = col(m, &name).unwrap();
                    mano_err.0.push((mrow[i] - truth).abs().to_degrees());
                    if let Some(i) = col(k, &name) {
                        let e = (krow[i] - truth).abs().to_degrees();
                        if c == 0 {
                            bend.0.push(e)
                        } else {
                            splay.0.push(e)
                        }
                    }
                }
            }
            // Wrist channels: both paths, against the posed wrist and its documented frame.
            let (pos, frame) = wrists[&(s, f)];
            for row in [mrow, krow] {
                let p = DVec3::new(row[0], row[1], row[2]);
                wrist_mm = wrist_mm.max((p - pos).length() * 1000.0);
                let r = rotation_from_6d(&row[3..9]);
                wrist_deg =
                    wrist_deg.max(log_rotation(&(r.transpose() * frame)).length().to_degrees());
            }
        }
    }
    eprintln!(
        "MANO-tree poses ({} per hand, a third of them fists): MANO path max error {:.2e} deg; keypoint path bend mean {:.2} / p99 {:.2} / max {:.2} deg, MCP/CMC splay mean {:.2} / p99 {:.2} deg; wrist max {:.3} mm, {:.3} deg",
        n,
        mano_err.max(),
        bend.mean(),
        bend.quantile(0.99),
        bend.max(),
        splay.mean(),
        splay.quantile(0.99),
        wrist_mm,
        wrist_deg
    );
    assert!(mano_err.max() <= 0.1, "MANO path: {}", mano_err.max());
    assert!(
        bend.mean() <= 2.0 && bend.quantile(0.99) <= 6.0,
        "keypoint bend: mean {} p99 {}",
        bend.mean(),
        bend.quantile(0.99)
    );
    assert!(splay.mean() <= 3.0, "keypoint splay: mean {}", splay.mean());
    assert!(
        wrist_mm <= 1.0 && wrist_deg <= 1.0,
        "wrist: {wrist_mm} mm, {wrist_deg} deg"
    );
}

/// With `--mano-model`, the joint frames and the wrist come from the model's own rest joints,
/// `J_regressor . (v_template + shapedirs . beta)`, and its fingertip vertices: a model whose shape differs
/// from the template (a bigger hand, a pinky that beta moves) gives back the angles it was posed with and
/// the wrist at trans + J_0(beta); the template does not.
#[test]
fn mano_model_rest_joints_follow_the_regressor_and_betas() {
    let dir = tempfile::tempdir().unwrap();
    const V: usize = 778;
    let scale = 1.08;
    let tips_v = [317usize, 444, 673, 556, 745];
    let mut v_template = vec![DVec3::ZERO; V];
    let template = template_geometry();
    for j in 0..16 {
        v_template[j] = template.joints[j] * scale;
        v_template[100 + j] = template.joints[j] * scale;
    }
    for (f, &v) in tips_v.iter().enumerate() {
        v_template[v] = template.tips[f] * scale;
    }
    // beta_0 moves the pinky (joints 7-9 and its tip) and the wrist.
    let mut shapedirs = vec![[DVec3::ZERO; 10]; V];
    for v in [7, 8, 9, 107, 108, 109, 673] {
        shapedirs[v][0] = DVec3::new(0.0, 0.004, -0.006);
    }
    for v in [0, 100] {
        shapedirs[v][0] = DVec3::new(0.003, 0.0, 0.0);
    }
    let betas = [1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let posed_vertex = |v: usize| v_template[v] + shapedirs[v][0] * betas[0];
    let geometry = Geometry {
        joints: std::array::from_fn(posed_vertex),
        tips: std::array::from_fn(|f| posed_vertex(tips_v[f])),
    };
    let mut regressor = vec![0.0; 16 * V];
    for j in 0..16 {
        regressor[j * V + j] = 0.5;
        regressor[j * V + 100 + j] = 0.5;
    }
    let model = dir.path().join("MANO_RIGHT.pkl");
    let flat = |v: &[DVec3]| v.iter().flat_map(|p| p.to_array()).collect::<Vec<f64>>();
    let value = PyValue::Dict(vec![
        (
            "hands_components".into(),
            PyValue::F32(vec![45, 45], identity_components()),
        ),
        ("hands_mean".into(), PyValue::F32(vec![45], vec![0.0; 45])),
        (
            "v_template".into(),
            PyValue::F64(vec![V, 3], flat(&v_template)),
        ),
        (
            "shapedirs".into(),
            PyValue::F64(
                vec![V, 3, 10],
                shapedirs
                    .iter()
                    .flat_map(|d| {
                        (0..3).flat_map(move |a| (0..10).map(move |b| d[b].to_array()[a]))
                    })
                    .collect(),
            ),
        ),
        ("J_regressor".into(), PyValue::F64(vec![16, V], regressor)),
    ]);
    std::fs::write(&model, pickle::write(&value)).unwrap();

    let mut rng = Rng(0x5151_2323_abab_7777);
    let n = 60;
    let (mut g_all, mut p_all, mut t_all, mut truth) = (vec![], vec![], vec![], vec![]);
    for f in 0..n {
        let angles = plausible_angles(&mut rng, f % 3 == 0);
        let theta: [DVec3; 15] = std::array::from_fn(|j| {
            let a = anatomical_frame_in(&geometry, j + 1);
            let [b, sp, tw] = angles[j];
            log_rotation(
                &(a * (DMat3::from_rotation_y(b)
                    * DMat3::from_rotation_z(sp)
                    * DMat3::from_rotation_x(tw))
                    * a.transpose()),
            )
        });
        let global = DVec3::new(
            rng.uniform(-2.0, 2.0),
            rng.uniform(-2.0, 2.0),
            rng.uniform(-2.0, 2.0),
        );
        let trans = DVec3::new(rng.uniform(-0.3, 0.3), 0.1, 0.5);
        let kp = mano_keypoints_in(&geometry, &theta, global, trans, false);
        g_all.extend(global.to_array());
        p_all.extend(theta.iter().flat_map(|v| v.to_array()));
        t_all.extend(trans.to_array());
        truth.push((angles, kp[0]));
    }
    let npz = dir.path().join("shaped.npz");
    write_npz(
        &npz,
        &[
            NpzArray::F64(
                "timestamps",
                vec![n],
                (0..n).map(|k| k as f64 / 30.0).collect(),
            ),
            NpzArray::F64("right_global_orient", vec![n, 3], g_all),
            NpzArray::F64("right_pose", vec![n, 45], p_all),
            NpzArray::F64("right_trans", vec![n, 3], t_all),
            NpzArray::F64("right_betas", vec![10], betas.to_vec()),
        ],
    )
    .unwrap();
    let errors = |models: Vec<PathBuf>| {
        let opts = HumanOptions {
            mano_models: models,
            ..HumanOptions::default()
        };
        let src = HumanSource::new(vec![npz.clone()], opts).unwrap();
        let e = src.load(&src.list().unwrap()[0]).unwrap().remove(0);
        let (mut angle, mut wrist): (f64, f64) = (0.0, 0.0);
        for (f, (angles, w)) in truth.iter().enumerate() {
            let row = e.positions.frame(f);
            wrist = wrist.max((DVec3::new(row[0], row[1], row[2]) - *w).length());
            for j in 0..JOINTS {
                for c in 0..3 {
                    angle = angle.max((row[9 + 3 * j + c] - angles[j][c]).abs().to_degrees());
                }
            }
        }
        (angle, wrist, e.metadata["joint_frames"].clone())
    };
    let (angle, wrist, note) = errors(vec![model]);
    eprintln!("MANO model geometry: max angle error {angle:.2e} deg, wrist {wrist:.2e} m");
    assert!(
        note.contains("J_regressor") && note.contains("10 betas"),
        "{note}"
    );
    assert!(angle <= 0.1 && wrist < 1e-6, "{angle} deg, {wrist} m");
    // The mean-shape template is wrong for this hand: the wrist is off by J_0's change, the pinky's
    // frames by its moved rest directions.
    let (angle, wrist, note) = errors(vec![]);
    assert!(note.contains("template"), "{note}");
    assert!(angle > 1.0 && wrist > 0.005, "{angle} deg, {wrist} m");
}

/// ADT: a sequence in projectaria_tools' documented layout (Skeleton_T.json with the 51 labelled joints,
/// aria_trajectory.csv), its hands posed by MANO's kinematic tree (fingertips dropped, as the Optitrack
/// skeleton has none): MCP bend / splay and PIP bend come back, DIP is not written, the wrist is in the
/// device frame, frames before the trajectory starts are left out.
#[test]
fn adt_sequence_gives_both_hands_in_the_device_frame() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir
        .path()
        .join("Apartment_release_seq")
        .join("1WM103600M1292");
    std::fs::create_dir_all(&seq).unwrap();
    let labels = satdata::sources::human::adt::JOINT_LABELS;
    let joint = |name: &str| labels.iter().position(|l| *l == name).unwrap();
    let mut rng = Rng(0x1234_5678_9abc_def1);
    let n = 60;
    let t0: i64 = 87_551_175_181_659;
    let dt_ns: i64 = 8_333_333;
    // Device: fixed orientation, moving along x; T_world_device rows at 30 Hz from frame 6 on.
    let device_q = DQuat::from_euler(glam::EulerRot::XYZ, 0.4, -1.1, 0.3);
    let device_at = |t: f64| DVec3::new(0.1 + 0.2 * t, 1.5, 2.4);
    let mut traj = String::from(
        "graph_uid,tracking_timestamp_us,utc_timestamp_ns,tx_world_device,ty_world_device,tz_world_device,qx_world_device,qy_world_device,qz_world_device,qw_world_device,quality_score\n",
    );
    let start = t0 + 6 * dt_ns;
    for k in 0..30 {
        let t_ns = start + k * 33_333_333;
        let p = device_at((t_ns - t0) as f64 * 1e-9);
        traj.push_str(&format!(
            "g,{},-1,{},{},{},{},{},{},{},0.9\n",
            t_ns as f64 / 1000.0,
            p.x,
            p.y,
            p.z,
            device_q.x,
            device_q.y,
            device_q.z,
            device_q.w
        ));
    }
    std::fs::write(seq.join("aria_trajectory.csv"), traj).unwrap();
    let mut frames = Vec::new();
    let mut truth = Vec::new();
    for f in 0..n {
        let t_ns = t0 + f as i64 * dt_ns;
        let mut joints = vec![[0.0, 1.0, 2.0]; 51];
        let mut per_side = Vec::new();
        for (side, prefix) in [(Side::Right, 'R'), (Side::Left, 'L')] {
            let left = side == Side::Left;
            let angles = plausible_angles(&mut rng, f % 3 == 0);
            let theta: [DVec3; 15] = std::array::from_fn(|j| {
                let a = anatomical_frame(j + 1);
                let [b, sp, tw] = angles[j];
                let r = a
                    * (DMat3::from_rotation_y(b)
                        * DMat3::from_rotation_z(sp)
                        * DMat3::from_rotation_x(tw))
                    * a.transpose();
                log_rotation(&if left { MIRROR_X * r * MIRROR_X } else { r })
            });
            let global = DVec3::new(
                rng.uniform(-2.0, 2.0),
                rng.uniform(-2.0, 2.0),
                rng.uniform(-2.0, 2.0),
            );
            let trans = DVec3::new(rng.uniform(-0.3, 0.3), 1.0, 2.2);
            let kp = mano_keypoints(&theta, global, trans, left);
            // The left hand is lost in frame 20 (Optitrack writes zeros).
            let lost = left && f == 20;
            let set = |j: &mut Vec<[f64; 3]>, name: String, k: usize| {
                j[joint(&name)] = if lost { [0.0; 3] } else { kp[k].to_array() };
            };
            set(&mut joints, format!("{prefix}Hand"), 0);
            let fingers = [
                ("Thumb", [1, 2, 3]),
                ("Index", [5, 6, 7]),
                ("Middle", [9, 10, 11]),
                ("Ring", [13, 14, 15]),
                ("Pinky", [17, 18, 19]),
            ];
            for (finger, ks) in fingers {
                for (i, k) in ks.iter().enumerate() {
                    set(&mut joints, format!("{prefix}{finger}{}", i + 1), *k);
                }
            }
            per_side.push((side, angles, kp[0], lost));
        }
        frames.push(serde_json::json!({"markers": vec![[0.0, 0.0, 0.0]; 57], "joints": joints, "timestamp_ns": t_ns}));
        truth.push((t_ns, per_side));
    }
    let file = serde_json::json!({"dt_optitrack_minus_device_ns": {"1WM103600M1292": 2138633358000000i64}, "frames": frames});
    std::fs::write(seq.join("Skeleton_T.json"), file.to_string()).unwrap();
    // ADT's other files sit beside it and are not inputs.
    std::fs::write(seq.join("instances.json"), "{}").unwrap();
    std::fs::write(seq.join("metadata.json"), "{}").unwrap();

    let src = HumanSource::new(vec![dir.path().to_path_buf()], HumanOptions::default()).unwrap();
    let keys = src.list().unwrap();
    assert_eq!(keys.len(), 1, "{keys:?}");
    assert_eq!(
        keys[0].id,
        "Apartment_release_seq/1WM103600M1292/Skeleton_T"
    );
    let eps = src.load(&keys[0]).unwrap();
    assert_eq!(eps.len(), 2);
    let (mut bend, mut splay) = (Errors::default(), Errors::default());
    let mut wrist_mm: f64 = 0.0;
    for e in &eps {
        assert_eq!(e.joint_names.len(), 9 + 5 * 3, "{:?}", e.joint_names);
        assert!(!e.joint_names.iter().any(|n| n.ends_with("3.bend")));
        assert!(e.clouds.is_empty() && e.metadata["clouds"].contains("VRS"));
        assert!(e.metadata["frame"].contains("Aria device frame"));
        assert!(e.metadata["dt_optitrack_minus_device_ns"].starts_with("2138633358000000"));
        let side = if e.embodiment == "mano_right" {
            Side::Right
        } else {
            Side::Left
        };
        // Frames 0-5 precede the trajectory; the left hand is lost in frame 20.
        let expected = (6..n).filter(|&f| !(side == Side::Left && f == 20)).count();
        assert_eq!(e.positions.frames(), expected, "{}", e.embodiment);
        for (row_i, &time) in e.timestamps.iter().enumerate() {
            let (t_ns, per_side) = truth
                .iter()
                .find(|(t, _)| (*t as f64 * 1e-9 - time).abs() < 1e-6)
                .unwrap();
            let (_, angles, wrist_world, lost) = per_side.iter().find(|p| p.0 == side).unwrap();
            assert!(!lost);
            let row = e.positions.frame(row_i);
            let device =
                DMat4::from_rotation_translation(device_q, device_at((*t_ns - t0) as f64 * 1e-9));
            let want = device.inverse().transform_point3(*wrist_world);
            wrist_mm = wrist_mm.max((DVec3::new(row[0], row[1], row[2]) - want).length() * 1000.0);
            for (i, name) in e.joint_names.iter().enumerate().skip(9) {
                let j = (0..JOINTS)
                    .find(|&j| {
                        name.starts_with(&hand_model::joint_name(j, 0)[..name.find('.').unwrap()])
                    })
                    .unwrap();
                let c = if name.ends_with(".bend") { 0 } else { 1 };
                let err = (row[i] - angles[j][c]).abs().to_degrees();
                if c == 0 {
                    bend.0.push(err)
                } else {
                    splay.0.push(err)
                }
            }
        }
    }
    eprintln!(
        "ADT fixture: bend mean {:.2} / p99 {:.2} deg, MCP splay mean {:.2} deg, wrist max {:.4} mm",
        bend.mean(),
        bend.quantile(0.99),
        splay.mean(),
        wrist_mm
    );
    assert!(bend.mean() <= 2.0 && bend.quantile(0.99) <= 6.0);
    assert!(splay.mean() <= 3.0);
    assert!(wrist_mm < 1e-3);
    // A skeleton frame with the wrong joint count names the file and frame.
    let bad = seq.join("Skeleton_B.json");
    std::fs::write(
        &bad,
        r#"{"frames": [{"markers": [], "joints": [[0, 0, 0]], "timestamp_ns": 5}]}"#,
    )
    .unwrap();
    let src = HumanSource::new(vec![bad.clone()], HumanOptions::default()).unwrap();
    let err = src.load(&src.list().unwrap()[0]).unwrap_err().to_string();
    assert!(
        err.contains("Skeleton_B.json") && err.contains("frame 0: 1 joints, expected 51"),
        "{err}"
    );
}

/// ADT time: `dt_optitrack_minus_device_ns` (Optitrack minus device, ns) against aria_trajectory.csv, on a
/// fixture with projectaria_tools' test-sequence times (data/gen1/aria_digital_twin_test_data: skeleton
/// frames 87551175181659, 87551183514556, 87551191847452 ns; trajectory rows 87551170910, 87551204238,
/// 87551337550 us; dt 2138633358000000 ns; metadata.json gt_time_domain DEVICE_CAPTURE). The device moves
/// along +x at 1 m/s from the first trajectory row with identity rotation, the right wrist stays at
/// (0.5, 1.0, 2.0) in the scene, so in the device frame its x is 0.5 - (t_device - 87551170910000 ns) * 1e-9:
///   87551175181659 - 87551170910000 = 4271659 ns  -> 0.495728341 m
///   87551183514556 - 87551170910000 = 12604556 ns -> 0.487395444 m
///   87551191847452 - 87551170910000 = 20937452 ns -> 0.479062548 m
/// The same frames written on the Optitrack clock (t + dt, e.g. 87551175181659 + 2138633358000000 =
/// 2226184533181659) with no metadata.json come back at the same device times and positions.
#[test]
fn adt_skeleton_times_land_on_the_device_clock() {
    use satdata::sources::human::adt::{JOINT_LABELS, read_adt_skeleton};
    const DT: i64 = 2_138_633_358_000_000;
    let device_ns: [i64; 3] = [87_551_175_181_659, 87_551_183_514_556, 87_551_191_847_452];
    let optitrack_ns: [i64; 3] = [
        2_226_184_533_181_659,
        2_226_184_541_514_556,
        2_226_184_549_847_452,
    ];
    let want_x = [0.495_728_341, 0.487_395_444, 0.479_062_548];
    let write = |dir: &Path, times: &[i64; 3], metadata: Option<&str>| -> PathBuf {
        std::fs::create_dir_all(dir).unwrap();
        let mut traj = String::from(
            "graph_uid,tracking_timestamp_us,utc_timestamp_ns,tx_world_device,ty_world_device,tz_world_device,qx_world_device,qy_world_device,qz_world_device,qw_world_device,quality_score\n",
        );
        for (us, x) in [
            (87_551_170_910i64, "0"),
            (87_551_204_238, "0.033328"),
            (87_551_337_550, "0.16664"),
        ] {
            traj.push_str(&format!("g,{us},-1,{x},0,0,0,0,0,1,0.9\n"));
        }
        std::fs::write(dir.join("aria_trajectory.csv"), traj).unwrap();
        let frames: Vec<_> = times
            .iter()
            .map(|t| {
                let joints: Vec<[f64; 3]> = JOINT_LABELS
                    .iter()
                    .enumerate()
                    .map(|(j, l)| {
                        if *l == "RHand" {
                            [0.5, 1.0, 2.0]
                        } else {
                            [0.5 + 0.01 * j as f64, 1.0 + 0.002 * j as f64, 2.0]
                        }
                    })
                    .collect();
                serde_json::json!({"markers": vec![[0.0; 3]; 57], "joints": joints, "timestamp_ns": t})
            })
            .collect();
        let file = serde_json::json!({"dt_optitrack_minus_device_ns": {"1WM103600M1292": DT}, "frames": frames});
        std::fs::write(dir.join("Skeleton_T.json"), file.to_string()).unwrap();
        if let Some(m) = metadata {
            std::fs::write(dir.join("metadata.json"), m).unwrap();
        }
        dir.join("Skeleton_T.json")
    };
    let tmp = tempfile::tempdir().unwrap();
    let device_meta = r#"{"serial": "1WM103600M1292", "scene": "Apartment", "is_multi_person": false, "num_skeletons": 1, "gt_time_domain": "DEVICE_CAPTURE", "dataset_name": "ADT_2023", "dataset_version": "2.0"}"#;
    let cases = [
        (
            "device",
            write(&tmp.path().join("device"), &device_ns, Some(device_meta)),
            "as is",
        ),
        (
            "optitrack",
            write(&tmp.path().join("optitrack"), &optitrack_ns, None),
            "subtracting dt",
        ),
    ];
    for (name, path, how) in &cases {
        let tracks = read_adt_skeleton(path).unwrap();
        let right = tracks.iter().find(|t| t.side == Side::Right).unwrap();
        assert_eq!(
            right.frames.len(),
            3,
            "{name}: every frame lies in the trajectory"
        );
        assert!(
            right.metadata["skeleton_clock"].contains(how),
            "{name}: {:?}",
            right.metadata
        );
        assert_eq!(
            right.metadata["dt_optitrack_minus_device_ns"],
            "2138633358000000 (device 1WM103600M1292)"
        );
        for (k, f) in right.frames.iter().enumerate() {
            assert!(
                (f.time - device_ns[k] as f64 * 1e-9).abs() < 1e-9,
                "{name} frame {k}: {}",
                f.time
            );
            let w = f.points[0];
            assert!(
                (w - DVec3::new(want_x[k], 1.0, 2.0)).length() < 1e-9,
                "{name} frame {k}: {w}"
            );
        }
    }
    // Optitrack times under a DEVICE_CAPTURE metadata.json are taken at its word: all outside the
    // trajectory, left out and counted.
    let trusted = write(
        &tmp.path().join("trusted"),
        &optitrack_ns,
        Some(device_meta),
    );
    let tracks = read_adt_skeleton(&trusted).unwrap();
    assert!(tracks.iter().all(|t| t.frames.is_empty()));
    assert!(tracks[0].metadata["frames_outside_trajectory"].starts_with("3 "));
    // Another time domain is refused, naming metadata.json and the value.
    let other = write(
        &tmp.path().join("other"),
        &device_ns,
        Some(r#"{"gt_time_domain": "TIME_CODE"}"#),
    );
    let err = read_adt_skeleton(&other).unwrap_err().to_string();
    assert!(
        err.contains("metadata.json") && err.contains("TIME_CODE"),
        "{err}"
    );
}

/// HOI4D's 15 Hz clouds resampled to 30 fps: the summary says half the anchors hold a cloud twice in their
/// T_o = 2 history, and --fps 15 makes the note go away.
#[test]
fn hoi4d_at_30_fps_reports_repeated_cloud_history() {
    let out = tempfile::tempdir().unwrap();
    let hoi4d = samples_dir().join("hoi4d");
    let run = |fps: &str| {
        let o = common::satdata(&[
            "ingest",
            "human",
            hoi4d.to_str().unwrap(),
            "--out",
            out.path().join(fps).to_str().unwrap(),
            "--fps",
            fps,
        ]);
        common::ok(&o);
        String::from_utf8_lossy(&o.stderr).to_string()
    };
    let at_30 = run("30");
    assert!(
        at_30.contains(
            "hoi4d clouds are 15 Hz: at 30 fps, 50% of anchors hold the same cloud twice"
        ),
        "{at_30}"
    );
    assert!(!run("15").contains("same cloud twice"));
}

fn satdata_json(args: &[&str]) -> serde_json::Value {
    let text = common::ok(&common::satdata(args));
    serde_json::from_str(&text).unwrap()
}

fn ingest_sample(rel: &str, extra: &[&str]) -> (tempfile::TempDir, serde_json::Value) {
    let out = tempfile::tempdir().unwrap();
    let ds = out.path().join("ds");
    let input = samples_dir().join(rel);
    let mut args = vec![
        "--json",
        "ingest",
        "human",
        input.to_str().unwrap(),
        "--out",
        ds.to_str().unwrap(),
        "-N",
        "128",
    ];
    args.extend_from_slice(extra);
    let s = satdata_json(&args);
    common::assert_valid(&ds);
    (out, s)
}

fn manifest(out: &tempfile::TempDir) -> serde_json::Value {
    let text = std::fs::read_to_string(out.path().join("ds/manifest.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

#[test]
fn hoi4d_sample_gives_world_frame_poses_clouds_and_the_task_instruction() {
    let (out, s) = ingest_sample("hoi4d", &[]);
    assert_eq!(s["episodes"], 1);
    assert_eq!(
        s["gaps"], 1,
        "frames 12-17 have no hand pose: the episode splits"
    );
    // 15 fps frames 0-11 and 18-29 (0.73 s each) resampled to 30 fps: 23 + 23 frames.
    assert_eq!(s["frames"], 46);
    assert_eq!(s["frames_without_cloud"], 0);
    let ds = Dataset::open(&out.path().join("ds")).unwrap();
    let reader = &ds.readers().unwrap()[0];
    let batch = reader.read_row_group(0, None).unwrap();
    let v = SampleView::new(&batch, reader.path());
    assert_eq!(
        v.strings("instruction").unwrap()[0].as_deref(),
        Some("pour all the water from the bottle into a mug")
    );
    assert_eq!(v.actions().unwrap().len_of(0), 54);
    let counts = v.point_counts().unwrap();
    assert_eq!(counts.row(0).unwrap(), &[128, 128]);

    // The wrist is MANO trans moved by the frame's camera pose (3Dseg/output.log, camera -> world).
    let src = HumanSource::new(vec![samples_dir().join("hoi4d")], HumanOptions::default()).unwrap();
    let keys = src.list().unwrap();
    assert_eq!(keys.len(), 1);
    assert_eq!(keys[0].id, format!("{}/right", samples::HOI4D_SEQUENCE));
    let e = src.load(&keys[0]).unwrap().remove(0);
    assert_eq!(e.frames(), 24);
    assert_eq!(e.clouds.len(), 24);
    let truth = samples::motion(
        30,
        15.0,
        DVec3::new(0.0, 0.05, 0.45),
        DMat3::from_rotation_x(-1.2),
        0.3,
        true,
    );
    let k = 20; // source frame 20 is episode frame 14 (12-17 are missing)
    assert!((e.timestamps[14] - 20.0 / 15.0).abs() < 1e-12);
    let world = samples::hoi4d_camera_pose(k).transform_point3(truth[k].wrist);
    let row = e.positions.frame(14);
    assert!((DVec3::new(row[0], row[1], row[2]) - world).length() < 1e-6);
    assert_eq!(e.metadata["hoi4d_category"], "bottle");
    // MANO twist is recovered (the HOI4D sample has twist).
    assert!((row[9 + 2] - truth[k].angles[0][2]).abs() < 1e-5);
    // Clouds are in the same world frame: the table lies 0.55-1.2 m in front of the first camera.
    assert!(
        e.clouds[0]
            .cloud
            .xyz
            .iter()
            .all(|p| p[2] > 0.5 && p[2] < 1.3)
    );

    // --instruction overrides the task definitions; --no-clouds skips depth.
    let (o, _) = ingest_sample("hoi4d", &["--instruction", "pour", "--no-clouds"]);
    let ds = Dataset::open(&o.path().join("ds")).unwrap();
    let reader = &ds.readers().unwrap()[0];
    let batch = reader.read_row_group(0, None).unwrap();
    let v = SampleView::new(&batch, reader.path());
    assert_eq!(
        v.strings("instruction").unwrap()[0].as_deref(),
        Some("pour")
    );
    assert_eq!(v.point_counts().unwrap().row(0), None);
}

fn copy_tree(from: &Path, to: &Path) {
    for entry in std::fs::read_dir(from).unwrap() {
        let p = entry.unwrap().path();
        let target = to.join(p.file_name().unwrap());
        if p.is_dir() {
            std::fs::create_dir_all(&target).unwrap();
            copy_tree(&p, &target);
        } else {
            std::fs::copy(&p, &target).unwrap();
        }
    }
}

#[test]
fn hoi4d_missing_depth_frame_and_bad_pickle_name_file_and_frame_and_others_go_on() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("hoi4d");
    std::fs::create_dir_all(&root).unwrap();
    copy_tree(&samples_dir().join("hoi4d"), &root);
    // A second sequence (task T1) whose depth frame 3 is missing, a third whose pickle 5 has a NaN.
    for (task, _) in [("T1", ()), ("T3", ())] {
        let seq = samples::HOI4D_SEQUENCE.replace("T2", task);
        for sub in [
            "handpose/refinehandpose_right",
            "HOI4D_release",
            "HOI4D_annotations",
        ] {
            let to = root.join(sub).join(&seq);
            std::fs::create_dir_all(&to).unwrap();
            copy_tree(&root.join(sub).join(samples::HOI4D_SEQUENCE), &to);
        }
    }
    let t1 = samples::HOI4D_SEQUENCE.replace("T2", "T1");
    std::fs::remove_file(
        root.join("HOI4D_release")
            .join(&t1)
            .join("align_depth/00003.png"),
    )
    .unwrap();
    let t3 = samples::HOI4D_SEQUENCE.replace("T2", "T3");
    let mut pose = vec![0.0f32; 48];
    pose[7] = f32::NAN;
    let bad = PyValue::Dict(vec![
        ("poseCoeff".into(), PyValue::F32(vec![48], pose)),
        ("beta".into(), PyValue::F32(vec![10], vec![0.0; 10])),
        ("trans".into(), PyValue::F32(vec![3], vec![0.0; 3])),
    ]);
    std::fs::write(
        root.join("handpose/refinehandpose_right")
            .join(&t3)
            .join("5.pickle"),
        pickle::write(&bad),
    )
    .unwrap();
    let s = ingest(&[root], HumanOptions::default(), &dir.path().join("out"));
    assert_eq!(s.episodes, 1);
    assert_eq!(s.skipped.len(), 2);
    let reasons: Vec<&str> = s.skipped.iter().map(|k| k.reason.as_str()).collect();
    assert!(
        reasons
            .iter()
            .any(|r| r.contains("00003.png") && r.contains("frame 3: missing depth frame")),
        "{reasons:?}"
    );
    assert!(
        reasons
            .iter()
            .any(|r| r.contains("5.pickle") && r.contains("frame 5: `poseCoeff`[7] is NaN")),
        "{reasons:?}"
    );
}

#[test]
fn arctic_sample_recovers_angles_and_mano_model_adds_the_mean() {
    // Without the MANO model (ARCTIC's poses are relative to its mean pose) the input is refused...
    let path = samples_dir().join("arctic/s01/box_grab_01.mano.npy");
    let src = HumanSource::new(vec![path.clone()], HumanOptions::default()).unwrap();
    let e = src.load(&src.list().unwrap()[0]).unwrap_err().to_string();
    assert!(
        e.contains("box_grab_01.mano.npy")
            && e.contains("relative to MANO's mean pose")
            && e.contains("`HumanOptions.mano_models`")
            && e.contains("`HumanOptions.arctic_without_mean`"),
        "{e}"
    );
    // ... unless the user asks for the poses as they are.
    let (_out, s) = ingest_sample("arctic", &["--arctic-without-mean"]);
    assert_eq!(s["episodes"], 2);
    let opts = HumanOptions {
        arctic_without_mean: true,
        ..HumanOptions::default()
    };
    let src = HumanSource::new(vec![path.clone()], opts).unwrap();
    let eps = src.load(&src.list().unwrap()[0]).unwrap();
    assert_eq!(
        eps.iter().map(|e| e.id.as_str()).collect::<Vec<_>>(),
        ["box_grab_01/right", "box_grab_01/left"]
    );
    assert!(eps[0].metadata["mano_pose"].contains("hands_mean not added"));
    let dir = tempfile::tempdir().unwrap();
    let truth = samples::write_arctic(&dir.path().join("a.mano.npy"), 45).unwrap();
    for (e, t) in eps.iter().zip(&truth) {
        for f in [0, 17, 44] {
            for j in 0..JOINTS {
                for c in 0..3 {
                    let got = e.positions.frame(f)[9 + 3 * j + c];
                    assert!(
                        (got - t[f].angles[j][c]).abs() < 1e-5,
                        "{} frame {f} joint {j}.{c}",
                        e.id
                    );
                }
            }
        }
    }
    // A MANO model adds ARCTIC's hands_mean to every pose.
    let model = dir.path().join("MANO_RIGHT.pkl");
    write_model(&model, &identity_components(), 0.1);
    let opts = HumanOptions {
        mano_models: vec![model],
        hands: vec![Side::Right],
        ..HumanOptions::default()
    };
    let src = HumanSource::new(vec![path], opts).unwrap();
    let with_mean = src.load(&src.list().unwrap()[0]).unwrap();
    assert_eq!(with_mean.len(), 1);
    assert!(with_mean[0].metadata["mano_pose"].contains("MANO_RIGHT.pkl"));
    assert_ne!(
        with_mean[0].positions.frame(3)[9],
        eps[0].positions.frame(3)[9]
    );
}

fn identity_components() -> Vec<f32> {
    // An orthonormal basis: a signed permutation.
    let mut c = vec![0.0f32; 45 * 45];
    for i in 0..45 {
        c[i * 45 + (i * 7) % 45] = if i % 2 == 0 { 1.0 } else { -1.0 };
    }
    c
}

/// A stand-in for the user's MANO model: only the two arrays PCA poses need.
fn write_model(path: &Path, components: &[f32], mean: f32) {
    let v = PyValue::Dict(vec![
        (
            "hands_components".into(),
            PyValue::F32(vec![45, 45], components.to_vec()),
        ),
        ("hands_mean".into(), PyValue::F32(vec![45], vec![mean; 45])),
    ]);
    std::fs::write(path, pickle::write(&v)).unwrap();
}

/// PCA coefficients of `pose` for the signed-permutation basis: coeffs = (pose - mean) @ components^T.
fn pca_coeffs(pose: &[f64; 45], components: &[f32], mean: f64) -> Vec<f32> {
    (0..45)
        .map(|i| {
            (0..45)
                .map(|k| (pose[k] - mean) * f64::from(components[i * 45 + k]))
                .sum::<f64>() as f32
        })
        .collect()
}

#[test]
fn mano_npz_sample_and_pca_poses_need_the_users_model() {
    let (_out, s) = ingest_sample("mano_npz", &[]);
    assert_eq!(s["episodes"], 2);
    assert_eq!(s["gaps"], 1, "the left hand is invalid in frames 20-35");

    let dir = tempfile::tempdir().unwrap();
    let comps = identity_components();
    let n = 20;
    let times: Vec<f64> = (0..n).map(|k| k as f64 / 30.0).collect();
    let m = samples::motion(
        n,
        30.0,
        DVec3::new(0.0, 0.0, 0.5),
        DMat3::IDENTITY,
        0.0,
        true,
    );
    let (mut g, mut pca, mut t) = (Vec::new(), Vec::new(), Vec::new());
    for p in &m {
        let (gv, pv, tv) = samples::mano_parameters(p, Side::Right);
        g.extend(gv.map(|x| x as f32));
        pca.extend(pca_coeffs(&pv, &comps, 0.05));
        t.extend(tv.map(|x| x as f32));
    }
    let npz = dir.path().join("pca.npz");
    write_npz(
        &npz,
        &[
            NpzArray::F64("timestamps", vec![n], times),
            NpzArray::F32("right_global_orient", vec![n, 3], g),
            NpzArray::F32("right_pose_pca", vec![n, 45], pca),
            NpzArray::F32("right_trans", vec![n, 3], t),
        ],
    )
    .unwrap();
    // Without the model: refused with a clear message, nothing written.
    let out = common::satdata(&[
        "ingest",
        "human",
        npz.to_str().unwrap(),
        "--out",
        dir.path().join("o1").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("MANO PCA coefficients") && err.contains("--mano-model"),
        "{err}"
    );
    // Beside an input that ingests, the PCA file is a skipped episode: `--json` words its reason with the
    // CLI's flag, as the human output does, not with the library's option name.
    let both = satdata_json(&[
        "--json",
        "ingest",
        "human",
        npz.to_str().unwrap(),
        samples_dir().join("mano_npz").to_str().unwrap(),
        "--out",
        dir.path().join("o2").to_str().unwrap(),
        "-N",
        "128",
    ]);
    let skipped = both["skipped"].as_array().unwrap();
    assert_eq!(skipped.len(), 1, "{both}");
    let reason = skipped[0]["reason"].as_str().unwrap();
    assert!(
        reason.contains("MANO PCA coefficients")
            && reason.contains("pass your own model file as --mano-model")
            && !reason.contains("HumanOptions"),
        "{reason}"
    );
    // With it: the angles come back.
    let model = dir.path().join("MANO_RIGHT.pkl");
    write_model(&model, &comps, 0.05);
    let opts = HumanOptions {
        mano_models: vec![model],
        ..HumanOptions::default()
    };
    let src = HumanSource::new(vec![npz.clone()], opts).unwrap();
    let e = src.load(&src.list().unwrap()[0]).unwrap().remove(0);
    for f in [0, 9, 19] {
        for j in 0..JOINTS {
            for c in 0..3 {
                assert!((e.positions.frame(f)[9 + 3 * j + c] - m[f].angles[j][c]).abs() < 1e-5);
            }
        }
    }
    // Unknown arrays, wrong shapes and NaN name the file, array and frame.
    let cases: Vec<(Vec<NpzArray>, &str)> = vec![
        (
            vec![
                NpzArray::F64("timestamps", vec![2], vec![0.0, 0.1]),
                NpzArray::F32("right_poses", vec![2, 45], vec![0.0; 90]),
            ],
            "unknown array `right_poses`",
        ),
        (
            vec![
                NpzArray::F64("timestamps", vec![2], vec![0.0, 0.1]),
                NpzArray::F32("right_global_orient", vec![2, 3], vec![0.0; 6]),
                NpzArray::F32("right_pose", vec![2, 44], vec![0.0; 88]),
                NpzArray::F32("right_trans", vec![2, 3], vec![0.0; 6]),
            ],
            "`right_pose` has shape [2, 44], expected [2, 45]",
        ),
        (
            vec![
                NpzArray::F64("timestamps", vec![2], vec![0.0, 0.1]),
                NpzArray::F32("right_global_orient", vec![2, 3], vec![0.0; 6]),
                NpzArray::F32("right_pose", vec![2, 45], vec![0.0; 90]),
                NpzArray::F32(
                    "right_trans",
                    vec![2, 3],
                    vec![0.0, 0.0, 0.0, 0.0, f32::NAN, 0.0],
                ),
            ],
            "frame 1: `right_trans`[1] is NaN",
        ),
    ];
    for (k, (arrays, want)) in cases.into_iter().enumerate() {
        let p = dir.path().join(format!("bad{k}.npz"));
        write_npz(&p, &arrays).unwrap();
        let src = HumanSource::new(vec![p.clone()], HumanOptions::default()).unwrap();
        let e = src.load(&src.list().unwrap()[0]).unwrap_err().to_string();
        assert!(
            e.contains(&format!("bad{k}.npz")) && e.contains(want),
            "{e}"
        );
    }
}

#[test]
fn dexycb_labels_need_the_model_and_zero_poses_are_no_hand() {
    let dir = tempfile::tempdir().unwrap();
    let cam = dir
        .path()
        .join("20200709-subject-01/20200709_141754/836212060125");
    std::fs::create_dir_all(&cam).unwrap();
    let comps = identity_components();
    let m = samples::motion(
        40,
        30.0,
        DVec3::new(0.0, 0.0, 0.6),
        DMat3::IDENTITY,
        0.5,
        true,
    );
    for (k, p) in m.iter().enumerate() {
        let (g, pv, t) = samples::mano_parameters(p, Side::Right);
        let mut pose_m: Vec<f32> = g.map(|x| x as f32).to_vec();
        pose_m.extend(pca_coeffs(&pv, &comps, 0.0));
        pose_m.extend(t.map(|x| x as f32));
        if (10..25).contains(&k) {
            pose_m = vec![0.0; 51]; // no hand
        }
        write_npz(
            &cam.join(format!("labels_{k:06}.npz")),
            &[
                NpzArray::U8("seg", vec![4, 4], vec![0; 16]),
                NpzArray::F32("pose_m", vec![1, 51], pose_m),
                NpzArray::F32("joint_3d", vec![1, 21, 3], vec![0.0; 63]),
            ],
        )
        .unwrap();
    }
    let out = dir.path().join("out");
    let no_model = ingest(&[dir.path().to_path_buf()], HumanOptions::default(), &out);
    assert_eq!(no_model.episodes, 0);
    assert!(
        no_model.skipped[0].reason.contains("MANO PCA coefficients"),
        "{:?}",
        no_model.skipped
    );
    let model = dir.path().join("MANO_RIGHT.pkl");
    write_model(&model, &comps, 0.0);
    let opts = HumanOptions {
        mano_models: vec![model],
        ..HumanOptions::default()
    };
    let s = ingest(
        std::slice::from_ref(&cam),
        opts.clone(),
        &dir.path().join("out2"),
    );
    assert_eq!((s.episodes, s.gaps), (1, 1));
    let src = HumanSource::new(vec![cam], opts).unwrap();
    let e = src.load(&src.list().unwrap()[0]).unwrap().remove(0);
    assert_eq!(e.frames(), 25);
    assert!((e.positions.frame(10)[9] - m[25].angles[0][0]).abs() < 1e-5);
}

#[test]
fn aria_sample_splits_at_invalid_hands() {
    let (_out, s) = ingest_sample("aria", &[]);
    assert_eq!(s["episodes"], 2);
    assert_eq!(
        s["gaps"], 1,
        "the left hand has confidence -1 in rows 20-30"
    );
    let m = manifest(&_out);
    assert_eq!(m["totals"]["segments"], 3);
    let src = HumanSource::new(vec![samples_dir().join("aria")], HumanOptions::default()).unwrap();
    let eps = src.load(&src.list().unwrap()[0]).unwrap();
    // Wrist, MCP / CMC bend and splay, PIP / DIP bend: what keypoints determine.
    assert_eq!(eps[0].joint_names.len(), 29);
    assert!(eps[0].metadata["distal_splay"].contains("bend only"));
    // --keypoint-distal-splay adds the PIP / DIP splay estimate: 9 wrist + 15 x (bend, splay).
    let opts = HumanOptions {
        distal_splay: true,
        ..HumanOptions::default()
    };
    let src = HumanSource::new(vec![samples_dir().join("aria")], opts).unwrap();
    let all = src.load(&src.list().unwrap()[0]).unwrap();
    assert_eq!(all[0].joint_names.len(), 39);
    assert!(all[0].joint_names.contains(&"index2.splay".to_string()));
    assert!(all[0].metadata["distal_splay"].contains("parent's twist"));
    assert_eq!(eps[1].frames(), 45 - 11);
    // A higher threshold drops the right hand's early rows (confidence 0.9 + 0.001 k).
    let opts = HumanOptions {
        min_confidence: 0.92,
        ..HumanOptions::default()
    };
    let src = HumanSource::new(vec![samples_dir().join("aria")], opts).unwrap();
    let eps = src.load(&src.list().unwrap()[0]).unwrap();
    assert_eq!(eps[0].frames(), 45 - 20);
}

#[test]
fn aria_bad_rows_and_columns_name_the_file_and_frame() {
    let dir = tempfile::tempdir().unwrap();
    let text =
        std::fs::read_to_string(samples_dir().join("aria/hand_tracking_results.csv")).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut cells: Vec<String> = lines[4].split(',').map(String::from).collect();
    cells[5] = "nan".into(); // left landmark 1, row 3
    lines[4] = cells.join(",");
    let p = dir.path().join("nan.csv");
    std::fs::write(&p, lines.join("\n")).unwrap();
    let src = HumanSource::new(vec![p], HumanOptions::default()).unwrap();
    let e = src.load(&src.list().unwrap()[0]).unwrap_err().to_string();
    assert!(
        e.contains("nan.csv") && e.contains("frame 3: left landmark 1 is not finite"),
        "{e}"
    );
    let p = dir.path().join("extra.csv");
    std::fs::write(
        &p,
        text.replacen("tracking_timestamp_us", "tracking_timestamp_us,extra", 1),
    )
    .unwrap();
    let src = HumanSource::new(vec![p], HumanOptions::default()).unwrap();
    let e = src.load(&src.list().unwrap()[0]).unwrap_err().to_string();
    assert!(e.contains("unknown column `extra`"), "{e}");
}

fn quat_col(h: &csv::StringRecord, row: &csv::StringRecord, side: &str) -> DQuat {
    let g = |n: String| -> f64 { row[h.iter().position(|x| x == n).unwrap()].parse().unwrap() };
    DQuat::from_xyzw(
        g(format!("qx_{side}_device_wrist")),
        g(format!("qy_{side}_device_wrist")),
        g(format!("qz_{side}_device_wrist")),
        g(format!("qw_{side}_device_wrist")),
    )
}

/// The real MPS files: confidence -1 hands are left out, the wrist is landmark 5, the wrist frame built
/// from the landmarks keeps one fixed rotation to MPS's own wrist pose in every frame (so the landmark
/// order is read right), and the angles lie within the codebook limits.
#[test]
fn real_aria_mps_files_v1_and_v2() {
    let Some(shared) = common::shared("real Aria MPS files") else {
        return;
    };
    let dir = shared.join("conformance/aria_mps");
    let cb = Codebook::builtin().unwrap();
    for name in [
        "hand_tracking_results_v1.csv",
        "hand_tracking_results_v2.csv",
    ] {
        let path = dir.join(name);
        let src = HumanSource::new(vec![path.clone()], HumanOptions::default()).unwrap();
        let keys = src.list().unwrap();
        assert_eq!(keys.len(), 1);
        let eps = src.load(&keys[0]).unwrap();
        let frames: Vec<usize> = eps.iter().map(|e| e.frames()).collect();
        assert_eq!(
            frames,
            [3, 3],
            "{name}: right rows 1, 2, 4 and left rows 0-2 are valid"
        );
        let mut rdr = csv::Reader::from_path(&path).unwrap();
        let h = rdr.headers().unwrap().clone();
        let rows: Vec<csv::StringRecord> = rdr.records().map(|r| r.unwrap()).collect();
        for (e, valid_rows) in eps.iter().zip([[1usize, 2, 4], [0, 1, 2]]) {
            let side = if e.embodiment == "mano_right" {
                "right"
            } else {
                "left"
            };
            let emb = cb.embodiment(&e.embodiment).unwrap();
            let mut first: Option<DMat3> = None;
            for (f, &r) in valid_rows.iter().enumerate() {
                let row = e.positions.frame(f);
                let t: f64 = rows[r][0].parse().unwrap();
                assert!((e.timestamps[f] - t * 1e-6).abs() < 1e-9);
                let lm5 = |a: &str| -> f64 {
                    rows[r][h
                        .iter()
                        .position(|x| x == format!("t{a}_{side}_landmark_5_device"))
                        .unwrap()]
                    .parse()
                    .unwrap()
                };
                assert!((row[0] - lm5("x")).abs() < 1e-9 && (row[2] - lm5("z")).abs() < 1e-9);
                let x = DVec3::new(row[3], row[4], row[5]);
                let y = DVec3::new(row[6], row[7], row[8]);
                let ours = DMat3::from_cols(x, y, x.cross(y));
                let rel = DMat3::from_quat(quat_col(&h, &rows[r], side)).transpose() * ours;
                match first {
                    None => first = Some(rel),
                    Some(r0) => {
                        let angle = DQuat::from_mat3(&(r0.transpose() * rel))
                            .angle_between(DQuat::IDENTITY);
                        assert!(
                            angle < 3f64.to_radians(),
                            "{name} {side} row {r}: {:.2} deg",
                            angle.to_degrees()
                        );
                    }
                }
                for (k, name) in e.joint_names.iter().enumerate().skip(9) {
                    let j = &emb.joints[emb.joint_index(name).unwrap()];
                    assert!(row[k] >= j.lower && row[k] <= j.upper, "{name}: {}", row[k]);
                }
            }
        }
    }
    // The wrist-and-palm file has no finger landmarks: a clear refusal.
    let src = HumanSource::new(
        vec![dir.join("wrist_and_palm_poses.csv")],
        HumanOptions::default(),
    )
    .unwrap();
    let e = src.load(&src.list().unwrap()[0]).unwrap_err().to_string();
    assert!(e.contains("use hand_tracking_results.csv"), "{e}");
    // The whole MPS folder: summary.json and wrist_and_palm_poses*.csv are not inputs.
    let src = HumanSource::new(vec![dir], HumanOptions::default()).unwrap();
    let ids: Vec<String> = src.list().unwrap().into_iter().map(|k| k.id).collect();
    assert_eq!(
        ids,
        ["hand_tracking_results_v1", "hand_tracking_results_v2"]
    );
}

#[test]
fn egoexo4d_sample_and_unknown_keypoints() {
    let (_out, s) = ingest_sample("egoexo4d", &[]);
    assert_eq!(s["episodes"], 2);
    let src = HumanSource::new(
        vec![samples_dir().join("egoexo4d")],
        HumanOptions::default(),
    )
    .unwrap();
    let eps = src.load(&src.list().unwrap()[0]).unwrap();
    assert_eq!(
        eps[1].frames(),
        30 - 7,
        "the left hand is not annotated in frames 10-16"
    );
    assert!((eps[1].timestamps[10] - 17.0 / 30.0).abs() < 1e-12);
    let truth = samples::motion(
        30,
        30.0,
        DVec3::new(1.2, 0.4, 0.9),
        DMat3::from_rotation_z(2.0),
        0.4,
        false,
    );
    assert!((eps[0].positions.frame(5)[9] - truth[5].angles[0][0]).abs() < 1e-4);

    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("take.json");
    let text = std::fs::read_to_string(samples_dir().join("egoexo4d/take_0001.json")).unwrap();
    std::fs::write(
        &p,
        text.replacen("\"right_index_2\"", "\"right_index_5\"", 1),
    )
    .unwrap();
    let src = HumanSource::new(vec![p], HumanOptions::default()).unwrap();
    let e = src.load(&src.list().unwrap()[0]).unwrap_err().to_string();
    assert!(
        e.contains("take.json") && e.contains("frame 0: unknown keypoint `right_index_5`"),
        "{e}"
    );
}

#[test]
fn keypoint_npy_sample_nan_frames_and_bad_shapes() {
    let (_out, s) = ingest_sample("keypoints", &[]);
    assert_eq!(s["episodes"], 1);
    assert_eq!(
        s["gaps"], 0,
        "three NaN frames (0.13 s) are a short gap, interpolated"
    );
    let src = HumanSource::new(
        vec![samples_dir().join("keypoints")],
        HumanOptions::default(),
    )
    .unwrap();
    let e = src.load(&src.list().unwrap()[0]).unwrap().remove(0);
    assert_eq!(e.frames(), 37);
    assert_eq!(e.embodiment, "mano_right");
    assert!(
        (e.timestamps[0] - 10.0).abs() < 1e-12,
        "times from right_pinch.timestamps.npy"
    );

    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("left_hand.npy");
    let mut v = vec![0.0f32; 2 * 63];
    v[63 + 10] = f32::NAN;
    satdata::sources::npy::write_npy(&p, &[2, 21, 3], &v).unwrap();
    let src = HumanSource::new(vec![p.clone()], HumanOptions::default()).unwrap();
    let e = src.load(&src.list().unwrap()[0]).unwrap_err().to_string();
    assert!(e.contains("frame 1: keypoint 3 coordinate 1 is NaN"), "{e}");
    satdata::sources::npy::write_npy(&p, &[2, 20, 3], &vec![0.0f32; 120]).unwrap();
    let e = src.load(&src.list().unwrap()[0]).unwrap_err().to_string();
    assert!(e.contains("shape [2, 20, 3], expected (T, 21, 3)"), "{e}");
    // All-zero keypoints: no palm, named.
    satdata::sources::npy::write_npy(&p, &[2, 21, 3], &vec![0.0f32; 126]).unwrap();
    let e = src.load(&src.list().unwrap()[0]).unwrap_err().to_string();
    assert!(
        e.contains("frame 0: left hand: keypoints 1 and 2 coincide")
            || e.contains("do not span a palm"),
        "{e}"
    );
}

#[test]
fn dexcap_sample_has_both_hands_and_clouds() {
    let (_out, s) = ingest_sample("dexcap", &[]);
    assert_eq!(s["episodes"], 2);
    assert_eq!(s["frames_without_cloud"], 0);
    let src =
        HumanSource::new(vec![samples_dir().join("dexcap")], HumanOptions::default()).unwrap();
    let keys = src.list().unwrap();
    assert_eq!(keys[0].id, "recording");
    let eps = src.load(&keys[0]).unwrap();
    assert_eq!(eps[0].clouds.len(), 6);
    // The depth band, 160 x 60 px, at the automatic stride 7 of 1280x720 images: 23 x 8 pixels.
    assert_eq!(eps[0].clouds[0].cloud.len(), 23 * 8);
}

/// The real DexCap frame: 1280x720 depth at DexCap's intrinsics, both hands' 21 joints.
#[test]
fn real_dexcap_frame() {
    let Some(shared) = common::shared("the real DexCap frame") else {
        return;
    };
    let dir = shared.join("conformance/dexcap_raw_frame");
    let opts = HumanOptions {
        depth: satdata::sources::human::depth::DepthOptions {
            stride: 1,
            ..HumanOptions::default().depth
        },
        ..HumanOptions::default()
    };
    let src = HumanSource::new(vec![dir.clone()], opts).unwrap();
    let eps = src.load(&src.list().unwrap()[0]).unwrap();
    assert_eq!(eps.len(), 2);
    let img = satdata::sources::human::depth::read_depth_png(&dir.join("frame_0/depth_image.png"))
        .unwrap();
    assert_eq!((img.width, img.height), (1280, 720));
    let in_range = img
        .depth
        .iter()
        .filter(|&&d| d != 0 && (0.1..=2.0).contains(&(f64::from(d) * 0.001)))
        .count();
    let cloud = &eps[0].clouds[0].cloud;
    assert_eq!(
        cloud.len(),
        in_range,
        "every pixel within 0.1-2 m becomes a point"
    );
    assert!(cloud.len() > 100_000);
    let cb = Codebook::builtin().unwrap();
    for e in &eps {
        let emb = cb.embodiment(&e.embodiment).unwrap();
        let row = e.positions.frame(0);
        // Wrist = the registered hand joint 0; angles within the codebook limits.
        let wrist = dexcap_keypoints(&dir, &e.embodiment)[0];
        assert!((DVec3::new(row[0], row[1], row[2]) - wrist).length() < 1e-12);
        for (k, name) in e.joint_names.iter().enumerate().skip(9) {
            let j = &emb.joints[emb.joint_index(name).unwrap()];
            assert!(
                row[k] >= j.lower && row[k] <= j.upper,
                "{}: {name} = {}",
                e.id,
                row[k]
            );
        }
    }
    // Registration (DexCap's visualizer steps): the registered hand keypoints against the cloud of the
    // same frame. Distances from each keypoint to its nearest cloud point, and where it projects into
    // the colour image (fx 898.2, fy 897.9, cx 657.5, cy 364.3; camera = pose.txt @ between_cam).
    let pose =
        satdata::sources::human::depth::read_pose_txt(&dir.join("frame_0/pose.txt")).unwrap();
    let camera = satdata::sources::human::dexcap::camera_to_world(&pose).inverse();
    let points: Vec<DVec3> = cloud
        .xyz
        .iter()
        .map(|p| DVec3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
        .collect();
    for e in &eps {
        let mut d = Vec::new();
        let kp = dexcap_keypoints(&dir, &e.embodiment);
        for p in &kp {
            let nearest = points
                .iter()
                .map(|q| (*q - *p).length())
                .fold(f64::INFINITY, f64::min);
            d.push(nearest);
        }
        let pix: Vec<(i64, i64)> = kp
            .iter()
            .map(|p| {
                let c = camera.transform_point3(*p);
                (
                    (898.2 * c.x / c.z + 657.5) as i64,
                    (897.9 * c.y / c.z + 364.3) as i64,
                )
            })
            .collect();
        let mut sorted = d.clone();
        sorted.sort_by(f64::total_cmp);
        // This frame is DexCap's table scan: its colour image shows only the table, no hand. The
        // registered hands are worn below the chest camera (a wrist within 0.35 m of it) and out of its
        // view: no keypoint projects into the 1280 x 720 image, and none lies on the cloud.
        let origin = camera.inverse().w_axis.truncate();
        let to_camera = (kp[0] - origin).length();
        assert!(
            to_camera < 0.35,
            "{}: wrist {to_camera} m from the camera",
            e.embodiment
        );
        assert!(
            pix.iter()
                .zip(&kp)
                .all(|(&(u, v), p)| camera.transform_point3(*p).z <= 0.0
                    || !(0..1280).contains(&u)
                    || !(0..720).contains(&v)),
            "{}: {pix:?}",
            e.embodiment
        );
        assert!(sorted[0] > 0.1, "{}: {sorted:?}", e.embodiment);
        eprintln!(
            "{}: wrist {to_camera:.3} m from the chest camera;",
            e.embodiment
        );
        eprintln!(
            "{}: keypoint to nearest cloud point median {:.3} m, max {:.3} m; wrist {:.3} m; wrist pixel {:?}, tips {:?}",
            e.embodiment,
            sorted[10],
            sorted[20],
            d[0],
            pix[0],
            [pix[4], pix[8], pix[12], pix[16], pix[20]]
        );
    }
    // The same chain computed independently with NumPy from the raw files and DexCap's documented steps
    // and constants (visualizer.py _load_frame_data, default_offset/), against the library's registered
    // keypoints and its nearest-cloud distances; then where the hands are relative to the chest camera.
    if let Some(py) = common::python_with(&["numpy"], "the DexCap registration chain in NumPy") {
        let tmp = tempfile::tempdir().unwrap();
        let cloud_npy = tmp.path().join("cloud.npy");
        let flat: Vec<f32> = cloud.xyz.iter().flatten().copied().collect();
        satdata::sources::npy::write_npy(&cloud_npy, &[cloud.xyz.len(), 3], &flat).unwrap();
        let out_json = tmp.path().join("chain.json");
        let script = r#"
import json, sys, numpy as np
d, cloud_path, out = sys.argv[1:4]
def quat_xyzw(q):
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([[1 - 2*(y*y + z*z), 2*(x*y - z*w), 2*(x*z + y*w)],
                     [2*(x*y + z*w), 1 - 2*(x*x + z*z), 2*(y*z - x*w)],
                     [2*(x*z - y*w), 2*(y*z + x*w), 1 - 2*(x*x + y*y)]])
def rx(a): c, s = np.cos(a), np.sin(a); return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
def ry(a): c, s = np.cos(a), np.sin(a); return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
def rz(a): c, s = np.cos(a), np.sin(a); return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
def euler_sxyz(a): return rz(a[2]) @ ry(a[1]) @ rx(a[0])
def translation(t): m = np.eye(4); m[:3, 3] = t; return m
hands = {"mano_right": ("right", [0.0345, 0.0595, 0.136],
                        [-0.7501801414708968, 0.2065220041640630, -0.1457915501046205], "pose_3.txt", [0, -0.064, 0]),
         "mano_left": ("left", [0.04125, 0.05775, 0.13725],
                       [-0.6601539661170300, -0.2473488934804229, -0.06418604375489342], "pose_2.txt", [0, -0.032, 0])}
between_cam = np.diag([1.0, -1.0, -1.0, 1.0]); between_cam[:3, 3] = [0, 0.076, 0]
cam = np.loadtxt(f"{d}/pose.txt").reshape(4, 4) @ between_cam
cloud = np.load(cloud_path).astype(np.float64)
res = {}
for emb, (side, off, ori, pose, t) in hands.items():
    xyz = np.loadtxt(f"{d}/{side}_hand_joint.txt").reshape(21, 3)
    q = np.loadtxt(f"{d}/{side}_hand_joint_ori.txt").reshape(21, 4)[0]
    p = (xyz - xyz[0]) @ quat_xyzw(q)          # each row by R^T
    p[:, 2] *= -1
    for r in (ry(-np.pi / 2), rx(np.pi / 2), rz(-np.pi / 2), euler_sxyz(ori)):
        p = p @ r.T
    p = p + off
    T = np.loadtxt(f"{d}/{pose}").reshape(4, 4) @ translation(t)
    w = p @ T[:3, :3].T + T[:3, 3]
    c = (w - cam[:3, 3]) @ cam[:3, :3]         # camera frame (x right, y down, z forward)
    u = 898.2 * c[:, 0] / c[:, 2] + 657.5
    v = 897.9 * c[:, 1] / c[:, 2] + 364.3
    near = [float(np.sqrt(((cloud - k) ** 2).sum(1)).min()) for k in w]
    res[emb] = {"world": w.tolist(), "camera": c.tolist(), "u": u.tolist(), "v": v.tolist(), "near": near}
json.dump(res, open(out, "w"))
"#;
        common::python_run(
            &py,
            script,
            &[
                dir.join("frame_0").to_str().unwrap(),
                cloud_npy.to_str().unwrap(),
                out_json.to_str().unwrap(),
            ],
        );
        let res: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&out_json).unwrap()).unwrap();
        for e in &eps {
            let r = &res[e.embodiment.as_str()];
            let world: Vec<[f64; 3]> = serde_json::from_value(r["world"].clone()).unwrap();
            let camera: Vec<[f64; 3]> = serde_json::from_value(r["camera"].clone()).unwrap();
            let u: Vec<f64> = serde_json::from_value(r["u"].clone()).unwrap();
            let v: Vec<f64> = serde_json::from_value(r["v"].clone()).unwrap();
            let near: Vec<f64> = serde_json::from_value(r["near"].clone()).unwrap();
            let kp = dexcap_keypoints(&dir, &e.embodiment);
            for (k, p) in kp.iter().enumerate() {
                let d = (*p - DVec3::from(world[k])).length();
                assert!(
                    d < 1e-9,
                    "{} keypoint {k}: library {p} vs NumPy {:?}",
                    e.embodiment,
                    world[k]
                );
                let rust_near = points
                    .iter()
                    .map(|q| (*q - *p).length())
                    .fold(f64::INFINITY, f64::min);
                assert!(
                    (rust_near - near[k]).abs() < 1e-9,
                    "{} keypoint {k}: nearest {rust_near} vs {}",
                    e.embodiment,
                    near[k]
                );
            }
            // What the colour image shows (a grey mat on a white table; no hand, no glove): no registered
            // keypoint is in front of the camera inside the 1280 x 720 image, and none is on the cloud.
            let in_view = (0..21)
                .filter(|&k| {
                    camera[k][2] > 0.0
                        && (0.0..1280.0).contains(&u[k])
                        && (0.0..720.0).contains(&v[k])
                })
                .count();
            assert_eq!(in_view, 0, "{}: keypoints in the image", e.embodiment);
            assert!(near.iter().all(|&d| d > 0.1), "{}: {near:?}", e.embodiment);
            let w = camera[0];
            eprintln!(
                "{} (NumPy chain): wrist in the camera frame ({:.3}, {:.3}, {:.3}) m, {} the camera; keypoints in front {}/21; nearest cloud point min {:.3} m",
                e.embodiment,
                w[0],
                w[1],
                w[2],
                if w[2] > 0.0 { "in front of" } else { "behind" },
                camera.iter().filter(|c| c[2] > 0.0).count(),
                near.iter().copied().fold(f64::INFINITY, f64::min)
            );
        }
    }
    // The pipeline's preparation: FPS to 1,024 points, in FPS order.
    let prepared = satdata::pointcloud::prepare(
        cloud,
        &satdata::pointcloud::CloudOptions {
            points: 1024,
            crop: None,
            voxel: Some(0.01),
        },
    );
    assert_eq!(prepared.count, 1024);
    let order = satdata::pointcloud::farthest_point_sampling_reference(&prepared.xyz, 64, 0);
    assert_eq!(order, (0..64).collect::<Vec<u32>>());
}

/// The registered keypoints of the real DexCap frame's hand, through the library's registration.
fn dexcap_keypoints(dir: &Path, embodiment: &str) -> [DVec3; 21] {
    use satdata::sources::human::dexcap;
    let (side, s, pose) = if embodiment == "mano_right" {
        (Side::Right, "right", "pose_3.txt")
    } else {
        (Side::Left, "left", "pose_2.txt")
    };
    let f = dir.join("frame_0");
    let raw: Vec<f64> = std::fs::read_to_string(f.join(format!("{s}_hand_joint.txt")))
        .unwrap()
        .split_whitespace()
        .map(|t| t.parse().unwrap())
        .collect();
    let raw: [DVec3; 21] =
        std::array::from_fn(|i| DVec3::new(raw[3 * i], raw[3 * i + 1], raw[3 * i + 2]));
    let q = dexcap::read_wrist_quaternion(&f.join(format!("{s}_hand_joint_ori.txt")), 0).unwrap();
    let hand = satdata::sources::human::depth::read_pose_txt(&f.join(pose)).unwrap();
    let map = dexcap::glove_to_world(side, q, &hand, &dexcap::Calibration::defaults());
    dexcap::register(&raw, &map)
}

#[test]
fn explicit_format_and_hand_filters() {
    let src = HumanSource::new(
        vec![samples_dir()],
        HumanOptions {
            format: Some(HumanFormat::Egoexo4d),
            hands: vec![Side::Left],
            ..HumanOptions::default()
        },
    )
    .unwrap();
    let keys = src.list().unwrap();
    assert_eq!(
        keys.iter().map(|k| k.id.as_str()).collect::<Vec<_>>(),
        ["egoexo4d/take_0001"]
    );
    let eps = src.load(&keys[0]).unwrap();
    assert_eq!(eps.len(), 1);
    assert_eq!(eps[0].embodiment, "mano_left");
    // The whole samples tree, detected: every layout once.
    let src = HumanSource::new(vec![samples_dir()], HumanOptions::default()).unwrap();
    assert_eq!(src.list().unwrap().len(), 7);
    let e = HumanSource::new(
        vec![common::root().join("codebook")],
        HumanOptions::default(),
    )
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("no human-demonstration input found here"), "{e}");
}

/// Python's pickle and numpy are the producers and consumers of these layouts: numpy pickles of
/// protocols 2, 4 and 5 read here, and the project's pickles, .mano.npy and .npz load in numpy.
/// A MANO model pickled by Python as the real files are (a scipy sparse `J_regressor`, float arrays
/// for `v_template` and `shapedirs`; protocols 2 and 5): the rest joints that satdata computes equal
/// numpy's `J_regressor @ (v_template + shapedirs @ beta)`, and the tips are the template's vertices.
#[test]
fn mano_model_with_a_scipy_sparse_regressor_reads_as_numpy_computes_it() {
    let Some(py) = common::python_with(
        &["numpy", "scipy"],
        "MANO model with a scipy sparse J_regressor",
    ) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let script = r#"
import json, pickle, sys, numpy as np, scipy.sparse as sp
d = sys.argv[1]
rng = np.random.default_rng(7)
v = rng.normal(0, 0.05, (778, 3))
sd = rng.normal(0, 0.002, (778, 3, 10))
J = np.zeros((16, 778))
for j in range(16):
    idx = rng.choice(778, 6, replace=False)
    J[j, idx] = rng.random(6)
    J[j] /= J[j].sum()
beta = np.linspace(-1.0, 1.0, 10)
joints = J @ (v + sd @ beta)
tips = (v + sd @ beta)[[317, 444, 673, 556, 745]]
for proto, fmt in ((2, "csc"), (5, "csr")):
    model = {"hands_components": np.eye(45), "hands_mean": np.zeros(45), "v_template": v,
             "shapedirs": sd, "J_regressor": sp.csc_matrix(J) if fmt == "csc" else sp.csr_matrix(J)}
    with open(f"{d}/MANO_RIGHT_{proto}.pkl", "wb") as f:
        pickle.dump(model, f, protocol=proto)
json.dump({"beta": beta.tolist(), "joints": joints.tolist(), "tips": tips.tolist()}, open(f"{d}/truth.json", "w"))
"#;
    common::python_run(&py, script, &[dir.path().to_str().unwrap()]);
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("truth.json")).unwrap())
            .unwrap();
    let beta: Vec<f64> = serde_json::from_value(truth["beta"].clone()).unwrap();
    let joints: Vec<[f64; 3]> = serde_json::from_value(truth["joints"].clone()).unwrap();
    let tips: Vec<[f64; 3]> = serde_json::from_value(truth["tips"].clone()).unwrap();
    for proto in [2, 5] {
        let path = dir.path().join(format!("MANO_RIGHT_{proto}.pkl"));
        let model = satdata::sources::human::mano::ManoModel::read(&path).unwrap();
        let shape = model
            .shape
            .as_ref()
            .unwrap_or_else(|e| panic!("protocol {proto}: {e}"));
        let g = shape.rest_geometry(&beta, Side::Right);
        for (a, b) in g.joints.iter().zip(&joints) {
            assert!(
                (*a - DVec3::from(*b)).length() < 1e-12,
                "protocol {proto}: {a} vs {b:?}"
            );
        }
        for (a, b) in g.tips.iter().zip(&tips) {
            assert!(
                (*a - DVec3::from(*b)).length() < 1e-12,
                "protocol {proto}: {a} vs {b:?}"
            );
        }
    }
}

#[test]
fn python_pickles_and_numpy_interoperate() {
    let Some(py) = common::python_with(&["numpy"], "pickle/numpy interoperability") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let script = r#"
import pickle, sys, numpy as np
d = sys.argv[1]
pose = (np.arange(48) * 0.01).astype(np.float32)
for proto in (2, 4, 5):
    for dt in (np.float32, np.float64):
        with open(f"{d}/p{proto}_{np.dtype(dt).name}.pickle", "wb") as f:
            pickle.dump({"poseCoeff": pose.astype(dt), "beta": np.zeros(10, dt),
                         "trans": np.array([0.1, -0.2, 0.5], dt), "kps2D": np.ones((21, 2), dt)}, f, protocol=proto)
"#;
    common::python_run(&py, script, &[dir.path().to_str().unwrap()]);
    for proto in [2, 4, 5] {
        for dt in ["float32", "float64"] {
            let p = dir.path().join(format!("p{proto}_{dt}.pickle"));
            let (f, beta) = satdata::sources::human::mano::read_hoi4d_frame(&p, 0, 0.0).unwrap();
            assert_eq!(beta.len(), 10);
            assert!(
                (f.pose[44] - 0.47).abs() < 1e-6 && (f.global.y - 0.01).abs() < 1e-6,
                "{proto} {dt}"
            );
            assert!((f.trans.y + 0.2).abs() < 1e-6);
        }
    }
    let check = r#"
import pickle, sys, numpy as np, warnings, zipfile
warnings.simplefilter("ignore")
s = sys.argv[1]
with open(f"{s}/hoi4d/handpose/refinehandpose_right/ZY20210800001/H1/C5/N12/S100/s01/T2/0.pickle", "rb") as f:
    d = pickle.load(f)
assert d["poseCoeff"].dtype == np.float32 and d["poseCoeff"].shape == (48,), d
assert d["kps2D"].shape == (21, 2)
a = np.load(f"{s}/arctic/s01/box_grab_01.mano.npy", allow_pickle=True).item()
assert a["right"]["pose"].shape == (45, 45) and a["left"]["rot"].shape == (45, 3)
z = np.load(f"{s}/mano_npz/bimanual_wave.npz")
assert z["right_pose"].shape == (60, 45) and z["left_valid"].sum() == 60 - 16
assert zipfile.ZipFile(f"{s}/mano_npz/bimanual_wave.npz").testzip() is None
k = np.load(f"{s}/keypoints/right_pinch.npy")
assert k.shape == (40, 21, 3) and np.isnan(k[15:18]).all() and not np.isnan(k[:15]).any()
print(float(d["poseCoeff"][3]), float(a["right"]["pose"][17, 4]))
"#;
    let out = common::python_run(&py, check, &[samples_dir().to_str().unwrap()]);
    // The values numpy sees are the skeleton's MANO parameters.
    let text = String::from_utf8_lossy(&out.stdout);
    let vals: Vec<f64> = text
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    let hoi = samples::motion(
        30,
        15.0,
        DVec3::new(0.0, 0.05, 0.45),
        DMat3::from_rotation_x(-1.2),
        0.3,
        true,
    );
    let (_, p, _) = samples::mano_parameters(&hoi[0], Side::Right);
    assert!((vals[0] - p[0]).abs() < 1e-6);
    let dir2 = tempfile::tempdir().unwrap();
    let arctic = samples::write_arctic(&dir2.path().join("a.mano.npy"), 45).unwrap();
    let (_, p, _) = samples::mano_parameters(&arctic[0][17], Side::Right);
    assert!((vals[1] - p[4]).abs() < 1e-6);
}
