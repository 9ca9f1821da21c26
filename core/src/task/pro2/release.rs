//! A released instance's `:perturbation_config` turned into perturbations: its active case's
//! spec ([`super::ours`], [`super::scene`]: its runtime's values) on the entities its entry names
//! and with the parameters it sets, as `NonPhysicalPerturbationRuntime` reads them (`targets`
//! and `references` per case; `offset_xy`, `value`, `chunk_size`, `stale_chunk_steps`,
//! `event_duration_steps`, `trigger_distance_m`).

use std::path::{Path, PathBuf};

use crate::run::perturb::{Effect, Perturbation, Placement, Trigger};
use crate::task::SceneVariation;
use crate::task::bddl::{PerturbationConfig, Problem};
use crate::task::goal::Role;

/// The configured targets that are scene entities (objects, fixtures, the table), in order.
fn entities(cfg: &PerturbationConfig, problem: &Problem) -> Vec<String> {
    let known = |n: &str| n == "main_table" || problem.objects.iter().chain(&problem.fixtures).any(|o| o.name == n);
    cfg.targets.iter().filter(|t| known(t)).cloned().collect()
}

/// The configured targets that are cameras (`agentview`, `robot0_eye_in_hand`); agentview
/// where it names none (`_offset_camera`).
fn cameras(cfg: &PerturbationConfig) -> Vec<String> {
    let named: Vec<String> =
        cfg.targets.iter().filter(|t| *t == "agentview" || t.ends_with("eye_in_hand")).cloned().collect();
    if named.is_empty() { vec!["agentview".into()] } else { named }
}

fn number(cfg: &PerturbationConfig, key: &str) -> Option<f64> {
    cfg.param(key)?.first()?.parse().ok()
}

/// The perturbations of the instance's active case (none for BASE or a case not built).
pub fn perturbations(cfg: &PerturbationConfig, problem: &Problem) -> Vec<Perturbation> {
    let Some(case) = super::cases::case(&cfg.case_id) else { return vec![] };
    let ents = entities(cfg, problem);
    let named = |i: usize| ents.get(i).map(|n| Role::Named(n.clone()));
    let first = named(0);
    let mut out = Vec::new();
    // S11's distractor beside its first target (`apply_static`); S06 changes only the model.
    if case.id == "S11"
        && let Some(f) = &first
    {
        let at = Placement::Beside { of: f.clone(), offset: [-0.11, 0.09, 0.025] };
        let effect = Effect::Place { prop: "perturbation_s11_0".into(), at };
        out.push(Perturbation { case: "S11".into(), trigger: Trigger::Reset, window: 0, effect });
    }
    for mut p in super::ours(case) {
        match (&mut p.effect, case.id) {
            (Effect::Move { object, offset, .. }, id) => {
                if let Some(f) = &first {
                    *object = f.clone();
                }
                let xy =
                    cfg.param("offset_xy").and_then(|v| v.iter().map(|x| x.parse().ok()).collect::<Option<Vec<f64>>>());
                match xy.as_deref() {
                    Some([x, y]) if id.starts_with('D') => *offset = [*x, *y],
                    // Across the rack's narrow axis (`_dynamic_pose_requested_delta`).
                    _ if id == "D02" && ents.first().is_some_and(|t| t == "wine_rack_1") => *offset = [0.0, 0.09],
                    _ => {}
                }
            }
            (Effect::Swap { a, b }, _) => {
                if let (Some(x), Some(y)) = (named(0), named(1)) {
                    (*a, *b) = (x, y);
                }
            }
            (Effect::Place { at: Placement::Under { of, .. } | Placement::InView { of, .. }, .. }, _) => {
                if let Some(f) = &first {
                    *of = f.clone();
                }
            }
            (Effect::Place { at: Placement::Beside { of, .. }, .. }, "S10") => {
                if let Some(r) = cfg.references.last().or(ents.last()) {
                    *of = Role::Named(r.clone());
                }
            }
            (Effect::Camera { .. }, _) => {
                for camera in cameras(cfg) {
                    let mut q = p.clone();
                    if let Effect::Camera { camera: c, .. } = &mut q.effect {
                        *c = camera;
                    }
                    out.push(q);
                }
                continue;
            }
            (Effect::Recolor { .. }, _) => {
                for e in &ents {
                    let mut q = p.clone();
                    if let Effect::Recolor { objects, .. } = &mut q.effect {
                        *objects = Role::Named(e.clone());
                    }
                    out.push(q);
                }
                continue;
            }
            (Effect::Restate { instruction }, "S21") => {
                if let Some(v) = cfg.param("value").and_then(|v| v.first()) {
                    *instruction = v.replace('_', " ").trim().to_string();
                }
            }
            (Effect::StaleChunk { chunk }, _) => {
                let size = number(cfg, "chunk_size").map_or(4, |v| (v as usize).clamp(1, 4));
                *chunk = size;
                p.window = number(cfg, "stale_chunk_steps").map_or(size as u32, |v| v.max(1.0) as u32);
            }
            _ => {}
        }
        match &mut p.trigger {
            Trigger::Approach { of, .. } | Trigger::GraspAttempt { of, .. } => *of = first.clone(),
            Trigger::Transport { of, any: false, .. } if case.id == "D18" => *of = first.clone(),
            Trigger::Near { distance } => *distance = number(cfg, "trigger_distance_m").unwrap_or(*distance),
            _ => {}
        }
        if p.window == super::EVENT_STEPS
            && let Some(d) = number(cfg, "event_duration_steps")
        {
            p.window = d.max(1.0) as u32;
        }
        out.push(p);
    }
    out
}

