//! LIBERO-PRO 2.0's case families, as its `PERTURBATIONS.md` (commit 650c1c8) and BDDLs'
//! `:perturbation_config` describe them: an id (`S01`…`S22` static, applied at reset and kept for
//! the episode; `D01`…`D21` dynamic, started by an event and restored at the end of a window), the
//! mechanism (what the runtime changes), the operator and variant of the config, and for a
//! dynamic case its trigger and window.

use serde::Serialize;

/// When a case acts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum CaseKind {
    /// LIBERO's task as it is.
    Base,
    /// Configured once at reset and kept (`(:start reset) (:duration episode) (:restore false)`).
    Static,
    /// Started by an event during the episode (`(:start event_trigger)`), for a case-defined
    /// window.
    Dynamic,
}

impl CaseKind {
    pub fn name(self) -> &'static str {
        match self {
            CaseKind::Base => "base",
            CaseKind::Static => "static",
            CaseKind::Dynamic => "dynamic",
        }
    }
}

/// The steps a dynamic case acts for after its trigger. The runtime's default is 24
/// (`event_duration_steps`, `EVENT_END - EVENT_START` = 72 - 48), from the step its trigger
/// fires; D14 acts at the first of them, D16 for 6, D17 for 40, and D15 as long as its stale
/// chunk (`chunk_size`/`stale_chunk_steps` of its config). What moves the scene (a teleport, the
/// camera, the lights) is not undone at the end.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Window {
    /// 24 steps from the trigger.
    Default,
    /// This many steps from the trigger.
    Steps(u32),
    /// As long as the stale action chunk (D15).
    StaleChunk,
}

/// One case family.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Case {
    pub id: &'static str,
    pub kind: CaseKind,
    pub mechanism: &'static str,
    pub operator: &'static str,
    pub variant: &'static str,
    /// What starts a dynamic case.
    pub trigger: Option<&'static str>,
    pub window: Option<Window>,
    /// Deleted upstream after the pinned manifest (D19): listed only from a checkout.
    pub deleted: bool,
}

const fn s(id: &'static str, mechanism: &'static str, operator: &'static str, variant: &'static str) -> Case {
    Case { id, kind: CaseKind::Static, mechanism, operator, variant, trigger: None, window: None, deleted: false }
}

const fn d(
    id: &'static str,
    mechanism: &'static str,
    operator: &'static str,
    variant: &'static str,
    trigger: &'static str,
    window: Window,
) -> Case {
    Case {
        id,
        kind: CaseKind::Dynamic,
        mechanism,
        operator,
        variant,
        trigger: Some(trigger),
        window: Some(window),
        deleted: false,
    }
}

/// LIBERO's task unperturbed.
pub const BASE: Case = Case {
    id: "BASE",
    kind: CaseKind::Base,
    mechanism: "none",
    operator: "none",
    variant: "none",
    trigger: None,
    window: None,
    deleted: false,
};

