//! LIBERO-PRO 2.0 (the public repository `LIBERO-Pro-Team/LIBERO-Pro2.0`): perturbation cases on
//! LIBERO's 40 base tasks of libero_10, libero_spatial, libero_object and libero_goal, as the
//! suite `pro2`, task ids `pro2/SUITE/CASE/TASK` (`pro2/libero_goal/D17/put_the_bowl_on_the_plate`).
//!
//! Its files carry no licence and are on no registry, so none ship here. Without a checkout the
//! suite is the 40 base tasks × its live case families ([`cases::ours`]: BASE, S01–S22, D01–D18,
//! D20, D21), each family a spec of ours written from its documented facts (marked `ours`); with
//! `LIBERO_PRO2_ROOT` naming a checkout at [`manifest::PINNED_COMMIT`], its manifest's exact
//! instances (marked `release`), each BDDL checked against the manifest's sha256 before it runs.
//! Every task's step cap is the manifest's 300, after LIBERO's 10 settling steps.

pub mod cases;
pub mod manifest;
pub mod release;

use std::path::{Path, PathBuf};

use serde::Serialize;

pub use cases::{CASES, Case, CaseKind};
pub use manifest::{Manifest, ManifestError};

use crate::run::perturb::{Effect, Perturbation, Placement, Trigger};
use crate::task::variation::Prop;
use crate::task::{EpisodeVariation, SceneVariation, Task};

/// The environment variable naming a checkout.
pub const ROOT_ENV: &str = "LIBERO_PRO2_ROOT";
/// The base suites, in the manifest's order.
pub const BASE_SUITES: [&str; 4] = ["libero_10", "libero_spatial", "libero_object", "libero_goal"];
/// The step cap of every instance of the pinned manifest.
pub const MAX_STEPS: u32 = 300;

/// Where a task's instance comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Source {
    /// Our own spec of the case family, written from its documented facts.
    Ours,
    /// The checkout's released instance.
    Release,
}

/// What `tasks --json` says of a LIBERO-PRO 2.0 task.
#[derive(Debug, Clone, Serialize)]
pub struct CaseInfo {
    pub case_id: String,
    pub case_kind: CaseKind,
    pub mechanism: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trigger: Option<String>,
    pub instance: Source,
    /// The manifest's sha256 of a released instance's BDDL.
    #[serde(skip)]
    pub bddl_sha256: Option<String>,
}

impl CaseInfo {
    fn of(case: &Case, instance: Source) -> CaseInfo {
        CaseInfo {
            case_id: case.id.to_string(),
            case_kind: case.kind,
            mechanism: case.mechanism.to_string(),
            trigger: case.trigger.map(str::to_string),
            instance,
            bddl_sha256: None,
        }
    }
}

/// The default event window's length (`EVENT_END - EVENT_START`, 72 - 48: its runtime's
/// `event_duration_steps`), counted from the trigger.
const EVENT_STEPS: u32 = 24;
/// `task_phase`: the end effector within this of anything the goal names (`trigger_distance_m`).
const TASK_PHASE: Trigger = Trigger::Near { distance: 0.15 };

