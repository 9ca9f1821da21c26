//! A small scene written for the unit tests, so the simulator core is tested without LIBERO's
//! download: a table with a region site, two movable objects (a bowl and a plate), a cabinet
//! fixture with a drawer (a slide joint and a site), a fixed `agentview` camera, and a minimal
//! arm of three hinge joints with torque motors, a hand camera, a grip site and a one-finger
//! gripper, named as robosuite names a robot (`robot0_`, `gripper0_`).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::scene::embodiment::{ArmSpec, EmbodimentSpec, GripperSpec, Keypoint};
use crate::scene::objects::Registry;
use crate::scene::{RobotNames, Scene, SceneObject, SceneRegion, problem_class};
use crate::sim::{CompiledScene, Env, InitStates};

const MJCF: &str = r#"<mujoco model="fixture">
  <option timestep="0.002"/>
  <visual></visual>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <camera name="agentview" pos="1.5 0 1.5" xyaxes="0 1 0 -0.6 0 0.8" fovy="45"/>
    <geom name="floor" type="plane" size="3 3 0.1"/>
    <body name="main_table" pos="0.5 0 0.4">
      <geom name="table_top" type="box" size="0.4 0.6 0.4"/>
    </body>
    <site name="main_table_front_region" pos="0.5 0 0.81" size="0.1 0.1 0.01" type="box" rgba="0 1 0 0.3"/>
    <body name="bowl_1_main" pos="0.5 0 0.85">
      <freejoint name="bowl_1_joint0"/>
      <geom name="bowl_1_g0" type="box" size="0.04 0.04 0.02" mass="0.1"/>
    </body>
    <body name="plate_1_main" pos="0.5 0.25 0.81">
      <freejoint name="plate_1_joint0"/>
      <geom name="plate_1_g0" type="box" size="0.06 0.06 0.005" mass="0.2"/>
    </body>
    <body name="cabinet_1_main" pos="0.5 -0.45 0.95">
      <geom name="cabinet_1_g0" type="box" size="0.1 0.1 0.1"/>
      <body name="cabinet_1_drawer" pos="0.12 0 0">
        <joint name="cabinet_1_drawer_joint" type="slide" axis="1 0 0" range="-0.2 0.01" damping="1"/>
        <geom name="cabinet_1_g1" type="box" size="0.02 0.08 0.05" mass="0.1"/>
        <site name="cabinet_1_drawer_region" pos="0 0 0" size="0.02 0.08 0.05" type="box"/>
      </body>
    </body>
    <body name="robot0_base" pos="0 0 0.8">
      <joint name="robot0_j1" type="hinge" axis="0 0 1" damping="1"/>
      <geom name="robot0_g0" type="cylinder" size="0.05 0.05" mass="2"/>
      <body name="robot0_link1" pos="0 0 0.1">
        <joint name="robot0_j2" type="hinge" axis="0 1 0" damping="1"/>
        <geom name="robot0_g1" type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" mass="1"/>
        <body name="robot0_link2" pos="0.3 0 0">
          <joint name="robot0_j3" type="hinge" axis="0 1 0" damping="1"/>
          <geom name="robot0_g2" type="capsule" fromto="0 0 0 0.2 0 0" size="0.025" mass="0.5"/>
          <body name="robot0_right_hand" pos="0.2 0 0">
            <camera name="robot0_eye_in_hand" pos="0 0 0" xyaxes="0 1 0 1 0 0" fovy="75"/>
            <geom name="robot0_g3" type="box" size="0.02 0.02 0.02" mass="0.2"/>
            <site name="gripper0_grip_site" pos="0 0 -0.05" size="0.01"/>
            <body name="gripper0_finger" pos="0 0 -0.04">
              <joint name="gripper0_finger_joint" type="slide" axis="0 1 0" range="0 0.04"/>
              <geom name="gripper0_g0" type="box" size="0.005 0.01 0.02" mass="0.05"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="robot0_torq_j1" joint="robot0_j1" ctrllimited="true" ctrlrange="-80 80"/>
    <motor name="robot0_torq_j2" joint="robot0_j2" ctrllimited="true" ctrlrange="-80 80"/>
    <motor name="robot0_torq_j3" joint="robot0_j3" ctrllimited="true" ctrlrange="-80 80"/>
    <position name="gripper0_finger" joint="gripper0_finger_joint" ctrllimited="true" ctrlrange="0 0.04" kp="100"/>
  </actuator>
</mujoco>"#;

const BDDL: &str = "(define (problem LIBERO_Tabletop_Manipulation) (:language put the bowl on the plate)
    (:fixtures cabinet_1 - wooden_cabinet) (:objects bowl_1 - akita_black_bowl plate_1 - plate)
    (:init (On bowl_1 plate_1))
    (:goal (And (On bowl_1 plate_1) (Open cabinet_1_drawer_region))))";

fn object(name: &str, category: &str, fixture: bool, joints: &[&str]) -> SceneObject {
    SceneObject {
        name: name.into(),
        category: category.into(),
        is_fixture: fixture,
        root_body: format!("{name}_main"),
        joints: joints.iter().map(|j| j.to_string()).collect(),
        free_joint: (!fixture).then(|| format!("{name}_joint0")),
        bottom_offset: [0.0, 0.0, -0.02],
        top_offset: [0.0, 0.0, 0.02],
        horizontal_radius: 0.05,
        info: Registry::builtin().get(category).expect("a LIBERO category").clone(),
    }
}

