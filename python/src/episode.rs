//! One task's environment: its compiled scene, stored init states, renderer and the episode, on
//! the core's episode start and step; what `Env` and each `VecEnv` worker own.

use std::sync::Arc;

use libero_core::observe::camera::{Capture, Renderer};
use libero_core::observe::tracks::Tracker;
use libero_core::run::{Start, Started};
use libero_core::scene::EmbodimentSpec;
use libero_core::sim::{Env as SimEnv, EnvError, InitStates, predicates};
use libero_core::task::{Registry, Task};
use libero_interface::View;

use crate::obs::Obs;
use crate::{Result, bad, broken, data};

const MAX_SIZE: usize = 2048;

pub(crate) fn find_task(id: &str, suite: Option<&str>, embodiment: Option<&str>) -> Result<Task> {
    let data = data()?;
    let mut task = libero_core::task::select::find(&Registry::with_data(data.root()), id, suite).map_err(bad)?;
    if let Some(e) = embodiment {
        task.embodiment = e.to_string();
    }
    EmbodimentSpec::builtin(&task.embodiment).map_err(bad)?;
    Ok(task)
}

/// Init states as rows of LIBERO's `[time, qpos, qvel]` layout.
pub(crate) fn rows(states: &InitStates) -> Result<Vec<Vec<f64>>> {
    (0..states.rows).map(|i| states.row(i).map(<[f64]>::to_vec).map_err(broken)).collect()
}

/// One task's environment: its compiled scene, stored init states, renderer and the episode.
pub(crate) struct Episode {
    pub(crate) task: Task,
    pub(crate) states: InitStates,
    pub(crate) env: SimEnv,
    pub(crate) renderer: Option<Renderer>,
    pub(crate) cameras: Vec<String>,
    pub(crate) size: usize,
    pub(crate) tracker: Option<Tracker>,
    pub(crate) started: Option<Started>,
    /// What the cameras saw at the last observation substep, drawn when asked for.
    pub(crate) frame: Frame,
}

/// What each camera saw at one observation substep ([`Capture`]s), drawn when an image is read:
/// a step whose images nobody reads costs physics only.
#[derive(Clone, Default)]
pub(crate) struct Frame(pub(crate) Arc<Vec<(String, Capture)>>);

/// An object's pose in the gripper's frame, as robosuite's `obj_to_eef_pos`/`_quat` sensors give it
/// (`pose_in_A_to_pose_in_B(obj_pose, pose_inv(eef_pose))`); quaternions wxyz here, the rotation's
/// scalar part made non-negative as `transform_utils.mat2quat` does. robosuite takes that
/// quaternion from a float32 eigen-decomposition, so its values agree with these to about 1e-6.
fn in_gripper_frame(eef_pos: [f64; 3], eef: [f64; 4], pos: [f64; 3], quat: [f64; 4]) -> ([f64; 3], [f64; 4]) {
    let [w, x, y, z] = eef;
    let d = [pos[0] - eef_pos[0], pos[1] - eef_pos[1], pos[2] - eef_pos[2]];
    // R(eef)^T d, with R from the unit quaternion.
    let r = [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)],
        [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)],
        [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)],
    ];
    let rel_pos = [0, 1, 2].map(|i| r[0][i] * d[0] + r[1][i] * d[1] + r[2][i] * d[2]);
    // conj(eef) * quat.
    let [b0, b1, b2, b3] = quat;
    let (a0, a1, a2, a3) = (w, -x, -y, -z);
    let mut q = [
        a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
        a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
        a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
        a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
    ];
    if q[0] < 0.0 {
        q = q.map(|c| -c);
    }
    (rel_pos, q)
}