/// Our spec of a case family whose mechanism the runtime has, with its runtime's values (one
/// case may be two perturbations: D09 dims the lights for good and darkens images for its
/// window; S16 widens the camera's view and shifts its images; what a case changes before
/// compiling is [`scene`]'s). Empty where the mechanism is not built (its asset replacements and
/// distractor instances, S06 and S11; the support texture, S22) or is all in [`scene`] (S07–S09).
pub fn ours(case: &Case) -> Vec<Perturbation> {
    use crate::task::goal::Role::*;
    use Effect::*;
    let p = |trigger, window, effect| Perturbation { case: case.id.to_string(), trigger, window, effect };
    let reset = |effect| p(Trigger::Reset, 0, effect);
    let phase = |window, effect| p(TASK_PHASE, window, effect);
    let agentview = |offset, fovy| Camera { camera: "agentview".into(), offset, fovy };
    let moved = |object, offset, yaw, drop| Move { object, offset, yaw, drop };
    let transport = |lift, slide, any| Trigger::Transport { lift, slide, distance: 0.18, any, of: None };
    let put = |at| Place { prop: format!("perturbation_{}_0", case.id.to_lowercase()), at };
    match case.id {
        "S01" => vec![reset(moved(Object, [0.075, 0.045], 0.32, false))],
        "S02" => vec![reset(moved(Object, [0.075, 0.045], -0.24, false))],
        "S04" => vec![reset(Swap { a: Object, b: Distractor })],
        "S13" => vec![reset(Recolor { objects: GoalEntities, rgb: [0.18, 0.72, 0.38] })],
        "S14" => vec![reset(Palette { lights: 0.64 })],
        "S15" => vec![reset(agentview([0.045, -0.035, 0.025], 1.0))],
        "S16" => vec![reset(agentview([0.0; 3], 1.12)), reset(Shift { divisor: 20 })],
        "S17" => vec![reset(ArmOffset { offset: vec![0.035, -0.025, 0.02, 0.0, 0.0, 0.0, 0.0] })],
        "S18" => vec![reset(Calibration { offset: [0.006, -0.004, 0.003] })],
        "S19" => vec![reset(Degrade { gain: 0.82, sigma: 12.0 })],
        "S20" => vec![reset(Delay { observation: 1, action: 1 })],
        // Its runtime's S21 takes the instance's paraphrase; its example instances read so.
        "S21" => vec![reset(Restate { instruction: "please {instruction}".to_string() })],
        "D01" => vec![p(
            Trigger::Approach { distance: 0.12, of: None },
            EVENT_STEPS,
            moved(Object, [0.075, 0.035], 0.28, false),
        )],
        "D02" => {
            vec![p(Trigger::Preplace { distance: 0.16 }, EVENT_STEPS, moved(Receiver, [-0.06, 0.045], -0.24, false))]
        }
        "D06" => vec![phase(EVENT_STEPS, moved(Distractor, [0.07, -0.055], 0.0, false))],
        "D07" => vec![phase(0, agentview([0.025, -0.018, 0.012], 1.0))],
        "D08" => vec![phase(EVENT_STEPS, Blackout)],
        "D09" => vec![phase(0, Lights { factor: 0.48 }), phase(EVENT_STEPS, Exposure { gain: 0.45 })],
        "D10" => vec![phase(EVENT_STEPS, FreezeFrames)],
        "D11" => vec![phase(EVENT_STEPS, FreezeState)],
        "D12" => vec![phase(EVENT_STEPS, Delay { observation: 2, action: 0 })],
        "D13" => vec![phase(EVENT_STEPS, HoldArm)],
        "D14" => vec![phase(EVENT_STEPS, RepeatCommand)],
        // `chunk_size` 4, `stale_chunk_steps` as many.
        "D15" => vec![p(transport(0.025, 0.05, true), 4, StaleChunk { chunk: 4 })],
        "D16" => vec![phase(6, Takeover { action: [0.12, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0] })],
        "D17" => vec![p(Trigger::GraspAttempt { distance: 0.12, of: None }, 40, Gripper { command: -1.0 })],
        "D18" => vec![p(transport(0.04, 0.06, false), EVENT_STEPS, moved(Object, [-0.055, 0.035], 0.0, true))],
        "D21" => vec![phase(0, Restate { instruction: "Please continue: {instruction}".to_string() })],
        "S03" => vec![reset(put(Placement::Under { of: Receiver, raise: 0.05 }))],
        "S05" => vec![reset(put(Placement::Across { fraction: 0.58, aside: 0.035 }))],
        "S10" => vec![reset(put(Placement::Beside { of: Receiver, offset: [0.16, -0.12, 0.03] }))],
        "S12" => vec![reset(put(Placement::InView { of: Object, fraction: 0.62 }))],
        "D03" => vec![p(
            Trigger::Preplace { distance: 0.16 },
            0,
            put(Placement::Beside { of: Destination, offset: [0.0, 0.0, 0.025] }),
        )],
        "D04" => vec![phase(EVENT_STEPS, put(Placement::InView { of: Object, fraction: 0.62 }))],
        "D05" => vec![p(transport(0.025, 0.05, false), 0, put(Placement::Across { fraction: 0.62, aside: 0.025 }))],
        "D20" => vec![p(Trigger::PartialGoal { from: 48 }, EVENT_STEPS, Regress)],
        _ => vec![],
    }
}

