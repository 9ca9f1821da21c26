//! Each LIBERO-PRO and LIBERO-Plus variation's effect on a real scene, its image or its goal.

mod common;

use libero_core::data::DataRoot;
use libero_core::observe::camera::Renderer;
use libero_core::observe::noise::{NoiseKind, SensorNoise};
use libero_core::sim::Env;
use libero_core::sim::init_states::InitStates;
use libero_core::sim::predicates::State;
use libero_core::task::suite::Registry;
use libero_core::task::variation::Light;
use libero_core::task::{EpisodeVariation as E, SceneVariation as S};
use libero_interface::RgbImage;
use rand::SeedableRng;

const BOWL_PLATE: &str = "libero_goal/put_the_bowl_on_the_plate";

fn agentview(env: &mut Env) -> RgbImage {
    Renderer::new(env, 64).unwrap().render(env, "agentview").unwrap()
}

fn mad(a: &RgbImage, b: &RgbImage) -> f64 {
    a.data.iter().zip(&b.data).map(|(x, y)| (*x as f64 - *y as f64).abs()).sum::<f64>() / a.data.len() as f64
}

#[test]
fn swap_exchanges_starting_places() {
    let base = common::env_for(BOWL_PLATE, "panda", &[]);
    let swapped =
        common::env_for(BOWL_PLATE, "panda", &[E::Swap { a: "akita_black_bowl_1".into(), b: "plate_1".into() }.into()]);
    let (b0, p0) = (base.object_pose("akita_black_bowl_1").unwrap(), base.object_pose("plate_1").unwrap());
    let (b1, p1) = (swapped.object_pose("akita_black_bowl_1").unwrap(), swapped.object_pose("plate_1").unwrap());
    assert_eq!(&b1.0[..2], &p0.0[..2]);
    assert_eq!(&p1.0[..2], &b0.0[..2]);
    assert_eq!((b1.0[2], p1.0[2]), (b0.0[2], p0.0[2]), "each keeps its own height");
}

#[test]
fn position_moves_one_object() {
    let base = common::env_for(BOWL_PLATE, "panda", &[]);
    let moved = common::env_for(
        BOWL_PLATE,
        "panda",
        &[E::Position { object: "akita_black_bowl_1".into(), dx: 0.07, dy: -0.02 }.into()],
    );
    let (a, b) =
        (base.object_pose("akita_black_bowl_1").unwrap().0, moved.object_pose("akita_black_bowl_1").unwrap().0);
    assert!((b[0] - a[0] - 0.07).abs() < 1e-12 && (b[1] - a[1] + 0.02).abs() < 1e-12);
    assert_eq!(base.object_pose("plate_1").unwrap(), moved.object_pose("plate_1").unwrap());
}

#[test]
fn object_replaces_the_asset_and_keeps_names_and_goal() {
    let mut base = common::env_for(BOWL_PLATE, "panda", &[]);
    let mut yellow =
        common::env_for(BOWL_PLATE, "panda", &[S::Object { from: "plate".into(), to: "yellow_plate".into() }.into()]);
    let plate = yellow.scene().object("plate_1").unwrap();
    assert_eq!(plate.category, "yellow_plate");
    assert_eq!(yellow.scene().problem.goal, base.scene().problem.goal);
    assert!(mad(&agentview(&mut base), &agentview(&mut yellow)) > 0.2, "the yellow plate must show");
}

#[test]
fn task_sets_a_new_goal_and_instruction() {
    let goal = "(And (On plate_1 akita_black_bowl_1))";
    let env = common::env_for(
        BOWL_PLATE,
        "panda",
        &[S::Task { instruction: "Put the plate on the bowl".into(), goal: goal.into() }.into()],
    );
    let cs = &env.compiled;
    assert_eq!(cs.scene.problem.language, "Put the plate on the bowl");
    assert_eq!(cs.scene.problem.goal[0].args, ["plate_1", "akita_black_bowl_1"]);
    assert!(!State { cs, data: env.data() }.all(&cs.scene.problem.goal));
    let data = DataRoot::locate().unwrap();
    let task = Registry::builtin().task(BOWL_PLATE).unwrap();
    let bad = S::Task { instruction: String::new(), goal: "(On plate_1 teapot_1)".into() };
    let err = libero_core::sim::build(&data, &task.bddl, "panda", 64, &[bad]).err().unwrap().to_string();
    assert!(err.contains("teapot_1"), "{err}");
}

