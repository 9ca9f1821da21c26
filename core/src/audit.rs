//! The perturbation-efficacy audit: whether a variant task changes what its family claims
//! against its base task, and nothing it should not. LIBERO-PRO's language perturbation was found
//! to change nothing (LIBERO-PRO#27) and LIBERO-Plus's task names leak their perturbation into
//! the task text, which moves a policy by 8 points (LIBERO-plus#65); both are what this catches.
//!
//! Both tasks start from init state 0 on the same random stream (so fixtures are placed alike)
//! and are compared on what a policy is given: the agentview image (a camera, light, background
//! or noise variant must bring its PSNR against the base's below [`IMAGE_CHANGED_DB`]), the arm
//! joints (robot init), the objects' poses (layout, position, swap) or set (object, distractor),
//! and the prompt, both texts a policy may be prompted with (`Prompt::Bddl` and `Prompt::Libero`):
//! only a language or task variant may change them, and no prompt may carry a task name's
//! perturbation suffix.

use std::sync::Arc;

use libero_interface::RgbImage;

use crate::data::DataRoot;
use crate::observe::camera::Renderer;
use crate::run::start::{Start, Started, load, start};
use crate::sim::Env;
use crate::task::{Registry, Task, plus};
use crate::verify::psnr;

/// Below this agentview PSNR against the base, an image has changed.
pub const IMAGE_CHANGED_DB: f64 = 35.0;
/// Beyond this (radians), an arm joint has moved.
pub const JOINTS_CHANGED_RAD: f64 = 1e-3;
/// Beyond this (metres), an object has moved.
pub const OBJECTS_MOVED_M: f64 = 1e-3;
/// Image size the audit renders at.
const SIZE: usize = 128;

/// What a variant family claims to change.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Claim {
    /// Camera, light, background, sensor noise.
    Image,
    /// LIBERO-Plus's robot initial state.
    Joints,
    /// Layout, position, swap: where objects start.
    ObjectPoses,
    /// Object replacement, distractors: which objects there are.
    Objects,
    /// Paraphrases.
    Prompt,
    /// A new goal (LIBERO-PRO's Task): its instruction and goal change.
    Goal,
}

impl Claim {
    /// The claim of `task`'s family, `None` for a task that varies nothing (LIBERO's own).
    pub fn of(task: &Task) -> Option<Claim> {
        if task.suite == "plus" {
            let name = task.id.rsplit('/').next().unwrap_or_default();
            let n = plus::Name::parse(name).ok()?;
            return Some(match n.dimension() {
                plus::Dimension::Camera | plus::Dimension::Light | plus::Dimension::Background => Claim::Image,
                plus::Dimension::Noise => Claim::Image,
                plus::Dimension::Robot => Claim::Joints,
                plus::Dimension::Language => Claim::Prompt,
                plus::Dimension::Layout => Claim::ObjectPoses,
            });
        }
        match task.category.as_deref().or(task.dimension.as_deref())? {
            "Camera" => Some(Claim::Image),
            "RobotInit" => Some(Claim::Joints),
            "Position" | "Position shift" | "Swap" => Some(Claim::ObjectPoses),
            "Object" | "Distractor" | "Trigger" => Some(Claim::Objects),
            "Semantic" | "Language" => Some(Claim::Prompt),
            "Task" => Some(Claim::Goal),
            _ => None,
        }
    }

    pub fn describe(self) -> &'static str {
        match self {
            Claim::Image => "the image",
            Claim::Joints => "the arm's start",
            Claim::ObjectPoses => "where objects start",
            Claim::Objects => "the scene's objects",
            Claim::Prompt => "the prompt",
            Claim::Goal => "the goal",
        }
    }
}

/// The LIBERO task `task` perturbs, as a task id (`libero_goal/put_the_bowl_on_the_plate`), for
/// a LIBERO-PRO or LIBERO-Plus variant; `None` for LIBERO's own tasks and suite files' tasks.
pub fn base_id(task: &Task) -> Option<String> {
    if task.suite == "plus" {
        let name = task.id.rsplit('/').next()?;
        return Some(format!("{}/{}", task.base_suite, plus::Name::parse(name).ok()?.base));
    }
    if task.suite == task.base_suite || !task.id.contains('/') {
        return None;
    }
    let stem = task.bddl.file_stem()?.to_string_lossy().into_owned();
    Some(format!("{}/{}", task.base_suite, stem))
}

/// A LIBERO task name without robosuite's scene prefix (`KITCHEN_SCENE3_`, `FLOOR_SCENE1_`).
fn without_scene(name: &str) -> &str {
    match name.find("SCENE") {
        Some(at) if name[..at].chars().all(|c| c.is_ascii_uppercase() || c == '_') => {
            let rest = &name[at + "SCENE".len()..];
            let digits = rest.chars().take_while(char::is_ascii_digit).count();
            rest[digits..].strip_prefix('_').unwrap_or(name)
        }
        _ => name,
    }
}

