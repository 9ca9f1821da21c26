//! Variations of a base task, as data: the LIBERO-PRO perturbations (swap, object, task,
//! language, position) and the LIBERO-Plus dimensions (camera, robot init, light, background,
//! sensor noise, layout).
//!
//! Scene variations (object, task, background) change what is compiled, so a task fixes them;
//! episode variations are applied when an episode starts (`sim::apply`), on the environment's
//! own model copy, so one compiled scene serves every variant and they may be drawn per episode.
//! The two are different types, so a pool of per-episode variants cannot hold a scene variation.

use serde::{Deserialize, Serialize};

use crate::task::bddl::{Atom, Problem};

mod camera;
mod props;

pub use props::Prop;

/// A variation that changes what is compiled, so a task fixes it and every episode of the task
/// shares the one compiled scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum SceneVariation {
    /// LIBERO-PRO's Object: every instance of category `from` becomes category `to` (a
    /// recoloured or resized asset), at the same pose; the instruction is unchanged.
    Object { from: String, to: String },
    /// LIBERO-PRO's Task: a new goal (a BDDL goal such as `(And (On a b) (Close c))`) and
    /// instruction on the same scene.
    Task { instruction: String, goal: String },
    /// LIBERO-Plus's Background: LIBERO's floor and wall style names (`light-gray`, `wood-plank`,
    /// `gray-ceramic`, ... / `light-gray-plaster`, `yellow-linen`, ...).
    Background { floor: Option<String>, wall: Option<String> },
    /// Bodies added to the scene out of sight, for perturbations to place (LIBERO-PRO 2.0's
    /// perturbation assets: `inject_plan_assets` welds them to the world at `0 0 -5`).
    Props { props: Vec<Prop> },
    /// An object from a model file outside LIBERO's assets (a LIBERO-PRO 2.0 checkout's
    /// `perturbation_assets`), scaled uniformly by `scale`: with `replace`, the scene's object
    /// `name` is loaded from it in place of its own model (S06: same name, joint and role);
    /// else it is a new body `name` welded to the world out of sight for a `place`
    /// perturbation (S10, S11, D03: `inject_plan_assets`).
    Asset { name: String, xml: std::path::PathBuf, scale: f64, replace: bool },
    /// An object's geometry scaled per axis before compiling: its bodies' and sites' positions,
    /// geom sizes and mesh scales (a one-value size by the factors' geometric mean), and with
    /// `sites` its region sites' sizes (LIBERO-PRO 2.0's `apply_precompile_geometry`: S07 the
    /// receiver × (1, 0.64, 1.2); S08 the object × (1.35, 0.72, 1); S09 the object × 1.12 and
    /// the receiver × 0.9, its sites too).
    Scale {
        object: crate::task::goal::Role,
        factors: [f64; 3],
        #[serde(default)]
        sites: bool,
    },
}

/// A variation applied when an episode starts, on the episode's own copy of the model or to what
/// it observes, so one compiled scene serves every variant and a pool may draw one per episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum EpisodeVariation {
    /// LIBERO-Plus's agentview perturbation (`view_H_V_S_R_P`), in degrees and a distance scale.
    Camera(CameraView),
    /// LIBERO-Plus's perturbed arm start (`initstate_K`): the arm joints, set after the init state
    /// is loaded, with the controller's posture target moved there too.
    RobotInit(RobotInit),
    /// A paraphrased instruction (LIBERO-PRO's Language perturbation).
    Language { instruction: String },
    /// LIBERO-PRO's Swap: two objects exchange their starting places (their horizontal
    /// positions in the loaded state; each keeps its own height and orientation).
    Swap { a: String, b: String },
    /// LIBERO-PRO's Position: an object starts moved by (dx, dy) metres.
    Position { object: String, dx: f64, dy: f64 },
    /// LIBERO-Plus's Light: every light's diffuse and specular colour scaled by `intensity` and
    /// multiplied by `color`, its position moved by `offset`.
    Light(Light),
    /// LIBERO-Plus's Sensor noise on the agentview image.
    SensorNoise(SensorNoise),
    /// LIBERO-Plus's Layout: objects placed by LIBERO's samplers from the episode's stream
    /// instead of a stored init state.
    Layout,
    /// A perturbation during the episode (LIBERO-PRO 2.0's dynamic cases): a trigger, a window
    /// and an effect, run by [`crate::run::perturb`].
    Perturbation(crate::run::perturb::Perturbation),
}