/// What a case's spec changes in the scene before it is compiled: the bodies it places
/// (`CASE_ASSETS`: LIBERO-PRO 2.0's generated assets are one box each, copied here by size and
/// colour — occlusion screen, barrier panel, support riser; its YCB foam brick stands in as a
/// box of its catalogue's size, 74.5 × 90.5 × 54.2 mm, not its mesh) and the geometry it scales
/// (`apply_precompile_geometry`).
pub fn scene(case: &Case) -> Vec<SceneVariation> {
    use crate::task::goal::Role::*;
    let slate = [0.32, 0.42, 0.52, 1.0];
    let prop = |half_size, lift, rgba, collides| Prop {
        name: format!("perturbation_{}_0", case.id.to_lowercase()),
        half_size,
        lift,
        rgba,
        collides,
    };
    let screen = || prop([0.06, 0.003, 0.08], 0.08, slate, false);
    let barrier = || prop([0.08, 0.008, 0.1], 0.1, slate, true);
    let brick = || prop([0.0373, 0.0452, 0.0271], 0.0083, [0.78, 0.16, 0.12, 1.0], true);
    let scale = |object, factors, sites| SceneVariation::Scale { object, factors, sites };
    let one = match case.id {
        "S07" => return vec![scale(Receiver, [1.0, 0.64, 1.2], false)],
        "S08" => return vec![scale(Object, [1.35, 0.72, 1.0], false)],
        "S09" => return vec![scale(Object, [1.12; 3], false), scale(Receiver, [0.9; 3], true)],
        "S03" => prop([0.1, 0.1, 0.025], 0.025, slate, true),
        "S05" | "D05" => barrier(),
        "S10" | "D03" => brick(),
        "S12" | "D04" => screen(),
        _ => return vec![],
    };
    vec![SceneVariation::Props { props: vec![one] }]
}

/// The checkout `LIBERO_PRO2_ROOT` names, if set.
pub fn root() -> Option<PathBuf> {
    std::env::var_os(ROOT_ENV).filter(|v| !v.is_empty()).map(PathBuf::from)
}

fn task(base: &Task, suite: &str, info: CaseInfo, bddl: PathBuf, max_steps: u32) -> Task {
    let name = base.id.rsplit('/').next().unwrap_or_default();
    Task {
        id: format!("pro2/{suite}/{}/{name}", info.case_id),
        suite: "pro2".to_string(),
        category: Some(info.case_kind.name().to_string()),
        dimension: (info.case_kind != CaseKind::Base).then(|| info.mechanism.clone()),
        level: None,
        published: None,
        bddl,
        max_steps,
        case: Some(info),
        ..base.clone()
    }
}

/// The suite's tasks: with a checkout at `root` its manifest's instances, else ours. `base(suite)`
/// gives a LIBERO suite's tasks in LIBERO's order.
pub fn tasks(root: Option<&Path>, base: impl Fn(&str) -> Vec<Task>) -> Result<Vec<Task>, ManifestError> {
    let Some(root) = root else {
        let mut out = Vec::new();
        for suite in BASE_SUITES {
            for t in base(suite) {
                for case in cases::ours() {
                    let mut task = task(&t, suite, CaseInfo::of(case, Source::Ours), t.bddl.clone(), MAX_STEPS);
                    task.variations.extend(ours(case).into_iter().map(EpisodeVariation::Perturbation));
                    task.scene_variations.extend(scene(case));
                    out.push(task);
                }
            }
        }
        return Ok(out);
    };
    let manifest = Manifest::load(root)?;
    let bases: Vec<(&str, Vec<Task>)> = BASE_SUITES.iter().map(|s| (*s, base(s))).collect();
    let mut out = Vec::new();
    for e in &manifest.tasks {
        let Some(t) = bases.iter().find(|(s, _)| *s == e.suite).and_then(|(_, ts)| ts.get(e.base_task_id)) else {
            let message = format!("{}: no base task {} in {}", e.bddl_path, e.base_task_id, e.suite);
            return Err(ManifestError::Format(root.join("assets/task_manifest.json"), message));
        };
        let mut info = match cases::case(&e.case_id) {
            Some(case) => CaseInfo::of(case, Source::Release),
            None => {
                let message = format!("{}: unknown case '{}'", e.bddl_path, e.case_id);
                return Err(ManifestError::Format(root.join("assets/task_manifest.json"), message));
            }
        };
        info.bddl_sha256 = Some(e.bddl_sha256.clone());
        out.push(task(t, &e.suite, info, e.bddl_file(root), e.max_steps));
    }
    Ok(out)
}

