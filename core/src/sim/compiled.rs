//! A task's scene compiled once and shared by every episode and worker: the MuJoCo model and
//! every name the simulator needs resolved to an index (arm, gripper, objects, regions, cameras,
//! keypoints, and the layout of LIBERO's stored states), so nothing is looked up by name per step.

use mujoco_rs::prelude::*;

use crate::scene::{Scene, SceneError};

/// The robot joints at the start of LIBERO's stored states (a MountedPanda or OnTheGroundPanda).
const LIBERO_ROBOT_JOINTS: [&str; 9] = [
    "robot0_joint1",
    "robot0_joint2",
    "robot0_joint3",
    "robot0_joint4",
    "robot0_joint5",
    "robot0_joint6",
    "robot0_joint7",
    "gripper0_finger_joint1",
    "gripper0_finger_joint2",
];

/// Model-side indices resolved once per compiled scene.
#[derive(Debug)]
pub struct SceneIndex {
    pub arm_qpos: Vec<usize>,
    pub arm_dof: Vec<usize>,
    pub(crate) arm_act: Vec<usize>,
    pub(crate) torque_low: Vec<f64>,
    pub(crate) torque_high: Vec<f64>,
    pub gripper_qpos: Vec<usize>,
    pub gripper_dof: Vec<usize>,
    pub(crate) gripper_act: Vec<usize>,
    pub(crate) gripper_ranges: Vec<(f64, f64)>,
    pub grip_site: usize,
    pub hand_body: usize,
    /// The gripper's collision geoms: those of the hand body's subtree that collide.
    pub hand_geoms: Vec<usize>,
    /// The arm's root body: every arm file roots at a body `base` (robosuite's robot.xml).
    pub base_body: usize,
    pub objects: Vec<ObjectIndex>,
    pub regions: Vec<RegionIndex>,
    /// The MuJoCo cameras of the benchmark's `agentview` and `wrist` views.
    pub agentview_camera: usize,
    pub wrist_camera: usize,
    /// The embodiment's track keypoints as (body, offset in the body frame), in spec order.
    pub keypoints: Vec<(usize, [f64; 3])>,
    /// For each geom, the object whose contact geoms include it.
    pub geom_owner: Vec<Option<usize>>,
    /// qpos/qvel of LIBERO's flattened state: (our address, LIBERO address, width).
    pub(crate) qpos_map: Vec<(usize, usize, usize)>,
    pub(crate) qvel_map: Vec<(usize, usize, usize)>,
    pub(crate) libero_nq: usize,
    pub(crate) libero_nv: usize,
}

#[derive(Debug)]
pub struct ObjectIndex {
    pub body: usize,
    /// qpos address of each hinge or slide joint of the object's tree (doors, drawers, knobs).
    pub joint_qpos: Vec<usize>,
    /// qpos/qvel addresses of the free joint of a movable object.
    pub free: Option<(usize, usize)>,
    /// Sites whose visibility follows the object's TurnOn state (stove burners).
    pub visual_sites: Vec<usize>,
}

#[derive(Debug)]
pub struct RegionIndex {
    pub site: usize,
    pub parent: Option<usize>,
    pub joint_qpos: Vec<usize>,
}

pub(crate) fn id_of(model: &MjModel, kind: MjtObj, name: &str) -> Option<usize> {
    let id = model.name_to_id(kind, name);
    (id >= 0).then_some(id as usize)
}

/// Whether `body` is `root` or lies below it in the kinematic tree.
pub fn in_subtree(model: &MjModel, mut body: usize, root: usize) -> bool {
    let parents = model.body_parentid();
    loop {
        if body == root {
            return true;
        }
        if body == 0 {
            return false;
        }
        body = parents[body] as usize;
    }
}

fn qpos_width(t: MjtJoint) -> (usize, usize) {
    match t {
        MjtJoint::mjJNT_FREE => (7, 6),
        MjtJoint::mjJNT_BALL => (4, 3),
        _ => (1, 1),
    }
}

