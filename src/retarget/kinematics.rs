//! Robot kinematics from URDF: a tree of moving joints (fixed joints collapsed into the transforms between
//! them, mimic joints folded into their source joints), forward kinematics and analytic position Jacobians
//! of chosen links.
//!
//! The model's variables are its *degrees of freedom*: the independent (non-mimic) revolute, continuous and
//! prismatic joints, in URDF declaration order. A mimic joint moves as `multiplier * q_source + offset`, so
//! its motion is added to the Jacobian column of its source. All per-frame work runs on a preallocated
//! [`Workspace`]; nothing is allocated per evaluation.

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

use super::RetargetError;

/// How a moving joint moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis (revolute and continuous joints).
    Revolute,
    /// Translation along the axis.
    Prismatic,
}

/// One degree of freedom: an independent joint.
#[derive(Debug, Clone, PartialEq)]
pub struct Dof {
    /// URDF joint name.
    pub name: String,
    /// Lower limit (radians or metres; `-inf` for continuous joints).
    pub lower: f64,
    /// Upper limit (`+inf` for continuous joints).
    pub upper: f64,
    /// True for a URDF `continuous` joint.
    pub continuous: bool,
}

/// A coupling imposed on a URDF joint: `joint = multiplier * source + offset`.
#[derive(Debug, Clone, PartialEq)]
pub struct Coupling {
    /// The coupled joint.
    pub joint: String,
    /// The joint it follows.
    pub source: String,
    /// Multiplier.
    pub multiplier: f64,
    /// Offset.
    pub offset: f64,
}

/// A moving joint of the tree (an independent joint or a mimic joint).
#[derive(Debug, Clone)]
struct MovingJoint {
    name: String,
    /// The moving joint whose frame this one is attached to (`None`: the root link).
    parent: Option<usize>,
    /// Transform from the parent joint's moved frame (or the root) to this joint's frame at q = 0.
    origin: Isometry3<f64>,
    /// Unit axis in the joint frame.
    axis: Unit<Vector3<f64>>,
    kind: JointKind,
    /// The degree of freedom that drives it.
    dof: usize,
    /// `value = multiplier * q[dof] + offset` (1 and 0 for an independent joint).
    multiplier: f64,
    offset: f64,
}

/// A link: attached to a moving joint's frame (or the root) by a fixed transform.
#[derive(Debug, Clone)]
struct LinkFrame {
    name: String,
    joint: Option<usize>,
    offset: Isometry3<f64>,
}

/// A kinematic tree built from a URDF.
#[derive(Debug, Clone)]
pub struct RobotModel {
    name: String,
    joints: Vec<MovingJoint>,
    dofs: Vec<Dof>,
    links: Vec<LinkFrame>,
    link_index: HashMap<String, usize>,
    /// Per moving joint: the moving joints from the root down to it, itself included.
    chains: Vec<Vec<usize>>,
}

/// Preallocated buffers for forward kinematics of one model.
#[derive(Debug, Clone)]
pub struct Workspace {
    /// World pose (root frame) of each moving joint's frame after its motion.
    poses: Vec<Isometry3<f64>>,
}

fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = p.xyz.0;
    let [roll, pitch, yaw] = p.rpy.0;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

