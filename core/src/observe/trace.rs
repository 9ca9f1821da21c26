//! A JSON line of `rollout --trace`: the step's action, the robot's end effector and joints,
//! every movable object's pose, and whether the goal holds.

use serde_json::{Value, json};

use crate::sim::Env;
use crate::sim::predicates;

pub fn trace_line(env: &Env, step: u32, action: Option<&[f64; 7]>) -> Value {
    let cs = &env.compiled;
    let p = env.proprio();
    let data = env.data();
    let objects: serde_json::Map<String, Value> = cs
        .scene
        .objects
        .iter()
        .zip(&cs.index.objects)
        .filter(|(o, _)| !o.is_fixture)
        .map(|(o, ix)| (o.name.clone(), json!({"pos": data.xpos()[ix.body], "quat": data.xquat()[ix.body]})))
        .collect();
    let success = predicates::State { cs, data }.all(&cs.scene.problem.goal);
    json!({
        "step": step,
        "action": action,
        "eef_pos": p.eef_pos,
        "eef_quat": p.eef_quat,
        "joint_pos": p.joint_pos,
        "gripper_qpos": p.gripper_qpos,
        "objects": objects,
        "success": success,
    })
}