impl SceneIndex {
    fn new(scene: &Scene, model: &MjModel) -> Result<Self, SceneError> {
        let missing = |what: &str, name: &str| SceneError::Problem {
            bddl: scene.bddl.clone(),
            message: format!("compiled model has no {what} '{name}'"),
        };
        let joint = |name: &str| id_of(model, MjtObj::mjOBJ_JOINT, name).ok_or_else(|| missing("joint", name));
        let actuator = |name: &str| id_of(model, MjtObj::mjOBJ_ACTUATOR, name).ok_or_else(|| missing("actuator", name));
        let qposadr = model.jnt_qposadr();
        let dofadr = model.jnt_dofadr();
        let ranges = model.actuator_ctrlrange();

        let arm_joints = scene.robot.arm_joints.iter().map(|n| joint(n)).collect::<Result<Vec<_>, _>>()?;
        let arm_act = scene.robot.arm_actuators.iter().map(|n| actuator(n)).collect::<Result<Vec<_>, _>>()?;
        let gripper_joints = scene.robot.gripper_joints.iter().map(|n| joint(n)).collect::<Result<Vec<_>, _>>()?;
        let gripper_act = scene.robot.gripper_actuators.iter().map(|n| actuator(n)).collect::<Result<Vec<_>, _>>()?;

        let mut geom_owner = vec![None; model.ffi().ngeom as usize];
        let mut objects = Vec::new();
        for (k, obj) in scene.objects.iter().enumerate() {
            let body =
                id_of(model, MjtObj::mjOBJ_BODY, &obj.root_body).ok_or_else(|| missing("body", &obj.root_body))?;
            for (g, owner) in geom_owner.iter_mut().enumerate() {
                if model.geom_group()[g] == 0 && in_subtree(model, model.geom_bodyid()[g] as usize, body) {
                    *owner = Some(k);
                }
            }
            let joints = obj.joints.iter().map(|n| joint(n)).collect::<Result<Vec<_>, _>>()?;
            let free = joints
                .iter()
                .find(|&&j| model.jnt_type()[j] == MjtJoint::mjJNT_FREE)
                .map(|&j| (qposadr[j] as usize, dofadr[j] as usize));
            let visual_sites = obj
                .info
                .visual_change_sites
                .iter()
                .filter_map(|s| id_of(model, MjtObj::mjOBJ_SITE, &format!("{}_{s}", obj.name)))
                .collect();
            let hinged = joints.iter().filter(|&&j| model.jnt_type()[j] != MjtJoint::mjJNT_FREE);
            objects.push(ObjectIndex {
                body,
                joint_qpos: hinged.map(|&j| qposadr[j] as usize).collect(),
                free,
                visual_sites,
            });
        }
        let mut regions = Vec::new();
        for r in &scene.regions {
            let site = id_of(model, MjtObj::mjOBJ_SITE, &r.name).ok_or_else(|| missing("site", &r.name))?;
            let parent = r.parent.as_ref().and_then(|p| scene.objects.iter().position(|o| &o.name == p));
            let joint_qpos =
                r.joints.iter().map(|n| joint(n).map(|j| qposadr[j] as usize)).collect::<Result<_, _>>()?;
            regions.push(RegionIndex { site, parent, joint_qpos });
        }

        // LIBERO's stored states were recorded with the Panda: its 7 arm and 2 finger joints, then
        // each object's joints (movable objects first). Joints are matched by name, so another
        // embodiment takes only the objects and starts at its own home pose.
        let (mut qpos_map, mut qvel_map, mut lq, mut lv) = (Vec::new(), Vec::new(), 0, 0);
        for name in LIBERO_ROBOT_JOINTS {
            if let Some(j) = id_of(model, MjtObj::mjOBJ_JOINT, name) {
                qpos_map.push((qposadr[j] as usize, lq, 1));
                qvel_map.push((dofadr[j] as usize, lv, 1));
            }
            lq += 1;
            lv += 1;
        }
        for obj in &scene.objects {
            for j in obj.joints.iter().map(|n| joint(n)).collect::<Result<Vec<_>, _>>()? {
                let (wq, wv) = qpos_width(model.jnt_type()[j]);
                qpos_map.push((qposadr[j] as usize, lq, wq));
                qvel_map.push((dofadr[j] as usize, lv, wv));
                lq += wq;
                lv += wv;
            }
        }

        let hand_body = id_of(model, MjtObj::mjOBJ_BODY, &scene.robot.hand_body)
            .ok_or_else(|| missing("body", &scene.robot.hand_body))?;
        let collides = |g: usize| model.geom_contype()[g] != 0 || model.geom_conaffinity()[g] != 0;
        let hand_geoms = (0..geom_owner.len())
            .filter(|&g| collides(g) && in_subtree(model, model.geom_bodyid()[g] as usize, hand_body))
            .collect();

        let camera = |name: &str| id_of(model, MjtObj::mjOBJ_CAMERA, name).ok_or_else(|| missing("camera", name));
        let keypoints = scene
            .embodiment
            .keypoints
            .iter()
            .map(|k| {
                let body = format!("{}0_{}", if k.part == "arm" { "robot" } else { "gripper" }, k.body);
                id_of(model, MjtObj::mjOBJ_BODY, &body)
                    .map(|b| (b, k.offset))
                    .ok_or_else(|| missing("keypoint body", &body))
            })
            .collect::<Result<_, _>>()?;

        Ok(SceneIndex {
            agentview_camera: camera("agentview")?,
            wrist_camera: camera(&scene.robot.wrist_camera)?,
            keypoints,
            arm_qpos: arm_joints.iter().map(|&j| qposadr[j] as usize).collect(),
            arm_dof: arm_joints.iter().map(|&j| dofadr[j] as usize).collect(),
            torque_low: arm_act.iter().map(|&a| ranges[a][0]).collect(),
            torque_high: arm_act.iter().map(|&a| ranges[a][1]).collect(),
            arm_act,
            gripper_qpos: gripper_joints.iter().map(|&j| qposadr[j] as usize).collect(),
            gripper_dof: gripper_joints.iter().map(|&j| dofadr[j] as usize).collect(),
            gripper_ranges: gripper_act.iter().map(|&a| (ranges[a][0], ranges[a][1])).collect(),
            gripper_act,
            grip_site: id_of(model, MjtObj::mjOBJ_SITE, &scene.robot.grip_site)
                .ok_or_else(|| missing("site", &scene.robot.grip_site))?,
            hand_body,
            hand_geoms,
            base_body: id_of(model, MjtObj::mjOBJ_BODY, "robot0_base").ok_or_else(|| missing("body", "robot0_base"))?,
            objects,
            regions,
            geom_owner,
            qpos_map,
            qvel_map,
            libero_nq: lq,
            libero_nv: lv,
        })
    }
}