fn keypoint(name: &str, part: &str, body: &str) -> Keypoint {
    Keypoint { name: name.into(), part: part.into(), body: body.into(), offset: [0.0, 0.0, 0.0] }
}

/// The fixture's scene, as `scene::assemble` would describe it.
pub fn scene() -> Scene {
    let names = |prefix: &str, n: &[&str]| n.iter().map(|s| format!("{prefix}{s}")).collect::<Vec<_>>();
    let embodiment = EmbodimentSpec {
        name: "fixture_arm".into(),
        description: "three hinge joints and one finger".into(),
        arm: ArmSpec {
            xml: PathBuf::new(),
            joints: names("", &["j1", "j2", "j3"]),
            actuators: names("", &["torq_j1", "torq_j2", "torq_j3"]),
            joint_damping: None,
            home_qpos: vec![0.0, 0.6, -0.9],
            hand_body: "right_hand".into(),
            wrist_camera: "eye_in_hand".into(),
        },
        gripper: GripperSpec {
            xml: PathBuf::new(),
            joints: vec!["finger_joint".into()],
            actuators: vec!["finger".into()],
            home_qpos: vec![0.0],
            grip_site: "grip_site".into(),
            speed: 0.01,
            direction: vec![1.0],
        },
        families: Default::default(),
        keypoints: vec![keypoint("flange", "arm", "right_hand"), keypoint("tcp", "gripper", "finger")],
    };
    Scene {
        bddl: PathBuf::from("fixture.bddl"),
        problem: crate::task::bddl::parse_str(BDDL, Path::new("fixture.bddl")).expect("the fixture's BDDL parses"),
        class: problem_class("libero_tabletop_manipulation").expect("a LIBERO problem class"),
        embodiment,
        mjcf: MJCF.into(),
        objects: vec![
            object("bowl_1", "akita_black_bowl", false, &["bowl_1_joint0"]),
            object("plate_1", "plate", false, &["plate_1_joint0"]),
            object("cabinet_1", "wooden_cabinet", true, &["cabinet_1_drawer_joint"]),
        ],
        regions: vec![
            SceneRegion {
                name: "main_table_front_region".into(),
                parent: None,
                size: [0.1, 0.1, 0.01],
                joints: vec![],
            },
            SceneRegion {
                name: "cabinet_1_drawer_region".into(),
                parent: Some("cabinet_1".into()),
                size: [0.02, 0.08, 0.05],
                joints: vec!["cabinet_1_drawer_joint".into()],
            },
        ],
        robot: RobotNames {
            arm_joints: names("robot0_", &["j1", "j2", "j3"]),
            arm_actuators: names("robot0_", &["torq_j1", "torq_j2", "torq_j3"]),
            gripper_joints: vec!["gripper0_finger_joint".into()],
            gripper_actuators: vec!["gripper0_finger".into()],
            grip_site: "gripper0_grip_site".into(),
            hand_body: "robot0_right_hand".into(),
            wrist_camera: "robot0_eye_in_hand".into(),
        },
        hidden_sites: vec!["main_table_front_region".into()],
        props: vec![],
    }
}

pub fn compiled() -> Arc<CompiledScene> {
    Arc::new(CompiledScene::new(scene(), 64).expect("the fixture compiles"))
}

/// One stored state in LIBERO's layout: the Panda's 9 robot slots (absent here, so skipped),
/// then the bowl, the plate and the drawer; the bowl `bowl_dx` from the plate's centre in x.
pub fn states(bowl_dx: f64) -> InitStates {
    let qpos = [
        vec![0.0; 9],
        vec![0.5 + bowl_dx, 0.25, 0.835, 1.0, 0.0, 0.0, 0.0],
        vec![0.5, 0.25, 0.815, 1.0, 0.0, 0.0, 0.0],
        vec![0.0],
    ]
    .concat();
    let qvel = vec![0.0; 9 + 6 + 6 + 1];
    InitStates::from_rows(Path::new("fixture.npz"), &[[vec![0.0], qpos, qvel].concat()])
}

/// An environment on the fixture, reset to [`states`]`(bowl_dx)`.
pub fn env(bowl_dx: f64) -> Env {
    use rand::SeedableRng;
    let mut env = Env::new(compiled());
    env.reset_to_state(&states(bowl_dx), 0, &mut rand_chacha::ChaCha8Rng::seed_from_u64(0))
        .expect("the fixture's state loads");
    env
}

/// The fixture's scene with a prop `name` (a 0.06 × 0.003 × 0.08 m box, as LIBERO-PRO 2.0's
/// occlusion screen) out of sight, as `SceneVariation::Props` adds one.
pub fn compiled_with_prop(name: &str) -> Arc<CompiledScene> {
    let mut scene = scene();
    let body = format!(
        r#"<body name="{name}" pos="0 0 -5"><geom name="{name}_vis" type="box" group="1" contype="0" conaffinity="0" pos="0 0 0.08" size="0.06 0.003 0.08"/></body></worldbody>"#
    );
    scene.mjcf = scene.mjcf.replace("</worldbody>", &body);
    scene.props = vec![name.to_string()];
    Arc::new(CompiledScene::new(scene, 64).expect("the fixture compiles"))
}