#[test]
fn light_and_background_change_the_image() {
    let mut base = common::env_for(BOWL_PLATE, "panda", &[]);
    let reference = agentview(&mut base);
    let mut dim = common::env_for(
        BOWL_PLATE,
        "panda",
        &[E::Light(Light { intensity: 0.4, color: [1.0, 0.8, 0.6], offset: [0.0; 3] }).into()],
    );
    let dark = agentview(&mut dim);
    let mean = |i: &RgbImage| i.data.iter().map(|v| *v as f64).sum::<f64>() / i.data.len() as f64;
    assert!(mean(&dark) < mean(&reference) - 5.0, "dimmer light must darken the image");
    let mut wood = common::env_for(
        BOWL_PLATE,
        "panda",
        &[S::Background { floor: Some("wood-plank".into()), wall: Some("dark-green".into()) }.into()],
    );
    assert!(mad(&agentview(&mut wood), &reference) > 2.0, "new floor and wall textures must show");
    let data = DataRoot::locate().unwrap();
    let task = Registry::builtin().task(BOWL_PLATE).unwrap();
    let bad = S::Background { floor: Some("lava".into()), wall: None };
    let err = libero_core::sim::build(&data, &task.bddl, "panda", 64, &[bad]).err().unwrap().to_string();
    assert!(err.contains("unknown style 'lava'"), "{err}");
}

#[test]
fn lights_and_cameras_are_restored_at_the_next_reset() {
    let mut env = common::env_for(
        BOWL_PLATE,
        "panda",
        &[E::Light(Light { intensity: 0.2, color: [1.0; 3], offset: [0.0; 3] }).into()],
    );
    let dark = agentview(&mut env);
    let data = DataRoot::locate().unwrap();
    let task = Registry::builtin().task(BOWL_PLATE).unwrap();
    let states = InitStates::load(&data.file(&task.init_states).unwrap()).unwrap();
    env.reset_to_state(&states, 0, &mut rand_chacha::ChaCha8Rng::seed_from_u64(0)).unwrap();
    let restored = agentview(&mut env);
    let mut fresh = common::env_for(BOWL_PLATE, "panda", &[]);
    assert_eq!(restored, agentview(&mut fresh));
    assert_ne!(dark, restored);
}

#[test]
fn sensor_noise_corrupts_only_the_agentview() {
    let mut base = common::env_for(BOWL_PLATE, "panda", &[]);
    let noise = E::SensorNoise(SensorNoise { kind: NoiseKind::MotionBlur, severity: 4 });
    let (mut noisy, started) = common::episode_for(BOWL_PLATE, "panda", &[noise.into()]);
    assert!(started.agentview_noise.is_some());
    let mut renderer = Renderer::new(&noisy, 64).unwrap();
    renderer.set_agentview_noise(started.agentview_noise);
    assert!(mad(&agentview(&mut base), &renderer.render(&mut noisy, "agentview").unwrap()) > 1.0);
    let wrist = Renderer::new(&base, 64).unwrap().render(&mut base, "wrist").unwrap();
    assert_eq!(wrist, renderer.render(&mut noisy, "wrist").unwrap());
}

#[test]
fn layout_places_objects_with_the_sampler() {
    let base = common::env_for(BOWL_PLATE, "panda", &[]);
    let sampled = common::env_for(BOWL_PLATE, "panda", &[E::Layout.into()]);
    assert_ne!(base.object_pose("akita_black_bowl_1").unwrap().0, sampled.object_pose("akita_black_bowl_1").unwrap().0);
}
