//! One simulated episode: MuJoCo state, the OSC_POSE controller and the gripper, stepped the way
//! robosuite steps LIBERO (20 Hz control, 25 substeps of 2 ms).

use std::path::Path;
use std::sync::Arc;

use mujoco_rs::mujoco_c::{mjModel, mj_forward, mj_fullM, mj_jacSite, mj_resetData, mj_step};
use mujoco_rs::prelude::*;
use nalgebra::{DMatrix, Matrix3, Vector3};
use rand::Rng;

use libero_interface::Proprio;

use crate::assets::DataRoot;
use crate::control::{ArmState, Gripper, OscPose};
use crate::embodiment::EmbodimentSpec;
use crate::variation::Variation;
use crate::init_states::InitStates;
use crate::scene::{Scene, SceneError};

pub const SUBSTEPS: usize = 25;
/// robosuite samples observations on substep 24 of 25 (its observable timer).
pub const OBSERVATION_SUBSTEP: usize = SUBSTEPS - 2;
pub const DUMMY_ACTION: [f64; 7] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0];

#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Bddl(#[from] crate::bddl::BddlError),
    #[error(transparent)]
    InitState(#[from] crate::init_states::InitStateError),
    #[error(transparent)]
    Predicate(#[from] crate::predicates::PredicateError),
    #[error(transparent)]
    Placement(#[from] crate::placement::PlacementError),
    #[error(transparent)]
    Variation(#[from] crate::variation::VariationError),
    #[error("{file}: init states have {found} values per row, but this scene needs {expected} (time + {nq} qpos + {nv} qvel); the file does not belong to this task")]
    InitLayout { file: String, found: usize, expected: usize, nq: usize, nv: usize },
    #[error("action has {0} values; LIBERO's OSC_POSE actions have 7 (dx dy dz rx ry rz gripper)")]
    ActionDim(usize),
    #[error("action {0:?} contains NaN or infinity")]
    ActionNotFinite(Vec<f64>),
    #[error("unknown object '{0}' (this scene has: {1})")]
    UnknownObject(String, String),
    #[error("'{0}' has no free joint, so its pose cannot be set")]
    NotMovable(String),
    #[error("a robot-init variation has {0} joint values; this arm has {1}")]
    ArmDim(usize, usize),
    #[error("unknown camera '{0}'")]
    UnknownCamera(String),
}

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
    arm_act: Vec<usize>,
    torque_low: Vec<f64>,
    torque_high: Vec<f64>,
    pub gripper_qpos: Vec<usize>,
    pub gripper_dof: Vec<usize>,
    gripper_act: Vec<usize>,
    gripper_ranges: Vec<(f64, f64)>,
    pub grip_site: usize,
    pub hand_body: usize,
    pub objects: Vec<ObjectIndex>,
    pub regions: Vec<RegionIndex>,
    /// For each geom, the object whose contact geoms include it.
    pub geom_owner: Vec<Option<usize>>,
    /// qpos/qvel of LIBERO's flattened state: (our address, LIBERO address, width).
    qpos_map: Vec<(usize, usize, usize)>,
    qvel_map: Vec<(usize, usize, usize)>,
    libero_nq: usize,
    libero_nv: usize,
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

fn id_of(model: &MjModel, kind: MjtObj, name: &str) -> Option<usize> {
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
            let body = id_of(model, MjtObj::mjOBJ_BODY, &obj.root_body).ok_or_else(|| missing("body", &obj.root_body))?;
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
            let visual_sites =
                obj.info.visual_change_sites.iter().filter_map(|s| id_of(model, MjtObj::mjOBJ_SITE, &format!("{}_{s}", obj.name))).collect();
            let hinged = joints.iter().filter(|&&j| model.jnt_type()[j] != MjtJoint::mjJNT_FREE);
            objects.push(ObjectIndex { body, joint_qpos: hinged.map(|&j| qposadr[j] as usize).collect(), free, visual_sites });
        }
        let mut regions = Vec::new();
        for r in &scene.regions {
            let site = id_of(model, MjtObj::mjOBJ_SITE, &r.name).ok_or_else(|| missing("site", &r.name))?;
            let parent = r.parent.as_ref().and_then(|p| scene.objects.iter().position(|o| &o.name == p));
            let joint_qpos = r.joints.iter().map(|n| joint(n).map(|j| qposadr[j] as usize)).collect::<Result<_, _>>()?;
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

        Ok(SceneIndex {
            arm_qpos: arm_joints.iter().map(|&j| qposadr[j] as usize).collect(),
            arm_dof: arm_joints.iter().map(|&j| dofadr[j] as usize).collect(),
            torque_low: arm_act.iter().map(|&a| ranges[a][0]).collect(),
            torque_high: arm_act.iter().map(|&a| ranges[a][1]).collect(),
            arm_act,
            gripper_qpos: gripper_joints.iter().map(|&j| qposadr[j] as usize).collect(),
            gripper_dof: gripper_joints.iter().map(|&j| dofadr[j] as usize).collect(),
            gripper_ranges: gripper_act.iter().map(|&a| (ranges[a][0], ranges[a][1])).collect(),
            gripper_act,
            grip_site: id_of(model, MjtObj::mjOBJ_SITE, &scene.robot.grip_site).ok_or_else(|| missing("site", &scene.robot.grip_site))?,
            hand_body: id_of(model, MjtObj::mjOBJ_BODY, &scene.robot.hand_body).ok_or_else(|| missing("body", &scene.robot.hand_body))?,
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
    /// Parses, assembles and compiles a task's scene; `bddl` is relative to the data root.
    /// Scene variations (object, task, background) among `variations` are applied here.
    pub fn for_task(data: &DataRoot, bddl: &Path, embodiment: &str, offscreen: usize, variations: &[Variation]) -> Result<Self, EnvError> {
        let file = data.file(bddl).map_err(SceneError::from)?;
        let mut problem = crate::bddl::parse_file(&file)?;
        let mut styles = crate::scene::Styles::default();
        for v in variations {
            v.edit_problem(&mut problem)?;
            let (floor, wall) = v.styles();
            styles.floor = floor.or(styles.floor);
            styles.wall = wall.or(styles.wall);
        }
        let spec = EmbodimentSpec::builtin(embodiment).map_err(SceneError::from)?;
        let scene = crate::scene::assemble(data, &file, &problem, &spec, &crate::objects::Registry::builtin(), styles)?;
        let compiled = CompiledScene::new(scene, offscreen)?;
        crate::predicates::validate(&compiled, &compiled.scene.problem.goal)?;
        Ok(compiled)
    }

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
        for space in model.tex_colorspace_mut() {
            *space = MjtColorSpace::mjCOLORSPACE_LINEAR;
        }
        let index = SceneIndex::new(&scene, &model)?;
        Ok(CompiledScene { scene, model, index })
    }
}

/// Preallocated buffers for the controller, so the substep loop does not allocate per call.
#[derive(Clone)]
struct Work {
    jacp: Vec<f64>,
    jacr: Vec<f64>,
    full_m: Vec<f64>,
    jac_pos: DMatrix<f64>,
    jac_ori: DMatrix<f64>,
    mass: DMatrix<f64>,
    joint_pos: Vec<f64>,
    joint_vel: Vec<f64>,
    bias: Vec<f64>,
    ee_pos: Vector3<f64>,
    ee_ori: Matrix3<f64>,
    ee_lin_vel: Vector3<f64>,
    ee_ang_vel: Vector3<f64>,
    gripper_ctrl: Vec<f64>,
}

pub struct Env {
    pub compiled: Arc<CompiledScene>,
    model: Arc<MjModel>,
    data: MjData<Arc<MjModel>>,
    home_qpos: Vec<f64>,
    osc: OscPose,
    gripper: Gripper,
    work: Work,
    /// robosuite's controller computes its state once when it is created at reset and is only
    /// refreshed after it has run, so the first substep after `set_init_state` still sees the
    /// reset pose: that substep's goal and torques come from it. Reproduced on purpose.
    controller_stale: bool,
    proprio: Proprio,
    /// Camera and light poses and colours as compiled, restored at every reset because
    /// variations change them on this copy of the model.
    pristine: Pristine,
    agentview_noise: Option<crate::noise::SensorNoise>,
}

/// Everything a control step changes, so an episode can be put back exactly where it was after
/// an oracle has tried actions from it.
pub struct Checkpoint {
    data: MjData<Arc<MjModel>>,
    osc: OscPose,
    gripper: Gripper,
    /// The stale controller's first substep reads the kinematics last loaded here.
    work: Work,
    controller_stale: bool,
    proprio: Proprio,
}

#[derive(Debug, Clone)]
struct Pristine {
    cam_pos: Vec<f64>,
    cam_quat: Vec<f64>,
    light_pos: Vec<f64>,
    light_diffuse: Vec<f32>,
    light_specular: Vec<f32>,
}

impl Pristine {
    /// SAFETY (of the reads and writes): MuJoCo's arrays are plain C memory of this Env's own
    /// model copy, sized by the model's counts; no Rust slice into them is alive meanwhile.
    fn read(m: &mjModel) -> Self {
        let (nc, nl) = (m.ncam as usize, m.nlight as usize);
        unsafe {
            Pristine {
                cam_pos: std::slice::from_raw_parts(m.cam_pos, 3 * nc).to_vec(),
                cam_quat: std::slice::from_raw_parts(m.cam_quat, 4 * nc).to_vec(),
                light_pos: std::slice::from_raw_parts(m.light_pos, 3 * nl).to_vec(),
                light_diffuse: std::slice::from_raw_parts(m.light_diffuse, 3 * nl).to_vec(),
                light_specular: std::slice::from_raw_parts(m.light_specular, 3 * nl).to_vec(),
            }
        }
    }

    fn restore(&self, m: &mjModel) {
        unsafe {
            std::ptr::copy_nonoverlapping(self.cam_pos.as_ptr(), m.cam_pos, self.cam_pos.len());
            std::ptr::copy_nonoverlapping(self.cam_quat.as_ptr(), m.cam_quat, self.cam_quat.len());
            std::ptr::copy_nonoverlapping(self.light_pos.as_ptr(), m.light_pos, self.light_pos.len());
            std::ptr::copy_nonoverlapping(self.light_diffuse.as_ptr(), m.light_diffuse, self.light_diffuse.len());
            std::ptr::copy_nonoverlapping(self.light_specular.as_ptr(), m.light_specular, self.light_specular.len());
        }
    }
}

impl Env {
    pub fn new(compiled: Arc<CompiledScene>) -> Self {
        // Each environment owns a copy of the model: fixture placement writes body poses into it.
        let model = Arc::new(compiled.model.clone().expect("mj_copyModel succeeds"));
        let data = MjData::new(model.clone());
        let pristine = Pristine::read(model.ffi());
        let ix = &compiled.index;
        let n = ix.arm_dof.len();
        let nv = compiled.model.ffi().nv as usize;
        let spec = &compiled.scene.embodiment;
        let work = Work {
            jacp: vec![0.0; 3 * nv],
            jacr: vec![0.0; 3 * nv],
            full_m: vec![0.0; nv * nv],
            jac_pos: DMatrix::zeros(3, n),
            jac_ori: DMatrix::zeros(3, n),
            mass: DMatrix::zeros(n, n),
            joint_pos: vec![0.0; n],
            joint_vel: vec![0.0; n],
            bias: vec![0.0; n],
            ee_pos: Vector3::zeros(),
            ee_ori: Matrix3::identity(),
            ee_lin_vel: Vector3::zeros(),
            ee_ang_vel: Vector3::zeros(),
            gripper_ctrl: vec![0.0; ix.gripper_act.len()],
        };
        Env {
            osc: OscPose::new(spec.arm.home_qpos.clone(), ix.torque_low.clone(), ix.torque_high.clone()),
            home_qpos: spec.arm.home_qpos.clone(),
            model,
            gripper: Gripper::new(spec.gripper.direction.clone(), spec.gripper.speed),
            compiled,
            data,
            work,
            controller_stale: false,
            proprio: Proprio::default(),
            pristine,
            agentview_noise: None,
        }
    }

    pub fn model(&self) -> &Arc<MjModel> {
        &self.model
    }

    /// The arm pose later resets start from (and the controller's posture target). LIBERO adds
    /// N(0, 0.02²) noise to the robot's home pose at every reset; we use the noise-free pose,
    /// and the parity tests set the noisy pose Python LIBERO drew.
    pub fn set_home(&mut self, q: &[f64]) {
        self.home_qpos.copy_from_slice(q);
    }

    pub fn data(&self) -> &MjData<Arc<MjModel>> {
        &self.data
    }

    pub fn data_mut(&mut self) -> &mut MjData<Arc<MjModel>> {
        &mut self.data
    }

    pub fn scene(&self) -> &Scene {
        &self.compiled.scene
    }

    pub fn proprio(&self) -> &Proprio {
        &self.proprio
    }

    pub(crate) fn model_ptr(&self) -> *mut mjModel {
        self.data.model().ffi() as *const mjModel as *mut mjModel
    }

    /// Starts an episode from LIBERO's stored state `row` of `states`, as `env.reset()` followed
    /// by `env.set_init_state(state)` does: the robot is put at its home pose (where the
    /// controller takes its posture and initial goal), fixtures are placed from `rng`, then
    /// time, qpos and qvel are overwritten from the state.
    pub fn reset_to_state(&mut self, states: &InitStates, row: usize, rng: &mut impl Rng) -> Result<(), EnvError> {
        let ix = &self.compiled.index;
        let expected = 1 + ix.libero_nq + ix.libero_nv;
        if states.cols != expected {
            return Err(EnvError::InitLayout {
                file: states.file.display().to_string(),
                found: states.cols,
                expected,
                nq: ix.libero_nq,
                nv: ix.libero_nv,
            });
        }
        let state = states.row(row)?;
        let fixtures = crate::placement::sample_fixtures(&self.compiled.scene, rng);
        self.reset_home(&fixtures);
        let ix = &self.compiled.index;
        let (qpos_l, qvel_l) = (&state[1..1 + ix.libero_nq], &state[1 + ix.libero_nq..]);
        self.data.set_time(state[0]);
        let qpos = self.data.qpos_mut();
        for &(ours, theirs, w) in &ix.qpos_map {
            qpos[ours..ours + w].copy_from_slice(&qpos_l[theirs..theirs + w]);
        }
        let qvel = self.data.qvel_mut();
        for &(ours, theirs, w) in &ix.qvel_map {
            qvel[ours..ours + w].copy_from_slice(&qvel_l[theirs..theirs + w]);
        }
        self.forward();
        self.update_visual_state();
        self.sample_proprio();
        Ok(())
    }

    /// Starts an episode from a layout drawn by LIBERO's placement samplers instead of a stored
    /// init state (for scenes that have none).
    pub fn reset_sampled(&mut self, rng: &mut impl Rng) -> Result<(), EnvError> {
        let layout = crate::placement::sample_layout(&self.compiled.scene, rng)?;
        self.reset_home(&layout.fixtures);
        for setting in &layout.joints {
            for j in &setting.joints {
                let id = id_of(&self.model, MjtObj::mjOBJ_JOINT, j).expect("scene joints exist in the model");
                let qa = self.model.jnt_qposadr()[id] as usize;
                self.data.qpos_mut()[qa] = setting.value;
            }
        }
        for p in &layout.objects {
            let (qa, _) = self.compiled.index.objects[p.object].free.expect("sampled objects are movable");
            let qpos = self.data.qpos_mut();
            qpos[qa..qa + 3].copy_from_slice(&p.pos);
            qpos[qa + 3..qa + 7].copy_from_slice(&p.quat);
        }
        self.forward();
        self.update_visual_state();
        self.sample_proprio();
        Ok(())
    }

    /// robosuite's `reset()`: zeroed state, robot at its home configuration, controller goal and
    /// posture at that pose, gripper command at zero, fixtures placed.
    fn reset_home(&mut self, fixtures: &[crate::placement::Placement]) {
        let model = self.model_ptr();
        // SAFETY: plain MuJoCo calls on this Env's own model and data.
        unsafe { mj_resetData(model, self.data.ffi_mut()) };
        // SAFETY: see `Pristine`.
        self.pristine.restore(unsafe { &*model });
        self.agentview_noise = None;
        let compiled = self.compiled.clone();
        let (spec, ix) = (&compiled.scene.embodiment, &compiled.index);
        let qpos = self.data.qpos_mut();
        for (a, q) in ix.arm_qpos.iter().zip(&self.home_qpos) {
            qpos[*a] = *q;
        }
        for (a, q) in ix.gripper_qpos.iter().zip(&spec.gripper.home_qpos) {
            qpos[*a] = *q;
        }
        for f in fixtures {
            self.set_fixture_pose(f.object, f.pos, f.quat);
        }
        self.forward();
        self.gripper.reset();
        let home = self.home_qpos.clone();
        self.osc.set_posture(&home);
        self.load_arm_state();
        self.osc.hold(&arm_state(&self.work));
        self.controller_stale = true;
        self.sample_proprio();
    }

    /// Moves a fixture (parity tests replay the poses Python LIBERO sampled).
    pub fn place_fixture(&mut self, name: &str, pos: [f64; 3], quat: [f64; 4]) -> Result<(), EnvError> {
        let scene = &self.compiled.scene;
        let k = scene.objects.iter().position(|o| o.name == name && o.is_fixture).ok_or_else(|| {
            EnvError::UnknownObject(name.to_string(), scene.objects.iter().map(|o| o.name.as_str()).collect::<Vec<_>>().join(", "))
        })?;
        self.set_fixture_pose(k, pos, quat);
        self.forward();
        self.sample_proprio();
        Ok(())
    }

    /// Puts fixture `k` (an index into the scene's objects) at a pose, as LIBERO writes
    /// `model.body_pos/body_quat` at reset.
    fn set_fixture_pose(&mut self, k: usize, pos: [f64; 3], quat: [f64; 4]) {
        let body = self.compiled.index.objects[k].body;
        // SAFETY: the model is this Env's own copy (see `new`) and no Rust slice into its
        // arrays is alive while we write.
        unsafe {
            let m = &*self.model_ptr();
            for i in 0..3 {
                *m.body_pos.add(3 * body + i) = pos[i];
            }
            for i in 0..4 {
                *m.body_quat.add(4 * body + i) = quat[i];
            }
        }
    }

    /// A movable object's free-joint pose `(pos, quat [w, x, y, z])`.
    pub fn object_pose(&self, name: &str) -> Result<([f64; 3], [f64; 4]), EnvError> {
        let scene = &self.compiled.scene;
        let k = scene.objects.iter().position(|o| o.name == name).ok_or_else(|| {
            EnvError::UnknownObject(name.to_string(), scene.objects.iter().map(|o| o.name.as_str()).collect::<Vec<_>>().join(", "))
        })?;
        let (qa, _) = self.compiled.index.objects[k].free.ok_or_else(|| EnvError::NotMovable(name.to_string()))?;
        let q = &self.data.qpos()[qa..qa + 7];
        Ok(([q[0], q[1], q[2]], [q[3], q[4], q[5], q[6]]))
    }

    /// Scales every light's diffuse and specular colour by `intensity × color` and moves it by
    /// `offset` (light variations).
    pub fn scale_lights(&mut self, intensity: f64, color: [f64; 3], offset: [f64; 3]) {
        // SAFETY: see `Pristine`.
        unsafe {
            let m = &*self.model_ptr();
            for l in 0..m.nlight as usize {
                for c in 0..3 {
                    let k = (intensity * color[c]) as f32;
                    *m.light_diffuse.add(3 * l + c) *= k;
                    *m.light_specular.add(3 * l + c) *= k;
                    *m.light_pos.add(3 * l + c) += offset[c];
                }
            }
        }
        self.forward();
    }

    /// Sensor noise applied to agentview observations until the next reset.
    pub fn set_agentview_noise(&mut self, noise: Option<crate::noise::SensorNoise>) {
        self.agentview_noise = noise;
    }

    pub fn agentview_noise(&self) -> Option<crate::noise::SensorNoise> {
        self.agentview_noise
    }

    /// Moves a world-fixed camera (`agentview` viewpoint variations).
    pub fn set_camera_pose(&mut self, name: &str, pos: [f64; 3], quat: [f64; 4]) -> Result<(), EnvError> {
        let id = id_of(&self.model, MjtObj::mjOBJ_CAMERA, name).ok_or_else(|| EnvError::UnknownCamera(name.to_string()))?;
        // SAFETY: this Env's own model copy (see `new`); no Rust slice into its arrays is alive.
        unsafe {
            let m = &*self.model_ptr();
            for i in 0..3 {
                *m.cam_pos.add(3 * id + i) = pos[i];
            }
            for i in 0..4 {
                *m.cam_quat.add(4 * id + i) = quat[i];
            }
        }
        self.forward();
        Ok(())
    }

    /// Overwrites a movable object's free-joint pose and zeroes its velocity (`rollout --set`).
    pub fn set_object_pose(&mut self, name: &str, pos: [f64; 3], quat: [f64; 4]) -> Result<(), EnvError> {
        let scene = &self.compiled.scene;
        let k = scene.objects.iter().position(|o| o.name == name).ok_or_else(|| {
            EnvError::UnknownObject(name.to_string(), scene.objects.iter().map(|o| o.name.as_str()).collect::<Vec<_>>().join(", "))
        })?;
        let (qa, da) = self.compiled.index.objects[k].free.ok_or_else(|| EnvError::NotMovable(name.to_string()))?;
        let qpos = self.data.qpos_mut();
        qpos[qa..qa + 3].copy_from_slice(&pos);
        qpos[qa + 3..qa + 7].copy_from_slice(&quat);
        self.data.qvel_mut()[da..da + 6].fill(0.0);
        self.forward();
        self.update_visual_state();
        self.sample_proprio();
        Ok(())
    }

    /// Sets one hinge or slide joint by name (a door, drawer or knob) and zeroes its velocity.
    pub fn set_joint(&mut self, name: &str, q: f64) -> Result<(), EnvError> {
        let id = id_of(&self.model, MjtObj::mjOBJ_JOINT, name).ok_or_else(|| EnvError::UnknownObject(name.to_string(), "joints of the scene".into()))?;
        let (qa, da) = (self.model.jnt_qposadr()[id] as usize, self.model.jnt_dofadr()[id] as usize);
        self.data.qpos_mut()[qa] = q;
        self.data.qvel_mut()[da] = 0.0;
        self.forward();
        self.update_visual_state();
        Ok(())
    }

    /// The grip site's world pose `(position, row-major rotation)`.
    pub fn grip_pose(&self) -> ([f64; 3], [f64; 9]) {
        let s = self.compiled.index.grip_site;
        (self.data.site_xpos()[s], self.data.site_xmat()[s])
    }

    /// Arm joints that put the grip site at `pos` with rotation `mat`, by damped least squares
    /// from `start`; returns the joints and the final position and orientation errors. Used to
    /// place a new embodiment's home pose where the Panda's grip site starts.
    pub fn solve_arm_ik(&mut self, pos: [f64; 3], mat: [f64; 9], start: &[f64]) -> (Vec<f64>, f64, f64) {
        let ix = &self.compiled.index;
        let (arm_qpos, n) = (ix.arm_qpos.clone(), ix.arm_qpos.len());
        let target_ori = Matrix3::from_row_slice(&mat);
        let mut q = start.to_vec();
        let mut errs = (f64::INFINITY, f64::INFINITY);
        for _ in 0..500 {
            for (a, v) in arm_qpos.iter().zip(&q) {
                self.data.qpos_mut()[*a] = *v;
            }
            self.forward();
            self.load_arm_state();
            let w = &self.work;
            let e_pos = Vector3::from(pos) - w.ee_pos;
            let e_ori = crate::control::orientation_error(&target_ori, &w.ee_ori);
            errs = (e_pos.norm(), e_ori.norm());
            if errs.0 < 1e-7 && errs.1 < 1e-7 {
                break;
            }
            let mut j = DMatrix::<f64>::zeros(6, n);
            j.rows_mut(0, 3).copy_from(&w.jac_pos);
            j.rows_mut(3, 3).copy_from(&w.jac_ori);
            let e = nalgebra::DVector::from_iterator(6, e_pos.iter().chain(e_ori.iter()).copied());
            let damped = &j * j.transpose() + DMatrix::<f64>::identity(6, 6) * 1e-4;
            let Some(inv) = damped.try_inverse() else { break };
            let dq = j.transpose() * inv * e;
            for (qi, d) in q.iter_mut().zip(dq.iter()) {
                *qi += d.clamp(-0.2, 0.2);
            }
        }
        (q, errs.0, errs.1)
    }

    /// Sets the arm joints (LIBERO-Plus robot-init variants) with zero velocity and makes them
    /// the controller's posture target.
    pub fn set_arm_joints(&mut self, q: &[f64]) {
        let ix = &self.compiled.index;
        for (a, v) in ix.arm_qpos.iter().zip(q) {
            self.data.qpos_mut()[*a] = *v;
        }
        for d in &ix.arm_dof {
            self.data.qvel_mut()[*d] = 0.0;
        }
        self.forward();
        self.osc.set_posture(q);
        self.load_arm_state();
        self.osc.hold(&arm_state(&self.work));
        self.controller_stale = true;
        self.sample_proprio();
    }

    pub fn checkpoint(&self) -> Checkpoint {
        Checkpoint { data: self.data.clone(), osc: self.osc.clone(), gripper: self.gripper.clone(), work: self.work.clone(), controller_stale: self.controller_stale, proprio: self.proprio.clone() }
    }

    /// Back to `cp` bit for bit: MuJoCo's whole data (warm starts included), the controller and
    /// the gripper, and the site colours that follow the state.
    pub fn restore(&mut self, cp: &Checkpoint) {
        cp.data.copy_to(&mut self.data);
        self.osc.clone_from(&cp.osc);
        self.gripper.clone_from(&cp.gripper);
        self.work.clone_from(&cp.work);
        self.controller_stale = cp.controller_stale;
        self.proprio.clone_from(&cp.proprio);
        self.update_visual_state();
    }

    pub fn forward(&mut self) {
        let model = self.model_ptr();
        // SAFETY: this Env's own model and data.
        unsafe { mj_forward(model, self.data.ffi_mut()) };
    }

    /// One control step: the action is checked, then 25 substeps each recompute the OSC torques
    /// from freshly forwarded kinematics and integrate. `observe` runs at substep 24 (after
    /// its integration), where LIBERO samples observations and renders cameras.
    pub fn step(&mut self, action: &[f64], mut observe: impl FnMut(&mut Self)) -> Result<(), EnvError> {
        if action.len() != 7 {
            return Err(EnvError::ActionDim(action.len()));
        }
        if action.iter().any(|v| !v.is_finite()) {
            return Err(EnvError::ActionNotFinite(action.to_vec()));
        }
        let delta: [f64; 6] = std::array::from_fn(|i| action[i]);
        let model = self.model_ptr();
        for sub in 0..SUBSTEPS {
            self.forward();
            if !self.controller_stale {
                self.load_arm_state();
            }
            self.controller_stale = false;
            let state = arm_state(&self.work);
            if sub == 0 {
                self.osc.set_goal(&delta, &state);
            }
            let mut tau = [0.0; crate::control::MAX_DOF];
            self.osc.torques(&state, &mut tau);
            let ix = &self.compiled.index;
            let ctrl = self.data.ctrl_mut();
            for (a, t) in ix.arm_act.iter().zip(&tau) {
                ctrl[*a] = *t;
            }
            let grip = &mut self.work.gripper_ctrl;
            self.gripper.step(action[6], &ix.gripper_ranges, grip);
            for (a, g) in ix.gripper_act.iter().zip(grip.iter()) {
                ctrl[*a] = *g;
            }
            // SAFETY: this Env's own model and data.
            unsafe { mj_step(model, self.data.ffi_mut()) };
            if sub == OBSERVATION_SUBSTEP {
                self.sample_proprio();
                observe(self);
            }
        }
        self.update_visual_state();
        Ok(())
    }

    fn load_arm_state(&mut self) {
        let ix = &self.compiled.index;
        let model = self.data.model().ffi() as *const mjModel;
        let nv = self.data.model().ffi().nv as usize;
        let w = &mut self.work;
        // SAFETY: buffers are 3 × nv and nv × nv as MuJoCo requires.
        unsafe {
            mj_jacSite(model, self.data.ffi(), w.jacp.as_mut_ptr(), w.jacr.as_mut_ptr(), ix.grip_site as i32);
            mj_fullM(model, w.full_m.as_mut_ptr(), self.data.ffi().qM);
        }
        let qpos = self.data.qpos();
        let qvel = self.data.qvel();
        let bias = self.data.qfrc_bias();
        for (c, &d) in ix.arm_dof.iter().enumerate() {
            for r in 0..3 {
                w.jac_pos[(r, c)] = w.jacp[r * nv + d];
                w.jac_ori[(r, c)] = w.jacr[r * nv + d];
            }
            for (c2, &d2) in ix.arm_dof.iter().enumerate() {
                w.mass[(c, c2)] = w.full_m[d * nv + d2];
            }
            w.joint_vel[c] = qvel[d];
            w.bias[c] = bias[d];
        }
        for (c, &a) in ix.arm_qpos.iter().enumerate() {
            w.joint_pos[c] = qpos[a];
        }
        for r in 0..3 {
            w.ee_lin_vel[r] = (0..nv).map(|d| w.jacp[r * nv + d] * qvel[d]).sum();
            w.ee_ang_vel[r] = (0..nv).map(|d| w.jacr[r * nv + d] * qvel[d]).sum();
        }
        w.ee_pos = Vector3::from(self.data.site_xpos()[ix.grip_site]);
        w.ee_ori = Matrix3::from_row_slice(&self.data.site_xmat()[ix.grip_site]);
    }

}

/// The controller's view of the arm, from the buffers `load_arm_state` filled.
fn arm_state(w: &Work) -> ArmState<'_> {
    ArmState {
        ee_pos: w.ee_pos,
        ee_ori: w.ee_ori,
        ee_lin_vel: w.ee_lin_vel,
        ee_ang_vel: w.ee_ang_vel,
        jac_pos: &w.jac_pos,
        jac_ori: &w.jac_ori,
        mass: &w.mass,
        joint_pos: &w.joint_pos,
        joint_vel: &w.joint_vel,
        bias: &w.bias,
    }
}

impl Env {
    fn sample_proprio(&mut self) {
        let ix = &self.compiled.index;
        let qpos = self.data.qpos();
        let qvel = self.data.qvel();
        let p = &mut self.proprio;
        p.joint_pos = ix.arm_qpos.iter().map(|&a| qpos[a]).collect();
        p.joint_vel = ix.arm_dof.iter().map(|&a| qvel[a]).collect();
        p.gripper_qpos = ix.gripper_qpos.iter().map(|&a| qpos[a]).collect();
        p.gripper_qvel = ix.gripper_dof.iter().map(|&a| qvel[a]).collect();
        p.eef_pos = self.data.site_xpos()[ix.grip_site];
        p.eef_quat = self.data.xquat()[ix.hand_body];
    }

    /// LIBERO's `_post_process`: a stove's burner site shows while the stove is on.
    fn update_visual_state(&mut self) {
        let scene = &self.compiled.scene;
        let qpos = self.data.qpos();
        let mut updates = Vec::new();
        for (obj, ix) in scene.objects.iter().zip(&self.compiled.index.objects) {
            if ix.visual_sites.is_empty() {
                continue;
            }
            let Some(on) = &obj.info.turnon else { continue };
            let lit = ix.joint_qpos.iter().any(|&a| on.holds(qpos[a]));
            updates.extend(ix.visual_sites.iter().map(|&s| (s, lit)));
        }
        // SAFETY: this Env's own model copy; no Rust slice into site_rgba is alive.
        unsafe {
            let m = &*self.model_ptr();
            for (site, lit) in updates {
                let alpha = m.site_rgba.add(4 * site + 3);
                if (*alpha > 0.0) != lit {
                    *alpha = 1.0 - *alpha;
                }
            }
        }
    }
}