/// Why a LIBERO-PRO 2.0 task cannot run yet, if it cannot: its BDDL is not the manifest's, or
/// its case needs a mechanism the perturbation runtime does not have yet.
pub fn missing(task: &Task, bddl_file: &Path) -> Vec<String> {
    let Some(info) = &task.case else { return vec![] };
    let mut missing = Vec::new();
    if let Some(sha) = &info.bddl_sha256
        && !manifest::sha256_matches(bddl_file, sha)
    {
        missing.push(format!(
            "the manifest's BDDL {} (its sha256 differs: {ROOT_ENV} is not at commit {})",
            bddl_file.display(),
            manifest::PINNED_COMMIT
        ));
    }
    let checkout = if info.instance == Source::Release { root() } else { None };
    let built = cases::case(&info.case_id).is_some_and(|c| release::runs(c, checkout.as_deref()));
    if info.case_kind != CaseKind::Base && !built {
        missing.push(if matches!(info.case_id.as_str(), "S06" | "S11") {
            // Its objects are the checkout's files (PRL, YCB), which no registry carries.
            format!(
                "LIBERO-PRO 2.0's own assets for {}: set {ROOT_ENV} to a checkout of LIBERO-Pro-Team/LIBERO-Pro2.0 at {}",
                info.case_id,
                manifest::PINNED_COMMIT
            )
        } else {
            format!(
                "LIBERO-PRO 2.0's {} runtime ({} {}), not built yet",
                info.case_id,
                info.case_kind.name(),
                info.mechanism
            )
        });
    }
    missing
}