/// Either kind, as a suite file or `--variation` file lists them (`{ camera = {...} }`,
/// `{ object = {...} }`, `"layout"`): the name says which kind it is.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Variation {
    Scene(SceneVariation),
    Episode(EpisodeVariation),
}

const SCENE_VARIATIONS: [&str; 6] = ["object", "task", "background", "props", "scale", "asset"];

impl<'de> Deserialize<'de> for Variation {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        // The variant's name picks the enum, so an error names the fields of the right one.
        // (A TOML value, not a JSON one, holds what suite files hold: NaN and infinities too.)
        let value = toml::Value::deserialize(d)?;
        let scene =
            value.as_table().and_then(|m| m.keys().next()).is_some_and(|k| SCENE_VARIATIONS.contains(&k.as_str()));
        if scene {
            SceneVariation::deserialize(value).map(Variation::Scene).map_err(D::Error::custom)
        } else {
            let v = EpisodeVariation::deserialize(value).map_err(D::Error::custom)?;
            v.validate().map_err(D::Error::custom)?;
            Ok(Variation::Episode(v))
        }
    }
}

impl From<SceneVariation> for Variation {
    fn from(v: SceneVariation) -> Self {
        Variation::Scene(v)
    }
}

impl From<EpisodeVariation> for Variation {
    fn from(v: EpisodeVariation) -> Self {
        Variation::Episode(v)
    }
}

