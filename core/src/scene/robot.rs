//! The robot as robosuite composes it: arm, mount and gripper models from an embodiment spec,
//! prefixed `robot0_`, `mount0_`, `gripper0_`, merged at the arm's attachment sites.

use std::path::{Path, PathBuf};

use crate::data::DataRoot;
use crate::scene::embodiment::{EmbodimentError, EmbodimentSpec};
use crate::scene::mjcf::{self, MjcfError, MujocoXml, fmt_vec, parse_vec};
use crate::scene::problem_class::ProblemClass;
use crate::scene::{RobotNames, SceneError, load_model, root_body_name, site_names};

const ROBOT_COLLISION_RGBA: &str = "0 0.5 0 1";
const MOUNT_COLLISION_RGBA: &str = "0.5 0.5 0 1";
const GRIPPER_COLLISION_RGBA: &str = "0 0 0.5 1";

pub(super) fn build_robot(
    data: &DataRoot,
    spec: &EmbodimentSpec,
    class: &ProblemClass,
) -> Result<(MujocoXml, RobotNames, Vec<String>), SceneError> {
    let family = spec.family(class.family)?;
    let mut robot = load_model(&data.file(&spec.arm.xml)?, "robot0_", ROBOT_COLLISION_RGBA)?;
    let mut hidden = site_names(robot.worldbody());
    let root = root_body_name(&robot)?;
    let base_offset =
        robot.worldbody().child("body").and_then(|b| b.get("pos")).and_then(parse_vec).unwrap_or_else(|| vec![0.0; 3]);

    // robosuite's RobotModel defaults, applied where the robot XML sets nothing.
    let mut index = 0usize;
    robot.worldbody_mut().walk_mut(&mut |e| {
        if e.tag == "joint" {
            if e.get("frictionloss").is_none() {
                e.set("frictionloss", "0.1");
            }
            if e.get("armature").is_none() {
                e.set("armature", mjcf::py_float(5.0 / (index + 1) as f64));
            }
            index += 1;
        }
    });
    if let Some(damping) = &spec.arm.joint_damping {
        for (joint, d) in spec.arm.joints.iter().zip(damping) {
            let name = format!("robot0_{joint}");
            let j = robot
                .worldbody_mut()
                .find_named_mut("joint", &name)
                .ok_or_else(|| robot_missing("joint", &name, spec))?;
            j.set("damping", mjcf::py_float(*d));
        }
    }

    // robosuite's RobotModel.add_mount and bottom_offset.
    let mount = &family.mount;
    let mut m = load_model(&data.file(&mount.xml)?, "mount0_", MOUNT_COLLISION_RGBA)?;
    let mount_root =
        m.worldbody_mut().children.iter_mut().find(|c| c.tag == "body").ok_or_else(|| m_err(&mount.xml))?;
    let mount_base = mount_root.get("pos").and_then(parse_vec).unwrap_or_else(|| vec![0.0; 3]);
    let offset: Vec<f64> = (0..3).map(|i| base_offset[i] - mount.top_offset[i]).collect();
    mount_root.set("pos", fmt_vec(&offset));
    robot.merge(&m, Some(&root))?;
    let bottom_offset: [f64; 3] = std::array::from_fn(|i| mount_base[i] - mount.top_offset[i] + base_offset[i]);

    let gripper = load_model(&data.file(&spec.gripper.xml)?, "gripper0_", GRIPPER_COLLISION_RGBA)?;
    hidden.extend(site_names(gripper.worldbody()));
    let hand = format!("robot0_{}", spec.arm.hand_body);
    robot.merge(&gripper, Some(&hand))?;

    let xpos = family.base_xpos(class.arena.key(), class.table_full_size[0]).ok_or_else(|| EmbodimentError::Spec {
        file: PathBuf::from(format!("assets/embodiments/{}.toml", spec.name)),
        message: format!("no base placement for arena '{}' in [families.{}.base]", class.arena.key(), class.family),
    })?;
    let pos: Vec<f64> = (0..3).map(|i| xpos[i] - bottom_offset[i]).collect();
    robot
        .worldbody_mut()
        .children
        .iter_mut()
        .find(|c| c.tag == "body")
        .expect("robot has a root body")
        .set("pos", fmt_vec(&pos));

    let names = RobotNames {
        arm_joints: spec.arm.joints.iter().map(|j| format!("robot0_{j}")).collect(),
        arm_actuators: spec.arm.actuators.iter().map(|a| format!("robot0_{a}")).collect(),
        gripper_joints: spec.gripper.joints.iter().map(|j| format!("gripper0_{j}")).collect(),
        gripper_actuators: spec.gripper.actuators.iter().map(|a| format!("gripper0_{a}")).collect(),
        grip_site: format!("gripper0_{}", spec.gripper.grip_site),
        hand_body: hand,
        wrist_camera: format!("robot0_{}", spec.arm.wrist_camera),
    };
    for (kind, name) in names
        .arm_joints
        .iter()
        .map(|n| ("joint", n))
        .chain(names.gripper_joints.iter().map(|n| ("joint", n)))
        .chain([("site", &names.grip_site), ("camera", &names.wrist_camera)])
    {
        if robot.worldbody().find_named(kind, name).is_none() {
            return Err(robot_missing(kind, name, spec));
        }
    }
    Ok((robot, names, hidden))
}

fn m_err(xml: &Path) -> SceneError {
    SceneError::Mjcf(MjcfError::Structure { file: xml.to_path_buf(), message: "mount has no root body".into() })
}

fn robot_missing(kind: &str, name: &str, spec: &EmbodimentSpec) -> SceneError {
    SceneError::Embodiment(EmbodimentError::Spec {
        file: PathBuf::from(format!("assets/embodiments/{}.toml", spec.name)),
        message: format!("the robot model has no {kind} '{name}'"),
    })
}