impl RobotModel {
    /// Reads a URDF file.
    pub fn from_urdf_file(path: &Path) -> Result<RobotModel, RetargetError> {
        let text = std::fs::read_to_string(path).map_err(|source| RetargetError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_urdf_str(&text, &path.display().to_string())
    }

    /// Parses URDF text; `source` names it in errors.
    pub fn from_urdf_str(text: &str, source: &str) -> Result<RobotModel, RetargetError> {
        Self::from_urdf_str_with_couplings(text, source, &[])
    }

    /// Parses URDF text and couples joints beyond the URDF's own mimic tags (for example the couplings a
    /// codebook embodiment declares): each listed joint then follows its source like a URDF mimic joint.
    pub fn from_urdf_str_with_couplings(
        text: &str,
        source: &str,
        couplings: &[Coupling],
    ) -> Result<RobotModel, RetargetError> {
        let bad = |message: String| RetargetError::Model {
            file: source.to_string(),
            message,
        };
        let robot = urdf_rs::read_from_string(text).map_err(|e| bad(format!("not a URDF: {e}")))?;
        if robot.links.is_empty() {
            return Err(bad("no links".into()));
        }
        // Children of each link, in declaration order; the root is the link that is nobody's child.
        let mut child_of: HashMap<&str, usize> = HashMap::new();
        for (j, joint) in robot.joints.iter().enumerate() {
            if child_of.insert(joint.child.link.as_str(), j).is_some() {
                return Err(bad(format!(
                    "link `{}` is the child of two joints",
                    joint.child.link
                )));
            }
        }
        let roots: Vec<&str> = robot
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|l| !child_of.contains_key(l))
            .collect();
        let root = match roots.as_slice() {
            [one] => one.to_string(),
            [] => return Err(bad("no root link (the joints form a cycle)".into())),
            many => {
                return Err(bad(format!(
                    "{} root links ({}): expected one tree",
                    many.len(),
                    many.join(", ")
                )));
            }
        };

        // Independent joints become degrees of freedom, in declaration order.
        let mut dof_of: HashMap<&str, usize> = HashMap::new();
        let mut dofs = Vec::new();
        for joint in &robot.joints {
            let continuous = match joint.joint_type {
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Prismatic => false,
                urdf_rs::JointType::Continuous => true,
                urdf_rs::JointType::Fixed => continue,
                ref other => {
                    return Err(bad(format!(
                        "joint `{}`: type {other:?} is not supported (revolute, continuous, prismatic, fixed)",
                        joint.name
                    )));
                }
            };
            if joint.mimic.is_some() || couplings.iter().any(|c| c.joint == joint.name) {
                continue;
            }
            let (lower, upper) = if continuous {
                (f64::NEG_INFINITY, f64::INFINITY)
            } else {
                (joint.limit.lower, joint.limit.upper)
            };
            if lower.is_nan() || upper.is_nan() || lower > upper {
                return Err(bad(format!(
                    "joint `{}`: lower limit {lower} above upper limit {upper}",
                    joint.name
                )));
            }
            dof_of.insert(joint.name.as_str(), dofs.len());
            dofs.push(Dof {
                name: joint.name.clone(),
                lower,
                upper,
                continuous,
            });
        }
        // Mimic joints: resolve chains of mimics down to an independent joint.
        let by_name: HashMap<&str, &urdf_rs::Joint> =
            robot.joints.iter().map(|j| (j.name.as_str(), j)).collect();
        let drive = |name: &str| -> Result<(usize, f64, f64), RetargetError> {
            let mut multiplier = 1.0;
            let mut offset = 0.0;
            let mut current = name;
            for _ in 0..=robot.joints.len() {
                if let Some(&d) = dof_of.get(current) {
                    return Ok((d, multiplier, offset));
                }
                let joint = by_name.get(current).ok_or_else(|| {
                    bad(format!(
                        "joint `{name}` mimics `{current}`, which does not exist"
                    ))
                })?;
                let (source_joint, m, o) =
                    if let Some(c) = couplings.iter().find(|c| c.joint == joint.name) {
                        (c.source.as_str(), c.multiplier, c.offset)
                    } else if let Some(mimic) = &joint.mimic {
                        (
                            mimic.joint.as_str(),
                            mimic.multiplier.unwrap_or(1.0),
                            mimic.offset.unwrap_or(0.0),
                        )
                    } else {
                        return Err(bad(format!(
                            "joint `{name}` mimics `{current}`, which is not a moving joint"
                        )));
                    };
                // value = m * q_source + o, with q_source = multiplier' * q + offset' further down.
                offset += multiplier * o;
                multiplier *= m;
                current = source_joint;
            }
            Err(bad(format!("joint `{name}`: mimic joints form a cycle")))
        };

        // Walk the tree from the root, depth first in declaration order.
        let mut children: HashMap<&str, Vec<usize>> = HashMap::new();
        for (j, joint) in robot.joints.iter().enumerate() {
            children
                .entry(joint.parent.link.as_str())
                .or_default()
                .push(j);
        }
        let mut joints: Vec<MovingJoint> = Vec::new();
        let mut links: Vec<LinkFrame> = Vec::new();
        let mut stack: Vec<(String, Option<usize>, Isometry3<f64>)> =
            vec![(root.clone(), None, Isometry3::identity())];
        while let Some((link, parent, offset)) = stack.pop() {
            links.push(LinkFrame {
                name: link.clone(),
                joint: parent,
                offset,
            });
            let kids = children.get(link.as_str()).cloned().unwrap_or_default();
            for &j in kids.iter().rev() {
                let joint = &robot.joints[j];
                let to_joint = offset * pose(&joint.origin);
                if joint.joint_type == urdf_rs::JointType::Fixed {
                    stack.push((joint.child.link.clone(), parent, to_joint));
                    continue;
                }
                let axis = Vector3::from(joint.axis.xyz.0);
                let axis = Unit::try_new(axis, 1e-12)
                    .ok_or_else(|| bad(format!("joint `{}`: zero axis", joint.name)))?;
                let (dof, multiplier, offset_value) = drive(&joint.name)?;
                let kind = if joint.joint_type == urdf_rs::JointType::Prismatic {
                    JointKind::Prismatic
                } else {
                    JointKind::Revolute
                };
                joints.push(MovingJoint {
                    name: joint.name.clone(),
                    parent,
                    origin: to_joint,
                    axis,
                    kind,
                    dof,
                    multiplier,
                    offset: offset_value,
                });
                stack.push((
                    joint.child.link.clone(),
                    Some(joints.len() - 1),
                    Isometry3::identity(),
                ));
            }
        }
        if links.len() != robot.links.len() {
            return Err(bad(format!(
                "{} of {} links are not connected to the root `{root}`",
                robot.links.len() - links.len(),
                robot.links.len()
            )));
        }
        // Joints were pushed in depth-first order, so a parent always precedes its children.
        let mut chains: Vec<Vec<usize>> = Vec::with_capacity(joints.len());
        for (i, joint) in joints.iter().enumerate() {
            let mut chain = joint.parent.map(|p| chains[p].clone()).unwrap_or_default();
            chain.push(i);
            chains.push(chain);
        }
        let link_index = links
            .iter()
            .enumerate()
            .map(|(i, l)| (l.name.clone(), i))
            .collect();
        Ok(RobotModel {
            name: robot.name,
            joints,
            dofs,
            links,
            link_index,
            chains,
        })
    }