impl Episode {
    pub(crate) fn new(
        task_id: &str,
        size: usize,
        cameras: Option<Vec<String>>,
        embodiment: Option<&str>,
        suite: Option<&str>,
        tracks: bool,
    ) -> Result<Self> {
        if !(1..=MAX_SIZE).contains(&size) {
            return Err(bad(format!("size {size}: images are 1 to {MAX_SIZE} pixels wide")));
        }
        let cameras = cameras.unwrap_or_else(View::all_names);
        if let Some(c) = cameras.iter().find(|c| c.parse::<View>().is_err()) {
            return Err(bad(format!("unknown camera '{c}' (cameras: agentview, wrist)")));
        }
        let task = find_task(task_id, suite, embodiment)?;
        let data = data()?;
        let (scene, states) = libero_core::run::load(&data, &task, size)
            .map_err(|e| if e.kind() == libero_core::error::ErrorKind::Scene { bad(&e) } else { broken(&e) })?;
        let env = SimEnv::new(Arc::new(scene));
        let renderer = if cameras.is_empty() { None } else { Some(Renderer::new(&env, size).map_err(broken)?) };
        let tracker = if tracks { Some(Tracker::new(&env, size).map_err(broken)?) } else { None };
        Ok(Episode { task, states, env, renderer, cameras, size, tracker, started: None, frame: Frame::default() })
    }

    /// What the cameras see now.
    fn capture(renderer: &mut Option<Renderer>, cameras: &[String], env: &mut SimEnv) -> Result<Frame> {
        let Some(r) = renderer.as_mut() else { return Ok(Frame::default()) };
        let captures =
            cameras.iter().map(|c| Ok((c.clone(), r.capture(env, c).map_err(broken)?))).collect::<Result<_>>()?;
        Ok(Frame(Arc::new(captures)))
    }

    /// Camera `name` of `frame`, as MuJoCo renders it (robosuite's images, bottom row first).
    pub(crate) fn draw(&mut self, frame: &Frame, name: &str) -> Result<Vec<u8>> {
        let (_, capture) =
            frame.0.iter().find(|(c, _)| c == name).ok_or_else(|| bad(format!("no camera '{name}' here")))?;
        let r = self.renderer.as_mut().ok_or_else(|| bad("this environment renders no camera"))?;
        Ok(r.draw(capture).map_err(broken)?.to_bottom_up())
    }

    /// Every camera of the last observation, drawn (for callers that read them all).
    pub(crate) fn images(&mut self) -> Result<Vec<(&'static str, Vec<u8>)>> {
        let frame = self.frame.clone();
        let mut images = Vec::new();
        for view in View::ALL {
            if frame.0.iter().any(|(c, _)| c == view.name()) {
                images.push((view.libero_key(), self.draw(&frame, view.name())?));
            }
        }
        Ok(images)
    }