impl Variation {
    /// The episode variation, or the error a pool entry that changes the scene gets.
    pub fn into_episode(self) -> Result<EpisodeVariation, VariationError> {
        match self {
            Variation::Episode(v) => Ok(v),
            Variation::Scene(v) => Err(VariationError::NotPerEpisode(v.name())),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Light {
    #[serde(default = "one")]
    pub intensity: f64,
    #[serde(default = "white")]
    pub color: [f64; 3],
    #[serde(default)]
    pub offset: [f64; 3],
}

fn one() -> f64 {
    1.0
}

fn white() -> [f64; 3] {
    [1.0; 3]
}

#[derive(Debug, thiserror::Error)]
pub enum VariationError {
    #[error("{what}: '{name}' is not in this scene")]
    Unknown { what: &'static str, name: String },
    #[error("goal '{goal}': {message}")]
    Goal { goal: String, message: String },
    #[error(
        "a {0} variation changes the compiled scene, so it cannot be drawn per episode; put it in the task's `variations`"
    )]
    NotPerEpisode(&'static str),
    #[error("{variation} variation: {message}")]
    Value { variation: &'static str, message: String },
}

/// The highest sensor-noise severity, LIBERO-Plus's.
pub const MAX_NOISE_SEVERITY: u8 = 10;

/// LIBERO-Plus's five image corruptions (applied by `observe::noise`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoiseKind {
    MotionBlur,
    GaussianBlur,
    ZoomBlur,
    Fog,
    GlassBlur,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorNoise {
    pub kind: NoiseKind,
    /// 1 (mild) to 10 (strong), LIBERO-Plus's severities (its noise N is kind × 10 + severity).
    pub severity: u8,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraView {
    /// Orbit about the world z axis through the origin (H).
    pub horizontal: f64,
    /// Orbit about the axis parallel to y through (0, 0, 0.8) (V).
    pub vertical: f64,
    /// Distance to (0, 0, 0.8), as a factor (S / 100).
    pub scale: f64,
    /// In-place yaw of the camera orientation about world z (R).
    pub yaw: f64,
    /// In-place pitch of the camera orientation about world y (P).
    pub pitch: f64,
}

/// How a robot-init variation starts the arm.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RobotInitMode {
    /// The arm starts at the perturbed joints (LIBERO-Plus's intent; LIBERO-INTEGRAL's protocol).
    #[default]
    Perturbed,
    /// As LIBERO-Plus's evaluation runs it: `set_init_state` then writes the stored state's arm
    /// back, so the arm starts where the base task's init state has it, and only the controller's
    /// null-space posture target (fixed when the robot was built) is the perturbed one.
    AsLiberoPlusRuns,
}

impl RobotInitMode {
    pub fn is_default(&self) -> bool {
        *self == RobotInitMode::Perturbed
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotInit {
    /// LIBERO-Plus's `initstate_K` index, for reference.
    pub index: Option<u32>,
    pub joints: Vec<f64>,
}

impl SceneVariation {
    pub fn name(&self) -> &'static str {
        match self {
            SceneVariation::Object { .. } => "object",
            SceneVariation::Task { .. } => "task",
            SceneVariation::Background { .. } => "background",
            SceneVariation::Props { .. } => "props",
            SceneVariation::Scale { .. } => "scale",
            SceneVariation::Asset { .. } => "asset",
        }
    }

    /// Edits the parsed problem before the scene is assembled.
    pub fn edit_problem(&self, problem: &mut Problem) -> Result<(), VariationError> {
        match self {
            SceneVariation::Object { from, to } => {
                let mut found = false;
                for inst in
                    problem.objects.iter_mut().chain(problem.fixtures.iter_mut()).filter(|i| &i.category == from)
                {
                    inst.category = to.clone();
                    found = true;
                }
                if !found {
                    return Err(VariationError::Unknown { what: "object category", name: from.clone() });
                }
            }
            SceneVariation::Task { instruction, goal } => {
                problem.goal = parse_goal(goal)?;
                problem.language = instruction.clone();
            }
            SceneVariation::Background { .. }
            | SceneVariation::Props { .. }
            | SceneVariation::Scale { .. }
            | SceneVariation::Asset { .. } => {
                if let Some((variation, message)) = props::invalid(self) {
                    return Err(VariationError::Value { variation, message });
                }
            }
        }
        Ok(())
    }

    /// The bodies a Props variation adds.
    pub fn props(&self) -> &[Prop] {
        match self {
            SceneVariation::Props { props } => props,
            _ => &[],
        }
    }

    /// Floor and wall style overrides of a Background variation.
    pub fn styles(&self) -> (Option<&str>, Option<&str>) {
        match self {
            SceneVariation::Background { floor, wall } => (floor.as_deref(), wall.as_deref()),
            _ => (None, None),
        }
    }
}

impl EpisodeVariation {
    pub fn name(&self) -> &'static str {
        match self {
            EpisodeVariation::Camera(_) => "camera",
            EpisodeVariation::RobotInit(_) => "robot_init",
            EpisodeVariation::Language { .. } => "language",
            EpisodeVariation::Swap { .. } => "swap",
            EpisodeVariation::Position { .. } => "position",
            EpisodeVariation::Light(_) => "light",
            EpisodeVariation::SensorNoise(_) => "sensor_noise",
            EpisodeVariation::Layout => "layout",
            EpisodeVariation::Perturbation(_) => "perturbation",
        }
    }

    /// Checks the values before anything is built: finite numbers in the ranges documented on
    /// each field (a NaN joint would hang the controller's SVD; a NaN angle draws black images).
    pub fn validate(&self) -> Result<(), VariationError> {
        let bad = |message: String| Err(VariationError::Value { variation: self.name(), message });
        let finite = |name: &str, values: &[f64]| {
            values
                .iter()
                .all(|v| v.is_finite())
                .then_some(())
                .ok_or(format!("{name} must be finite numbers, not {values:?}"))
        };
        let check = match self {
            EpisodeVariation::Camera(c) => {
                finite("angles and scale", &[c.horizontal, c.vertical, c.scale, c.yaw, c.pitch]).and_then(|_| {
                    if c.scale > 0.0 { Ok(()) } else { Err(format!("scale must be positive, not {}", c.scale)) }
                })
            }
            EpisodeVariation::RobotInit(r) => finite("joints", &r.joints),
            EpisodeVariation::Position { dx, dy, .. } => finite("dx and dy", &[*dx, *dy]).and_then(|_| {
                if dx.hypot(*dy) <= 1.0 {
                    Ok(())
                } else {
                    Err(format!("an offset of ({dx}, {dy}) m leaves the table (at most 1 m)"))
                }
            }),
            EpisodeVariation::Light(l) => {
                finite("intensity, color and offset", &[[l.intensity].as_slice(), &l.color, &l.offset].concat())
                    .and_then(|_| {
                        if l.intensity >= 0.0 && l.color.iter().all(|c| *c >= 0.0) {
                            Ok(())
                        } else {
                            Err("intensity and color must not be negative".into())
                        }
                    })
            }
            EpisodeVariation::SensorNoise(n) => {
                if (1..=MAX_NOISE_SEVERITY).contains(&n.severity) {
                    Ok(())
                } else {
                    Err(format!("severity {} is outside 1..={MAX_NOISE_SEVERITY}", n.severity))
                }
            }
            EpisodeVariation::Perturbation(p) => p.validate(),
            EpisodeVariation::Language { .. } | EpisodeVariation::Swap { .. } | EpisodeVariation::Layout => Ok(()),
        };
        check.or_else(bad)
    }

    /// The instruction a policy receives under this variation, if it changes it.
    pub fn instruction(&self) -> Option<&str> {
        match self {
            EpisodeVariation::Language { instruction } => Some(instruction),
            _ => None,
        }
    }
}

/// Parses a goal written in BDDL, `(And (On a b) ...)` or a single atom.
pub fn parse_goal(goal: &str) -> Result<Vec<Atom>, VariationError> {
    let text = format!("(define (problem x) (:goal {goal}))");
    crate::task::bddl::parse_str(&text, std::path::Path::new("goal"))
        .map(|p| p.goal)
        .map_err(|e| VariationError::Goal { goal: goal.to_string(), message: e.to_string() })
}

#[cfg(test)]
mod tests {
    use super::camera::round4;
    use super::*;

    const KITCHEN: ([f64; 3], [f64; 4]) = (
        [0.6586131746834771, 0.0, 1.6103500240372423],
        [0.6380177736282349, 0.3048497438430786, 0.30484986305236816, 0.6380177736282349],
    );
    const LIVING: ([f64; 3], [f64; 4]) = (
        [0.6065773716836134, 0.0, 0.96],
        [0.6182166934013367, 0.3432307541370392, 0.3432314395904541, 0.6182177066802979],
    );

    fn view(h: f64, v: f64, s: f64, r: f64, p: f64) -> CameraView {
        CameraView { horizontal: h, vertical: v, scale: s, yaw: r, pitch: p }
    }

    #[test]
    fn camera_matches_libero_plus_examples() {
        // shared/research: view_0_0_141 moves the living-room agentview to (0.8553, 0, 1.0256).
        let (p, q) = view(0.0, 0.0, 1.41, 0.0, 0.0).apply(LIVING.0, LIVING.1);
        assert_eq!(p, [0.8553, 0.0, 1.0256]);
        assert_eq!(q, LIVING.1.map(round4));
        // Kitchen: H = 60 → (0.329, 0.570, 1.610); S = 2 → (1.317, 0, 2.421); V = 15, H = 42 → (0.317, 0.285, 1.753).
        let close = |a: [f64; 3], b: [f64; 3]| (0..3).all(|i| (a[i] - b[i]).abs() < 6e-4);
        assert!(close(view(60.0, 0.0, 1.0, 0.0, 0.0).apply(KITCHEN.0, KITCHEN.1).0, [0.329, 0.570, 1.610]));
        assert!(close(view(0.0, 0.0, 2.0, 0.0, 0.0).apply(KITCHEN.0, KITCHEN.1).0, [1.317, 0.0, 2.421]));
        let (p, q) = view(42.0, 15.0, 1.0, 0.0, 0.0).apply(KITCHEN.0, KITCHEN.1);
        assert!(close(p, [0.317, 0.285, 1.753]), "{p:?}");
        // The look direction (camera -z) steepens from z ≈ -0.63 to ≈ -0.81.
        let look_z = |q: [f64; 4]| -(1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2]));
        assert!((look_z(KITCHEN.1) + 0.63).abs() < 0.01 && (look_z(q) + 0.81).abs() < 0.01, "{}", look_z(q));
    }

    #[test]
    fn in_place_turns_keep_the_position() {
        let (p, q) = view(0.0, 0.0, 1.0, 10.0, -6.0).apply(LIVING.0, LIVING.1);
        assert_eq!(p, LIVING.0.map(round4));
        assert_ne!(q, LIVING.1.map(round4));
        let norm: f64 = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!((norm - 1.0).abs() < 1e-3);
    }

    #[test]
    fn variations_read_from_toml() {
        #[derive(Deserialize)]
        struct F {
            v: Vec<Variation>,
        }
        let f: F = toml::from_str(
            r#"v = [{ camera = { horizontal = 61.0, vertical = 15.0, scale = 1.0, yaw = 0.0, pitch = 0.0 } },
                    { robot_init = { index = 312, joints = [0, 0, 0, 0, 0, 0, 0] } },
                    { language = { instruction = "Put it there" } }]"#,
        )
        .unwrap();
        assert!(matches!(f.v[0], Variation::Episode(EpisodeVariation::Camera(CameraView { horizontal: 61.0, .. }))));
        assert!(matches!(&f.v[2], Variation::Episode(v) if v.instruction() == Some("Put it there")));
        assert!(toml::from_str::<F>("v = [{ zoom = { x = 1 } }]").is_err());
        let f: F = toml::from_str(
            r#"v = [{ swap = { a = "x_1", b = "y_1" } }, { object = { from = "plate", to = "yellow_plate" } },
                    { task = { instruction = "Open it", goal = "(And (Open c_1) (On a_1 b_1))" } },
                    { position = { object = "x_1", dx = 0.07, dy = 0.0 } }, { light = { intensity = 0.5 } },
                    { background = { floor = "wood-plank" } }, { sensor_noise = { kind = "fog", severity = 3 } }, "layout"]"#,
        )
        .unwrap();
        assert_eq!(f.v.len(), 8);
        assert!(
            matches!(f.v[1], Variation::Scene(_))
                && matches!(f.v[0], Variation::Episode(_))
                && matches!(f.v[5], Variation::Scene(_))
        );
        assert!(f.v[1].clone().into_episode().unwrap_err().to_string().contains("cannot be drawn per episode"));
        assert!(matches!(
            f.v[4],
            Variation::Episode(EpisodeVariation::Light(Light { intensity: 0.5, color: [1.0, 1.0, 1.0], .. }))
        ));
        assert_eq!(f.v[7], Variation::Episode(EpisodeVariation::Layout));
        let bad = |v: &str| toml::from_str::<F>(&format!("v = [{v}]")).err().unwrap().to_string();
        assert!(bad("{ camera = { horizontal = 1.0 } }").contains("missing field `vertical`"));
        // Values are checked when the file is read, before anything is built.
        assert!(
            bad("{ robot_init = { joints = [0, nan, 0] } }")
                .contains("robot_init variation: joints must be finite numbers")
        );
        assert!(
            bad("{ camera = { horizontal = inf, vertical = 0.0, scale = 1.0, yaw = 0.0, pitch = 0.0 } }")
                .contains("must be finite")
        );
        assert!(
            bad("{ camera = { horizontal = 0.0, vertical = 0.0, scale = -1.0, yaw = 0.0, pitch = 0.0 } }")
                .contains("scale must be positive")
        );
        assert!(bad("{ sensor_noise = { kind = \"fog\", severity = 11 } }").contains("severity 11 is outside 1..=10"));
        assert!(bad("{ position = { object = \"x\", dx = 40.0, dy = 0.0 } }").contains("leaves the table"));
        assert!(bad("{ light = { intensity = -1.0 } }").contains("must not be negative"));
    }