/// A one-line refusal for an id of a case only a checkout lists (D19, deleted upstream), asked
/// for without one.
pub fn needs_checkout(id: &str, checkout: bool) -> Option<String> {
    let case = id.strip_prefix("pro2/")?.split('/').nth(1).and_then(cases::case)?;
    (case.deleted && !checkout).then(|| {
        format!(
            "task '{id}': {} is only in LIBERO-PRO 2.0's released manifest; set {ROOT_ENV} to a checkout of LIBERO-Pro-Team/LIBERO-Pro2.0 at {}",
            case.id,
            manifest::PINNED_COMMIT
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::Registry;

    fn libero(suite: &str) -> Vec<Task> {
        Registry::builtin().tasks(suite).unwrap()
    }

    /// The families the runtime runs.
    const BUILT: [&str; 39] = [
        "S01", "S02", "S03", "S04", "S05", "S07", "S08", "S09", "S10", "S12", "S13", "S14", "S15", "S16", "S17", "S18",
        "S19", "S20", "S21", "D01", "D02", "D03", "D04", "D05", "D06", "D07", "D08", "D09", "D10", "D11", "D12", "D13",
        "D14", "D15", "D16", "D17", "D18", "D20", "D21",
    ];

    #[test]
    fn without_a_checkout_every_live_family_is_on_every_base_task() {
        let tasks = tasks(None, libero).unwrap();
        assert_eq!(tasks.len(), 40 * 43);
        let t = tasks.iter().find(|t| t.id == "pro2/libero_goal/D17/put_the_bowl_on_the_plate").unwrap();
        let c = t.case.as_ref().unwrap();
        assert_eq!(
            (c.case_kind, c.trigger.as_deref(), c.instance),
            (CaseKind::Dynamic, Some("grasp_attempt"), Source::Ours)
        );
        assert_eq!((t.base_suite.as_str(), t.max_steps), ("libero_goal", MAX_STEPS));
        assert_eq!(t.bddl, PathBuf::from("bddl_files/libero_goal/put_the_bowl_on_the_plate.bddl"));
        assert!(!tasks.iter().any(|t| t.id.contains("/D19/")), "D19 was deleted upstream");
        let s22 = tasks.iter().find(|t| t.id == "pro2/libero_goal/S22/put_the_bowl_on_the_plate").unwrap();
        assert!(missing(s22, Path::new("unused"))[0].contains("S22 runtime"));
        let s06 = tasks.iter().find(|t| t.id == "pro2/libero_goal/S06/put_the_bowl_on_the_plate").unwrap();
        assert!(missing(s06, Path::new("unused"))[0].contains(ROOT_ENV), "its assets need the checkout");
        for case in BUILT {
            let t =
                tasks.iter().find(|t| t.id == format!("pro2/libero_goal/{case}/put_the_bowl_on_the_plate")).unwrap();
            assert!(missing(t, Path::new("unused")).is_empty(), "{case} runs on the runtime");
            assert!(t.variations.iter().all(|v| matches!(v, EpisodeVariation::Perturbation(p) if p.case == case)));
            assert!(
                t.variations.iter().all(|v| matches!(v, EpisodeVariation::Perturbation(p) if p.validate().is_ok()))
            );
        }
        let unbuilt = cases::ours().filter(|c| c.kind != CaseKind::Base && !BUILT.contains(&c.id));
        assert_eq!(unbuilt.map(|c| c.id).collect::<Vec<_>>(), ["S06", "S11", "S22"]);
        let base = tasks.iter().find(|t| t.id == "pro2/libero_10/BASE/LIVING_ROOM_SCENE2_put_both_the_alphabet_soup_and_the_tomato_sauce_in_the_basket");
        assert!(base.is_some_and(|b| missing(b, Path::new("unused")).is_empty() && b.dimension.is_none()));
        let why = needs_checkout("pro2/libero_goal/D19/put_the_bowl_on_the_plate", false).unwrap();
        assert!(needs_checkout("pro2/libero_goal/D19/put_the_bowl_on_the_plate", true).is_none());
        assert!(why.contains(ROOT_ENV) && !why.contains('\n'), "{why}");
    }

    /// A checkout in miniature: the manifest's format with three instances, their BDDLs (one
    /// edited after the manifest was written).
    #[test]
    fn a_checkout_gives_its_manifest_s_instances_each_bddl_checked() {
        let root = std::env::temp_dir().join(format!("pro2-checkout-{}", std::process::id()));
        let dir = root.join("assets/bddl/libero-pro2.0-1680-v1/libero_goal");
        std::fs::create_dir_all(&dir).unwrap();
        let bddl = "(define (problem LIBERO_Kitchen_Tabletop_Manipulation) (:domain robosuite) (:language Put the bowl on the plate) (:goal (And (On akita_black_bowl_1 plate_1))) (:perturbation_config (:case_id D19)))";
        let entry = |case: &str, kind: &str, body: &str, sha_of: &str| {
            let path = format!("bddl/libero-pro2.0-1680-v1/libero_goal/{case}__put_the_bowl_on_the_plate.bddl");
            std::fs::write(root.join("assets").join(&path), body).unwrap();
            let sha = format!("{:x}", <sha2::Sha256 as sha2::Digest>::digest(sha_of.as_bytes()));
            serde_json::json!({"suite": "libero_goal", "base_task_id": 8, "case_id": case, "case_kind": kind,
                "bddl_path": path, "bddl_sha256": sha, "max_steps": 300, "reset_stabilization_steps": 10})
        };
        let entries = vec![
            entry("BASE", "base", bddl, bddl),
            entry("D19", "dynamic", bddl, bddl),
            entry("S01", "static", "edited", bddl),
        ];
        let write = |version: &str, entries: &[serde_json::Value]| {
            let manifest =
                serde_json::json!({"manifest_version": version, "task_count": entries.len(), "tasks": entries});
            std::fs::write(root.join("assets/task_manifest.json"), manifest.to_string()).unwrap();
        };
        write(manifest::PINNED_VERSION, &entries);
        let tasks = tasks(Some(&root), libero).unwrap();
        let ids: Vec<&str> = tasks.iter().map(|t| t.id.as_str()).collect();
        assert_eq!(
            ids,
            [
                "pro2/libero_goal/BASE/put_the_bowl_on_the_plate",
                "pro2/libero_goal/D19/put_the_bowl_on_the_plate",
                "pro2/libero_goal/S01/put_the_bowl_on_the_plate"
            ]
        );
        assert!(
            tasks.iter().all(|t| t.case.as_ref().unwrap().instance == Source::Release && t.bddl.starts_with(&root))
        );
        assert!(missing(&tasks[0], &tasks[0].bddl).is_empty(), "the base instance runs");
        assert!(crate::task::bddl::parse_file(&tasks[1].bddl).is_ok(), "a :perturbation_config section parses");
        assert_eq!(tasks[1].libero_language(""), "put the bowl on the plate", "not the file name's `D19__`");
        let edited = missing(&tasks[2], &tasks[2].bddl);
        assert!(edited[0].contains("sha256 differs") && edited[0].contains(manifest::PINNED_COMMIT), "{edited:?}");
        write("libero-pro2.0-1706-v1", &entries);
        let err = super::tasks(Some(&root), libero).unwrap_err().to_string();
        assert!(err.contains("libero-pro2.0-1706-v1") && err.contains(manifest::PINNED_COMMIT), "{err}");
        std::fs::remove_dir_all(&root).unwrap();
    }
}