    fn observation(&self) -> Result<Obs> {
        let mut obs = Obs::default();
        let p = self.env.proprio();
        let xyzw = |q: [f64; 4]| vec![q[1], q[2], q[3], q[0]];
        let v = &mut obs.vectors;
        v.push(("robot0_joint_pos".into(), p.joint_pos.clone()));
        v.push(("robot0_joint_vel".into(), p.joint_vel.clone()));
        v.push(("robot0_gripper_qpos".into(), p.gripper_qpos.clone()));
        v.push(("robot0_gripper_qvel".into(), p.gripper_qvel.clone()));
        v.push(("robot0_eef_pos".into(), p.eef_pos.to_vec()));
        v.push(("robot0_eef_quat".into(), xyzw(p.eef_quat)));
        v.push(("robot0_joint_pos_cos".into(), p.joint_pos.iter().map(|q| q.cos()).collect()));
        v.push(("robot0_joint_pos_sin".into(), p.joint_pos.iter().map(|q| q.sin()).collect()));
        // robosuite's concatenation, in its key order.
        let proprio = [
            "robot0_joint_pos",
            "robot0_joint_pos_cos",
            "robot0_joint_pos_sin",
            "robot0_joint_vel",
            "robot0_eef_pos",
            "robot0_eef_quat",
            "robot0_gripper_qpos",
            "robot0_gripper_qvel",
        ]
        .iter()
        .flat_map(|k| v.iter().find(|(n, _)| n == k).map(|(_, x)| x.clone()).unwrap_or_default())
        .collect();
        v.push(("robot0_proprio-state".into(), proprio));
        let cs = &self.env.compiled;
        let data = self.env.data();
        let mut object_state = Vec::new();
        for (o, ix) in cs.scene.objects.iter().zip(&cs.index.objects).filter(|(o, _)| !o.is_fixture) {
            let q = data.xquat()[ix.body];
            let q = [q[0], q[1], q[2], q[3]];
            let pos = data.xpos()[ix.body].to_vec();
            let (rel_pos, rel_quat) = in_gripper_frame(p.eef_pos, p.eef_quat, [pos[0], pos[1], pos[2]], q);
            // LIBERO's `_create_obj_sensors`, in its order: pos, quat, to_eef_pos, to_eef_quat.
            for (suffix, value) in [
                ("pos", pos),
                ("quat", xyzw(q)),
                ("to_robot0_eef_pos", rel_pos.to_vec()),
                ("to_robot0_eef_quat", xyzw(rel_quat)),
            ] {
                object_state.extend(&value);
                v.push((format!("{}_{suffix}", o.name), value));
            }
        }
        v.push(("object-state".into(), object_state));
        if let Some(t) = &self.tracker {
            let tracks = t.observe(&self.env).map_err(broken)?;
            obs.tracks = Some(serde_json::to_string(&tracks).map_err(broken)?);
        }
        Ok(obs)
    }

    pub(crate) fn start(&mut self, init: usize, state: Option<Vec<f64>>, seed: u64, variant: usize) -> Result<Obs> {
        let given;
        let (states, init) = match state {
            Some(row) => {
                if row.len() != self.states.cols {
                    return Err(bad(format!(
                        "set_init_state: a state of {} numbers, but this task's states have {} ([time, qpos, qvel])",
                        row.len(),
                        self.states.cols
                    )));
                }
                given = InitStates::from_rows(&self.states.file, &[row]);
                (&given, 0)
            }
            None => (&self.states, init),
        };
        if init >= states.rows {
            return Err(bad(format!("init state {init} does not exist (the task has {})", states.rows)));
        }
        let how = Start { init, variant, stream: seed, ..Start::default() };
        let started = libero_core::run::start(&mut self.env, states, &self.task, &how)
            .map_err(|e| if e.kind() == libero_core::error::ErrorKind::Data { broken(&e) } else { bad(&e) })?;
        if let Some(r) = self.renderer.as_mut() {
            r.set_agentview_noise(started.agentview_noise);
        }
        if let Some(t) = self.tracker.as_mut() {
            t.anchor_grid(&self.env).map_err(broken)?;
        }
        self.started = Some(started);
        self.frame = Self::capture(&mut self.renderer, &self.cameras, &mut self.env)?;
        self.observation()
    }

    pub(crate) fn step(&mut self, action: &[f64]) -> Result<(Obs, bool)> {
        if self.started.is_none() {
            return Err(bad("step before the episode started: call reset (or set_init_state) first"));
        }
        let (renderer, cameras) = (&mut self.renderer, &self.cameras);
        let mut frame = None;
        let stepped = self.env.step(action, |e| frame = Some(Self::capture(renderer, cameras, e)));
        match stepped {
            Err(e @ (EnvError::ActionDim(_) | EnvError::ActionNotFinite(_))) => return Err(bad(e)),
            Err(e) => return Err(broken(e)),
            Ok(()) => {}
        }
        self.frame = frame.expect("every step has an observation substep")?;
        Ok((self.observation()?, self.success()))
    }

    pub(crate) fn success(&self) -> bool {
        let cs = &self.env.compiled;
        predicates::State { cs, data: self.env.data() }.all(&cs.scene.problem.goal)
    }
}