    #[test]
    fn problem_edits() {
        let text = "(define (problem LIBERO_Tabletop_Manipulation) (:language Put the bowl on the plate)
            (:fixtures main_table - table) (:objects bowl_1 - akita_black_bowl plate_1 - plate)
            (:goal (And (On bowl_1 plate_1))))";
        let mut p = crate::task::bddl::parse_str(text, std::path::Path::new("t.bddl")).unwrap();
        SceneVariation::Object { from: "plate".into(), to: "yellow_plate".into() }.edit_problem(&mut p).unwrap();
        assert_eq!(p.objects[1].category, "yellow_plate");
        assert_eq!(p.objects[1].name, "plate_1");
        assert_eq!(p.language, "Put the bowl on the plate");
        let task = SceneVariation::Task {
            instruction: "Put the plate on the bowl".into(),
            goal: "(And (On plate_1 bowl_1))".into(),
        };
        task.edit_problem(&mut p).unwrap();
        assert_eq!(p.goal[0].args, ["plate_1", "bowl_1"]);
        assert_eq!(p.language, "Put the plate on the bowl");
        assert!(SceneVariation::Object { from: "cup".into(), to: "mug".into() }.edit_problem(&mut p).is_err());
        assert!(
            SceneVariation::Task { instruction: String::new(), goal: "(And (On a b)".into() }
                .edit_problem(&mut p)
                .is_err()
        );
    }
}