/// A scene compiled once and shared by every episode and worker.
pub struct CompiledScene {
    pub scene: Scene,
    pub model: MjModel,
    pub index: SceneIndex,
}

impl CompiledScene {
    /// `offscreen` is the largest image size renderers of this scene may use.
    pub fn new(scene: Scene, offscreen: usize) -> Result<Self, SceneError> {
        let mut model = scene.compile(offscreen)?;
        // robosuite hides visualization sites by negating their alpha.
        for name in &scene.hidden_sites {
            if let Some(id) = id_of(&model, MjtObj::mjOBJ_SITE, name) {
                let rgba = &mut model.site_rgba_mut()[id];
                if rgba[3] > 0.0 {
                    rgba[3] = -rgba[3];
                }
            }
        }
        // MuJoCo 3.3.3 and later turn a texture whose PNG carries an sRGB chunk (LIBERO's floor
        // tiles, some object labels) into linear light on upload, so it drew about 30% darker
        // than under LIBERO's MuJoCo 2.3.7, which uploads the bytes as they are.
        if !super::fault::active(super::fault::Fault::TextureColorSpace) {
            for space in model.tex_colorspace_mut() {
                *space = MjtColorSpace::mjCOLORSPACE_LINEAR;
            }
        }
        let index = SceneIndex::new(&scene, &model)?;
        Ok(CompiledScene { scene, model, index })
    }
}

#[cfg(test)]
mod tests {
    use crate::sim::fixture;

    #[test]
    fn names_resolve_once_per_scene() {
        let cs = fixture::compiled();
        let (ix, m) = (&cs.index, &cs.model);
        assert_eq!(ix.arm_qpos.len(), 3);
        assert_eq!((ix.gripper_qpos.len(), ix.gripper_act.len()), (1, 1));
        assert_eq!(
            m.id_to_name(mujoco_rs::prelude::MjtObj::mjOBJ_BODY, ix.hand_body as i32),
            Some("robot0_right_hand")
        );
        assert_eq!(
            m.id_to_name(mujoco_rs::prelude::MjtObj::mjOBJ_CAMERA, ix.wrist_camera as i32),
            Some("robot0_eye_in_hand")
        );
        assert_eq!(
            m.id_to_name(mujoco_rs::prelude::MjtObj::mjOBJ_CAMERA, ix.agentview_camera as i32),
            Some("agentview")
        );
        // Movable objects have a free joint; the cabinet's drawer is a hinged (slide) joint.
        assert!(ix.objects[0].free.is_some() && ix.objects[1].free.is_some() && ix.objects[2].free.is_none());
        assert_eq!(ix.objects[2].joint_qpos.len(), 1);
        // The drawer's region site belongs to the cabinet and follows the drawer joint.
        assert_eq!(
            (ix.regions[1].parent, ix.regions[1].joint_qpos.clone()),
            (Some(2), ix.objects[2].joint_qpos.clone())
        );
        assert_eq!(ix.keypoints.len(), 2);
        // Each collision geom of an object is owned by it; the robot's are nobody's.
        let bowl_geom = m.name_to_id(mujoco_rs::prelude::MjtObj::mjOBJ_GEOM, "bowl_1_g0") as usize;
        let arm_geom = m.name_to_id(mujoco_rs::prelude::MjtObj::mjOBJ_GEOM, "robot0_g1") as usize;
        assert_eq!((ix.geom_owner[bowl_geom], ix.geom_owner[arm_geom]), (Some(0), None));
        // LIBERO's state layout: the Panda's 9 slots, then 7 + 7 + 1 qpos (6 + 6 + 1 qvel).
        assert_eq!((ix.libero_nq, ix.libero_nv), (24, 22));
    }

    #[test]
    fn a_missing_name_is_a_scene_error() {
        let mut scene = fixture::scene();
        scene.robot.grip_site = "gripper0_nowhere".into();
        let err = super::CompiledScene::new(scene, 64).err().unwrap().to_string();
        assert!(err.contains("compiled model has no site 'gripper0_nowhere'"), "{err}");
    }
}