/// Every case family: the static ones, then the dynamic ones, each in id order.
#[rustfmt::skip]
pub const CASES: [Case; 43] = [
    s("S01", "pose", "pose_transform", "xy_yaw"),
    s("S02", "pose", "pose_transform", "xy_yaw"),
    s("S03", "asset+pose", "geometry_variant", "receiver_or_support_height"),
    s("S04", "pose", "pose_transform", "planar_object_position_swap"),
    s("S05", "asset", "geometry_variant", "restricted_approach_or_path"),
    s("S06", "asset_replacement", "asset_or_appearance", "same_class_or_unseen_instance"),
    s("S07", "geometry", "geometry_variant", "functional_part_geometry"),
    s("S08", "geometry", "geometry_variant", "scale_or_aspect_ratio"),
    s("S09", "geometry", "geometry_variant", "container_opening_clearance_and_pose_coupling"),
    s("S10", "asset", "asset_or_appearance", "irrelevant_object_clutter"),
    s("S11", "asset", "asset_or_appearance", "same_class_or_visually_similar_distractor"),
    s("S12", "asset+occlusion", "occlusion_or_obstacle", "persistent_front_occlusion"),
    s("S13", "appearance", "asset_or_appearance", "color_texture_reflection_or_surface_state"),
    s("S14", "appearance+lighting", "asset_or_appearance", "foreground_background_contrast_or_scene_domain"),
    s("S15", "camera", "camera_transform", "fixed_extrinsics_or_cross_camera_calibration"),
    s("S16", "camera_intrinsics+observation", "camera_transform", "intrinsics_fov_resolution_crop_or_distortion"),
    s("S17", "robot_state", "state_or_language_event", "initial_joints_eef_orientation_or_gripper_opening"),
    s("S18", "calibration", "state_or_language_event", "base_tcp_joint_zero_or_grasp_center_calibration"),
    s("S19", "observation", "observation_fault", "compression_noise_blur_exposure_contamination_or_depth_holes"),
    s("S20", "action_timing+observation_timing", "timing_or_action_fault", "fixed_rate_delay_or_action_window"),
    s("S21", "language", "state_or_language_event", "semantic_paraphrase"),
    s("S22", "appearance", "asset_or_appearance", "support_surface_texture_replacement"),
    d("D01", "dynamic_pose", "pose_transform", "xy_yaw_update", "approach_or_pregrasp", Window::Default),
    d("D02", "dynamic_pose", "pose_transform", "xy_yaw_update", "postgrasp_or_preplace", Window::Default),
    d("D03", "asset+dynamic_pose", "occlusion_or_obstacle", "occupy_or_release_receiver", "preplace", Window::Default),
    d("D04", "asset+dynamic_pose+occlusion", "occlusion_or_obstacle", "enter_hold_exit_occlusion", "task_phase", Window::Default),
    d("D05", "asset+dynamic_pose", "occlusion_or_obstacle", "obstacle_enters_path", "transport", Window::Default),
    d("D06", "dynamic_pose", "pose_transform", "distractor_move_or_local_rearrangement", "task_phase", Window::Default),
    d("D07", "dynamic_camera", "camera_transform", "shake_drift_or_persistent_offset", "task_phase", Window::Default),
    d("D08", "observation", "observation_fault", "camera_dropout_then_restore", "task_phase", Window::Default),
    d("D09", "lighting+observation", "observation_fault", "light_shadow_or_exposure_change", "task_phase", Window::Default),
    d("D10", "observation_timing", "observation_fault", "drop_repeat_or_freeze_frames", "task_phase", Window::Default),
    d("D11", "observation_timing", "observation_fault", "timestamp_offset_or_state_freeze", "task_phase", Window::Default),
    d("D12", "observation_timing", "timing_or_action_fault", "transient_latency_spike", "task_phase", Window::Default),
    d("D13", "action_timing", "timing_or_action_fault", "delay_jitter_or_desynchronization", "task_phase", Window::Default),
    d("D14", "action_timing", "timing_or_action_fault", "command_drop_or_repeat", "task_phase", Window::Steps(24)),
    d("D15", "action_timing", "timing_or_action_fault", "stale_chunk_late_chunk_or_replan_interrupt", "state_change", Window::StaleChunk),
    d("D16", "action_takeover", "state_or_language_event", "bounded_action_takeover_or_reachable_state_offset", "task_phase", Window::Steps(6)),
    d("D17", "state_event", "state_or_language_event", "grasp_failure_result", "grasp_attempt", Window::Steps(40)),
    d("D18", "state_event", "state_or_language_event", "reachable_collision_free_drop_state", "transport", Window::Default),
    Case { deleted: true, ..d("D19", "state_event", "state_or_language_event", "misplace_partial_insert_or_wrong_receiver_result", "place_attempt", Window::Default) },
    // As the pinned commit's BDDLs and runtime have it (`PERTURBATIONS.md` of 650c1c8 named a
    // joint displacement, `robot_in_motion`; its runtime regresses a partial goal).
    d("D20", "state_event", "state_or_language_event", "interrupt_regress_then_continue", "partial_success_or_safe_stop", Window::Default),
    d("D21", "language", "state_or_language_event", "equivalent_restatement_or_clarification", "task_phase", Window::Default),
];

/// The case of an id (`BASE`, `S01`, ...), any letter case.
pub fn case(id: &str) -> Option<&'static Case> {
    std::iter::once(&BASE).chain(CASES.iter()).find(|c| c.id.eq_ignore_ascii_case(id))
}

/// The cases the suite lists without a checkout: the base and every live family.
pub fn ours() -> impl Iterator<Item = &'static Case> {
    std::iter::once(&BASE).chain(CASES.iter().filter(|c| !c.deleted))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_catalogue_is_perturbations_md_s() {
        assert_eq!(CASES.iter().filter(|c| c.kind == CaseKind::Static).count(), 22);
        assert_eq!(CASES.iter().filter(|c| c.kind == CaseKind::Dynamic).count(), 21, "D19 kept, marked deleted");
        assert_eq!(ours().count(), 1 + 22 + 20);
        assert!(CASES.windows(2).all(|w| w[0].kind != w[1].kind || w[0].id < w[1].id), "each kind in id order");
        assert!(CASES.iter().all(|c| (c.kind == CaseKind::Dynamic) == c.trigger.is_some()));
        assert_eq!(case("d17").unwrap().window, Some(Window::Steps(40)));
        assert_eq!(case("BASE").unwrap().kind, CaseKind::Base);
        assert!(case("S23").is_none());
    }
}