/// The base task of `task` in `registry`: [`base_id`], or else the task of the base suite with
/// the same name once scene prefixes are left out (LIBERO-PRO's distractor suites put their
/// tasks in other scenes: `libero_goal_with_mug/MAIN_TABLE_SCENE1_put_the_bowl_on_the_stove`).
pub fn base_of(registry: &Registry, task: &Task) -> Result<Task, String> {
    let id = base_id(task).ok_or_else(|| format!("{} perturbs no LIBERO task", task.id))?;
    if let Ok(t) = registry.task(&id) {
        return Ok(t);
    }
    let (suite, name) = id.split_once('/').expect("base ids are SUITE/NAME");
    let tasks = registry.tasks(suite).map_err(|e| e.to_string())?;
    tasks
        .into_iter()
        .find(|t| t.id.rsplit('/').next().is_some_and(|n| without_scene(n) == without_scene(name)))
        .ok_or_else(|| format!("no task of {suite} is named like {name}, even without scene prefixes"))
}

/// What a variant changes against its base.
#[derive(Debug, Clone, PartialEq)]
pub struct Changes {
    /// Agentview PSNR against the base's (100 for identical images).
    pub image_db: f64,
    /// Largest arm-joint difference, radians.
    pub joints_rad: f64,
    /// Largest start-position difference of an object both scenes have, metres.
    pub objects_m: f64,
    /// Objects (`name - category`) one scene has and the other not.
    pub objects_differ: Vec<String>,
    /// The BDDL prompt and LIBERO's `task.language`, where they differ from the base's.
    pub prompt: Option<String>,
    pub libero_prompt: Option<String>,
    /// Whether the prompts that differ differ only in letter case.
    pub case_only: bool,
    /// The goal, where it differs.
    pub goal: Option<String>,
}

/// The audit of one variant.
#[derive(Debug, Clone, PartialEq)]
pub struct Audit {
    pub claim: Claim,
    pub changes: Changes,
    /// Empty when the variant changes what it claims and nothing it should not.
    pub problems: Vec<String>,
}

/// Text of a task name's perturbation suffix, which no prompt may carry.
const LEAKS: [&str; 8] = ["_view_", "initstate", "_noise_", "_light_", "_table_", "_tb_", "_add_", "_language_"];

fn started(data: &DataRoot, task: &Task) -> Result<(Env, Started, RgbImage), String> {
    let (scene, states) = load(data, task, SIZE).map_err(|e| e.to_string())?;
    let mut env = Env::new(Arc::new(scene));
    let s = start(&mut env, &states, task, &Start::default()).map_err(|e| e.to_string())?;
    let mut renderer = Renderer::new(&env, SIZE).map_err(|e| e.to_string())?;
    renderer.set_agentview_noise(s.agentview_noise);
    let image = renderer.render(&mut env, "agentview").map_err(|e| e.to_string())?;
    Ok((env, s, image))
}

fn objects(env: &Env) -> Vec<(String, String, [f64; 3])> {
    let cs = &env.compiled;
    cs.scene
        .objects
        .iter()
        .zip(&cs.index.objects)
        .map(|(o, ix)| (o.name.clone(), o.category.clone(), env.data().xpos()[ix.body]))
        .collect()
}

/// Audits `variant` against `base`, both started from init state 0.
pub fn audit(data: &DataRoot, variant: &Task, base: &Task, claim: Claim) -> Result<Audit, String> {
    let (venv, vs, vimage) = started(data, variant)?;
    let (benv, bs, bimage) = started(data, base)?;
    let (vp, bp) = (venv.proprio(), benv.proprio());
    let joints_rad = vp.joint_pos.iter().zip(&bp.joint_pos).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    let (vo, bo) = (objects(&venv), objects(&benv));
    let mut objects_m: f64 = 0.0;
    let mut objects_differ = Vec::new();
    for (name, cat, p) in &vo {
        match bo.iter().find(|(n, c, _)| n == name && c == cat) {
            Some((_, _, q)) => objects_m = objects_m.max((0..3).map(|i| (p[i] - q[i]).powi(2)).sum::<f64>().sqrt()),
            None => objects_differ.push(format!("+{name} - {cat}")),
        }
    }
    for (name, cat, _) in &bo {
        if !vo.iter().any(|(n, c, _)| n == name && c == cat) {
            objects_differ.push(format!("-{name} - {cat}"));
        }
    }
    let differs = |a: &str, b: &str| (a != b).then(|| a.to_string());
    let goal_of = |e: &Env| e.scene().problem.goal.iter().map(|a| a.to_string()).collect::<Vec<_>>().join(" ");
    let changes = Changes {
        image_db: psnr(&vimage, &bimage),
        joints_rad,
        objects_m,
        objects_differ,
        prompt: differs(&vs.info.instruction, &bs.info.instruction),
        libero_prompt: differs(&vs.info.libero_language, &bs.info.libero_language),
        case_only: vs.info.instruction.to_lowercase() == bs.info.instruction.to_lowercase()
            && vs.info.libero_language.to_lowercase() == bs.info.libero_language.to_lowercase(),
        goal: differs(&goal_of(&venv), &goal_of(&benv)),
    };
    // A variant with init states of its own (LIBERO-PRO's) starts its arm and objects from
    // another recording, so only one that shares its base's file is held to the same start.
    let same_start = variant.init_states == base.init_states;
    let problems = problems(claim, &changes, same_start, &[&vs.info.instruction, &vs.info.libero_language]);
    Ok(Audit { claim, changes, problems })
}