/// The checkout's perturbation assets (`asset_catalog.json`: id → MJCF file), where it has them.
pub fn asset(root: &Path, id: &str) -> Option<PathBuf> {
    #[derive(serde::Deserialize)]
    struct Catalog {
        assets: Vec<Entry>,
    }
    #[derive(serde::Deserialize)]
    struct Entry {
        id: String,
        path: String,
    }
    let dir = root.join(ASSETS);
    let catalog: Catalog = serde_json::from_str(&std::fs::read_to_string(dir.join("asset_catalog.json")).ok()?).ok()?;
    let entry = catalog.assets.into_iter().find(|a| a.id.eq_ignore_ascii_case(id))?;
    Some(dir.join(entry.path)).filter(|p| p.is_file())
}

/// Where a checkout keeps its perturbation assets.
const ASSETS: &str = "simulator-source/libero/libero/assets/perturbation_assets";

/// S06's and S11's model and scale: the entry's `asset_id` and `asset_scale`, else its suite's
/// (`build_execution_plan`).
fn replacement(cfg: &PerturbationConfig) -> Option<(String, f64)> {
    if let Some(id) = cfg.param("asset_id").and_then(|v| v.first()) {
        return Some((id.clone(), number(cfg, "asset_scale").unwrap_or(1.0)));
    }
    let (id, scale) = match cfg.source_suite.as_str() {
        "libero_10" => ("prl/plastic_glass", 0.65),
        "libero_goal" => ("prl/fuze_bottle", 0.72),
        "libero_object" => ("ycb/YcbTomatoSoupCan", 0.72),
        "libero_spatial" => ("prl/plastic_bowl", 0.30),
        _ => return None,
    };
    Some((id.to_string(), scale))
}

/// Whether a released instance of `case` runs: ours does, or it brings in the checkout's assets
/// (S06, S11) and `root` has them.
pub fn runs(case: &super::Case, root: Option<&Path>) -> bool {
    !super::ours(case).is_empty()
        || !super::scene(case).is_empty()
        || (matches!(case.id, "S06" | "S11")
            && root.is_some_and(|r| r.join(ASSETS).join("asset_catalog.json").is_file()))
}