    /// The robot name in the URDF.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The degrees of freedom (independent joints).
    pub fn dofs(&self) -> &[Dof] {
        &self.dofs
    }

    /// Index of the degree of freedom with this joint name.
    pub fn dof_index(&self, name: &str) -> Option<usize> {
        self.dofs.iter().position(|d| d.name == name)
    }

    /// Index of a link by name.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.link_index.get(name).copied()
    }

    /// Names of all links.
    pub fn link_names(&self) -> impl Iterator<Item = &str> {
        self.links.iter().map(|l| l.name.as_str())
    }

    /// Names of all moving joints (independent and mimic), in tree order.
    pub fn joint_names(&self) -> impl Iterator<Item = &str> {
        self.joints.iter().map(|j| j.name.as_str())
    }

    /// The value of the moving joint `name` for degrees of freedom `q` (mimic joints derived).
    pub fn joint_value(&self, name: &str, q: &[f64]) -> Option<f64> {
        self.joints
            .iter()
            .find(|j| j.name == name)
            .map(|j| j.multiplier * q[j.dof] + j.offset)
    }

    /// How the moving joint `name` follows its degree of freedom: (dof index, multiplier, offset).
    pub fn joint_drive(&self, name: &str) -> Option<(usize, f64, f64)> {
        self.joints
            .iter()
            .find(|j| j.name == name)
            .map(|j| (j.dof, j.multiplier, j.offset))
    }

    /// A workspace sized for this model.
    pub fn workspace(&self) -> Workspace {
        Workspace {
            poses: vec![Isometry3::identity(); self.joints.len()],
        }
    }

    /// Forward kinematics: poses of all joint frames for degrees of freedom `q` (length `dofs().len()`).
    pub fn forward(&self, q: &[f64], ws: &mut Workspace) {
        debug_assert_eq!(q.len(), self.dofs.len());
        for (i, j) in self.joints.iter().enumerate() {
            let value = j.multiplier * q[j.dof] + j.offset;
            let motion = match j.kind {
                JointKind::Revolute => Isometry3::from_parts(
                    Translation3::identity(),
                    UnitQuaternion::from_axis_angle(&j.axis, value),
                ),
                JointKind::Prismatic => Isometry3::from_parts(
                    Translation3::from(j.axis.into_inner() * value),
                    UnitQuaternion::identity(),
                ),
            };
            let base = match j.parent {
                Some(p) => ws.poses[p] * j.origin,
                None => j.origin,
            };
            ws.poses[i] = base * motion;
        }
    }

    /// Pose of link `link` (an index from [`RobotModel::link_index`]) after [`RobotModel::forward`].
    pub fn link_pose(&self, link: usize, ws: &Workspace) -> Isometry3<f64> {
        let l = &self.links[link];
        match l.joint {
            Some(j) => ws.poses[j] * l.offset,
            None => l.offset,
        }
    }

    /// Position of link `link` after [`RobotModel::forward`].
    pub fn link_position(&self, link: usize, ws: &Workspace) -> Vector3<f64> {
        let l = &self.links[link];
        match l.joint {
            Some(j) => (ws.poses[j] * Point3::from(l.offset.translation.vector)).coords,
            None => l.offset.translation.vector,
        }
    }

    /// Position Jacobian of link `link` at its origin after [`RobotModel::forward`]: `columns[k]` is
    /// d(position)/d(q[k]) for every degree of freedom k (columns of joints off the link's chain are zero).
    pub fn link_jacobian(&self, link: usize, ws: &Workspace, columns: &mut [Vector3<f64>]) {
        debug_assert_eq!(columns.len(), self.dofs.len());
        columns.iter_mut().for_each(|c| *c = Vector3::zeros());
        let Some(end) = self.links[link].joint else {
            return;
        };
        let p = self.link_position(link, ws);
        for &i in &self.chains[end] {
            let j = &self.joints[i];
            let pose = &ws.poses[i];
            let axis = pose.rotation * j.axis.into_inner();
            let column = match j.kind {
                JointKind::Revolute => axis.cross(&(p - pose.translation.vector)),
                JointKind::Prismatic => axis,
            };
            columns[j.dof] += column * j.multiplier;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWO_LINK: &str = r#"<robot name="two">
      <link name="base"/><link name="a"/><link name="b"/><link name="tip"/><link name="c"/>
      <joint name="j1" type="revolute"><origin xyz="0 0 0.1"/><parent link="base"/><child link="a"/>
        <axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
      <joint name="j2" type="revolute"><origin xyz="0 0 0.2" rpy="0 0 0.3"/><parent link="a"/><child link="b"/>
        <axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/>
        <mimic joint="j1" multiplier="0.5" offset="0.1"/></joint>
      <joint name="fixed_tip" type="fixed"><origin xyz="0 0 0.05"/><parent link="b"/><child link="tip"/></joint>
      <joint name="slide" type="prismatic"><origin xyz="0.1 0 0"/><parent link="base"/><child link="c"/>
        <axis xyz="1 0 0"/><limit lower="0" upper="0.1" effort="1" velocity="1"/></joint>
    </robot>"#;

    #[test]
    fn mimic_joints_are_folded_and_fixed_joints_collapsed() {
        let m = RobotModel::from_urdf_str(TWO_LINK, "two").unwrap();
        assert_eq!(
            m.dofs().iter().map(|d| d.name.as_str()).collect::<Vec<_>>(),
            ["j1", "slide"]
        );
        assert_eq!(m.joint_value("j2", &[0.4, 0.0]), Some(0.5 * 0.4 + 0.1));
        let mut ws = m.workspace();
        let q = [0.4, 0.03];
        m.forward(&q, &mut ws);
        let tip = m.link_index("tip").unwrap();
        // By hand: rotate about y by q1 at z=0.1, then z 0.2, yaw 0.3, rotate about the new y by 0.3.
        let r1 = UnitQuaternion::from_euler_angles(0.0, 0.4, 0.0);
        let yaw = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3);
        let r2 = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.5 * 0.4 + 0.1);
        let expect = Vector3::new(0.0, 0.0, 0.1)
            + r1 * (Vector3::new(0.0, 0.0, 0.2) + yaw * (r2 * Vector3::new(0.0, 0.0, 0.05)));
        assert!((m.link_position(tip, &ws) - expect).norm() < 1e-12);
        let c = m.link_index("c").unwrap();
        assert!((m.link_position(c, &ws) - Vector3::new(0.13, 0.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let m = RobotModel::from_urdf_str(TWO_LINK, "two").unwrap();
        let mut ws = m.workspace();
        let q = [0.3, 0.02];
        for link in ["tip", "b", "c", "base"] {
            let l = m.link_index(link).unwrap();
            m.forward(&q, &mut ws);
            let mut cols = vec![Vector3::zeros(); 2];
            m.link_jacobian(l, &ws, &mut cols);
            for k in 0..2 {
                let h = 1e-6;
                let mut qp = q;
                let mut qm = q;
                qp[k] += h;
                qm[k] -= h;
                m.forward(&qp, &mut ws);
                let pp = m.link_position(l, &ws);
                m.forward(&qm, &mut ws);
                let pm = m.link_position(l, &ws);
                let fd = (pp - pm) / (2.0 * h);
                assert!(
                    (fd - cols[k]).norm() < 1e-8,
                    "{link} dof {k}: {fd} vs {}",
                    cols[k]
                );
            }
        }
    }

    #[test]
    fn malformed_models_are_rejected_with_the_joint_named() {
        let e = RobotModel::from_urdf_str(
            &TWO_LINK.replace(r#"<mimic joint="j1""#, r#"<mimic joint="nope""#),
            "x.urdf",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("x.urdf") && e.contains("`j2` mimics `nope`"),
            "{e}"
        );
        let e = RobotModel::from_urdf_str(
            "<robot name='r'><link name='a'/><link name='b'/></robot>",
            "y",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("2 root links"), "{e}");
    }
}