/// What is wrong with `changes` for a variant claiming `claim` (empty if nothing); with
/// `same_start` (the variant loads its base's init states) the arm and the objects must also
/// start where the base's do unless the claim moves them.
pub fn problems(claim: Claim, c: &Changes, same_start: bool, prompts: &[&str]) -> Vec<String> {
    let mut out = Vec::new();
    let changed = match claim {
        Claim::Image => c.image_db < IMAGE_CHANGED_DB,
        Claim::Joints => c.joints_rad > JOINTS_CHANGED_RAD,
        Claim::ObjectPoses => c.objects_m > OBJECTS_MOVED_M || !c.objects_differ.is_empty(),
        Claim::Objects => !c.objects_differ.is_empty(),
        Claim::Prompt => c.prompt.is_some() || c.libero_prompt.is_some(),
        Claim::Goal => c.goal.is_some(),
    };
    if !changed {
        out.push(format!(
            "no-op: does not change {} (image {:.1} dB, joints {:.4} rad, objects {:.4} m{})",
            claim.describe(),
            c.image_db,
            c.joints_rad,
            c.objects_m,
            if c.objects_differ.is_empty() { "" } else { ", objects differ" }
        ));
    }
    if !matches!(claim, Claim::Prompt | Claim::Goal) {
        for (which, p) in [("BDDL", &c.prompt), ("LIBERO", &c.libero_prompt)] {
            if let Some(p) = p {
                let case = if c.case_only { " only in letter case" } else { "" };
                out.push(format!("leak: its {which} prompt differs from the base's{case}: \"{p}\""));
            }
        }
    }
    if same_start
        && matches!(claim, Claim::Image | Claim::Prompt)
        && (c.objects_m > OBJECTS_MOVED_M || !c.objects_differ.is_empty())
    {
        out.push(format!("side effect: objects differ from the base's ({:.4} m)", c.objects_m));
    }
    if same_start && claim != Claim::Joints && c.joints_rad > JOINTS_CHANGED_RAD {
        out.push(format!("side effect: the arm starts elsewhere ({:.4} rad)", c.joints_rad));
    }
    for p in prompts {
        if let Some(l) = LEAKS.iter().find(|l| p.contains(**l)) {
            out.push(format!("leak: the prompt \"{p}\" carries `{l}`"));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unchanged() -> Changes {
        Changes {
            image_db: 100.0,
            joints_rad: 0.0,
            objects_m: 0.0,
            objects_differ: vec![],
            prompt: None,
            libero_prompt: None,
            case_only: false,
            goal: None,
        }
    }

    #[test]
    fn scene_prefixes_are_left_out_of_names() {
        assert_eq!(without_scene("MAIN_TABLE_SCENE1_put_the_bowl_on_the_stove"), "put_the_bowl_on_the_stove");
        assert_eq!(without_scene("KITCHEN_SCENE10_close_the_top_drawer"), "close_the_top_drawer");
        assert_eq!(without_scene("put_the_bowl_on_the_stove"), "put_the_bowl_on_the_stove");
    }

    #[test]
    fn a_variant_must_change_its_claim_and_leave_the_prompt_alone() {
        assert_eq!(
            problems(Claim::Image, &Changes { image_db: 22.0, ..unchanged() }, true, &["put the bowl"]),
            Vec::<String>::new()
        );
        let noop = problems(Claim::Prompt, &unchanged(), true, &["put the bowl"]);
        assert!(noop.len() == 1 && noop[0].starts_with("no-op: does not change the prompt"), "{noop:?}");
        let leak = problems(
            Claim::Image,
            &Changes { image_db: 20.0, prompt: Some("put the bowl view 0 0 100".into()), ..unchanged() },
            true,
            &["put the bowl_view_0_0_100_0_0_initstate_0"],
        );
        assert_eq!(leak.len(), 2, "{leak:?}");
        assert!(leak[0].starts_with("leak: its BDDL prompt differs") && leak[1].contains("`_view_`"));
        let moved = problems(Claim::Joints, &Changes { joints_rad: 0.3, objects_m: 0.2, ..unchanged() }, true, &["x"]);
        assert!(moved.is_empty(), "objects may move with the arm's start: {moved:?}");
        // A camera variant on the base's init states must not move the arm; on its own it may.
        let arm = Changes { image_db: 20.0, joints_rad: 0.03, ..unchanged() };
        assert_eq!(problems(Claim::Image, &arm, true, &["x"]).len(), 1);
        assert!(problems(Claim::Image, &arm, false, &["x"]).is_empty());
    }
}