/// What the instance's active case changes before compiling (its props, its checkout's assets;
/// S07–S09's geometry on the entities it names).
pub fn scene(cfg: &PerturbationConfig, problem: &Problem) -> Vec<SceneVariation> {
    let Some(case) = super::cases::case(&cfg.case_id) else { return vec![] };
    let ents = entities(cfg, problem);
    let root = super::root();
    let prop_name = format!("perturbation_{}_0", case.id.to_lowercase());
    let from_checkout = |id: &str, scale: f64, name: String, replace: bool| {
        root.as_deref().and_then(|r| asset(r, id)).map(|xml| SceneVariation::Asset { name, xml, scale, replace })
    };
    let scale = |name: &String, f: [f64; 3], sites| SceneVariation::Scale {
        object: Role::Named(name.clone()),
        factors: f,
        sites,
    };
    match case.id {
        "S07" => ents.iter().map(|e| scale(e, [1.0, 0.64, 1.2], false)).collect(),
        "S08" => ents.iter().map(|e| scale(e, [1.35, 0.72, 1.0], false)).collect(),
        "S09" => ents
            .iter()
            .enumerate()
            .map(|(i, e)| scale(e, if i == 0 { [1.12; 3] } else { [0.9; 3] }, i > 0 && i + 1 == ents.len()))
            .collect(),
        "S06" => replacement(cfg)
            .zip(ents.first())
            .and_then(|((id, scale), target)| from_checkout(&id, scale, target.clone(), true))
            .into_iter()
            .collect(),
        "S11" => {
            replacement(cfg).and_then(|(id, scale)| from_checkout(&id, scale, prop_name, false)).into_iter().collect()
        }
        // Its foam brick itself, where the checkout has it; else our box of its size.
        "S10" | "D03" => match from_checkout("ycb/YcbFoamBrick", 1.0, prop_name, false) {
            Some(brick) => vec![brick],
            None => super::scene(case),
        },
        _ => super::scene(case),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const BDDL: &str = "(define (problem LIBERO_Tabletop_Manipulation) (:domain robosuite)
      (:language Put the bowl on the plate)
      (:fixtures main_table - table) (:objects akita_black_bowl_1 - akita_black_bowl plate_1 - plate cream_cheese_1 - cream_cheese)
      (:init) (:goal (And (On akita_black_bowl_1 plate_1)))
      (:perturbation_config (:schema_version 4) (:source_suite libero_goal) (:active_cases ACTIVE) (:case_id ACTIVE)
        (:perturbations
          (S04 (:operator pose_transform) (:targets akita_black_bowl_1 cream_cheese_1) (:variant planar_object_position_swap))
          (S13 (:operator asset_or_appearance) (:targets akita_black_bowl_1 plate_1) (:variant color_texture_reflection_or_surface_state))
          (S09 (:operator geometry_variant) (:targets akita_black_bowl_1 plate_1) (:variant container_opening_clearance_and_pose_coupling))
          (S15 (:operator camera_transform) (:targets agentview robot0_eye_in_hand) (:variant fixed_extrinsics_or_cross_camera_calibration))
          (S21 (:operator state_or_language_event) (:targets task_instruction) (:variant semantic_paraphrase)
            (:params (:interaction_mode placement) (:source Put_the_bowl_on_the_plate) (:value please_Put_the_bowl_on_the_plate)))
          (D02 (:operator pose_transform) (:targets plate_1) (:trigger postgrasp_or_preplace) (:variant xy_yaw_update)
            (:params (:interaction_mode placement) (:offset_xy -0.05 0.04)))
          (D15 (:operator timing_or_action_fault) (:targets action_chunk replan) (:trigger state_change)
            (:params (:chunk_size 3) (:stale_chunk_steps 5)))
          (D17 (:operator state_or_language_event) (:targets plate_1 gripper) (:trigger grasp_attempt) (:variant grasp_failure_result)))))";

    fn config(active: &str) -> Problem {
        crate::task::bddl::parse_str(&BDDL.replace("ACTIVE", active), std::path::Path::new("x.bddl")).unwrap()
    }

    fn run(active: &str) -> Vec<Perturbation> {
        let p = config(active);
        perturbations(p.perturbation.as_ref().unwrap(), &p)
    }

    #[test]
    fn the_active_case_runs_on_its_entry_s_targets_and_parameters() {
        let p = config("S04");
        let cfg = p.perturbation.as_ref().unwrap();
        assert_eq!((cfg.case_id.as_str(), cfg.source_suite.as_str()), ("S04", "libero_goal"));
        assert_eq!(cfg.targets, ["akita_black_bowl_1", "cream_cheese_1"]);
        let named = |n: &str| Role::Named(n.into());
        assert_eq!(run("S04")[0].effect, Effect::Swap { a: named("akita_black_bowl_1"), b: named("cream_cheese_1") });
        let recolored: Vec<Effect> = run("S13").into_iter().map(|p| p.effect).collect();
        assert_eq!(recolored.len(), 2, "one per target");
        let cameras: Vec<String> = run("S15")
            .into_iter()
            .filter_map(|p| match p.effect {
                Effect::Camera { camera, .. } => Some(camera),
                _ => None,
            })
            .collect();
        assert_eq!(cameras, ["agentview", "robot0_eye_in_hand"]);
        assert_eq!(run("S21")[0].effect, Effect::Restate { instruction: "please Put the bowl on the plate".into() });
        let d02 = &run("D02")[0];
        assert!(
            matches!(&d02.effect, Effect::Move { object, offset, .. } if *object == named("plate_1") && *offset == [-0.05, 0.04])
        );
        let d15 = &run("D15")[0];
        assert_eq!((&d15.effect, d15.window), (&Effect::StaleChunk { chunk: 3 }, 5));
        assert_eq!(run("D17")[0].trigger, Trigger::GraspAttempt { distance: 0.12, of: Some(named("plate_1")) });
        let p = config("S09");
        let s09 = scene(p.perturbation.as_ref().unwrap(), &p);
        assert_eq!(
            s09,
            [
                SceneVariation::Scale { object: named("akita_black_bowl_1"), factors: [1.12; 3], sites: false },
                SceneVariation::Scale { object: named("plate_1"), factors: [0.9; 3], sites: true }
            ]
        );
        assert!(run("BASE").is_empty() && run("D19").is_empty());
    }
}
