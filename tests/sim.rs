//! The simulator on real LIBERO scenes: BDDL coverage, success predicates, controller response
//! and bad actions.

mod common;

use std::sync::Arc;

use libero_core::data::DataRoot;
use libero_core::sim::predicates::State;
use libero_core::sim::{DUMMY_ACTION, Env, EnvError};
use libero_core::task::suite::Registry;
use rand::SeedableRng;

fn settle(env: &mut Env, steps: usize) {
    for _ in 0..steps {
        env.step(&DUMMY_ACTION, |_| {}).unwrap();
    }
}

/// Evaluates one goal atom of the task by its text, e.g. `"(in cream_cheese_1 basket_1_contain_region)"`.
fn holds(env: &Env, atom: &str) -> bool {
    let cs = &env.compiled;
    let a = cs.scene.problem.goal.iter().chain(&cs.scene.problem.init).find(|a| a.to_string() == atom);
    let a = a.unwrap_or_else(|| panic!("{atom} is not an atom of {}", cs.scene.bddl.display()));
    State { cs, data: env.data() }.holds(a)
}

fn body_pos(env: &Env, name: &str) -> [f64; 3] {
    let k = env.scene().objects.iter().position(|o| o.name == name).unwrap();
    env.data().xpos()[env.compiled.index.objects[k].body]
}

fn site_pos(env: &Env, name: &str) -> [f64; 3] {
    let k = env.scene().regions.iter().position(|r| r.name == name).unwrap();
    env.data().site_xpos()[env.compiled.index.regions[k].site]
}

#[test]
fn every_libero_and_pro_bddl_parses() {
    let data = DataRoot::locate().unwrap();
    let mut count = 0;
    let mut stack = vec![data.bddl_dir()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "bddl") {
                let p = libero_core::task::bddl::parse_file(&path).unwrap_or_else(|e| panic!("{e}"));
                assert!(!p.goal.is_empty(), "{}: empty goal", path.display());
                count += 1;
            }
        }
    }
    assert!(count >= 724, "only {count} BDDL files found");
}

#[test]
fn in_basket_true_inside_false_outside() {
    let id = "libero_10/LIVING_ROOM_SCENE2_put_both_the_cream_cheese_box_and_the_butter_in_the_basket";
    let mut env = common::env_for(id, "panda", &[]);
    settle(&mut env, 10);
    let atom = "(in cream_cheese_1 basket_1_contain_region)";
    assert!(!holds(&env, atom));
    let c = site_pos(&env, "basket_1_contain_region");
    env.set_object_pose("cream_cheese_1", [c[0], c[1], c[2] + 0.05], [1.0, 0.0, 0.0, 0.0]).unwrap();
    settle(&mut env, 15);
    assert!(
        holds(&env, atom),
        "dropped into the basket, the box is not In it: {:?} vs {c:?}",
        body_pos(&env, "cream_cheese_1")
    );
    env.set_object_pose("cream_cheese_1", [c[0] + 0.3, c[1], c[2] + 0.05], [1.0, 0.0, 0.0, 0.0]).unwrap();
    settle(&mut env, 15);
    assert!(!holds(&env, atom));
}

#[test]
fn on_plate_needs_contact_and_centring_within_3cm() {
    let mut env = common::env_for("libero_goal/put_the_bowl_on_the_plate", "panda", &[]);
    settle(&mut env, 10);
    let atom = "(on akita_black_bowl_1 plate_1)";
    assert!(!holds(&env, atom));
    let p = body_pos(&env, "plate_1");
    env.set_object_pose("akita_black_bowl_1", [p[0], p[1], p[2] + 0.05], [1.0, 0.0, 0.0, 0.0]).unwrap();
    settle(&mut env, 15);
    assert!(holds(&env, atom));
    // LIBERO measured: 4 cm off-centre is not On (xy distance above 0.03 m).
    env.set_object_pose("akita_black_bowl_1", [p[0] + 0.04, p[1], p[2] + 0.05], [1.0, 0.0, 0.0, 0.0]).unwrap();
    settle(&mut env, 15);
    assert!(!holds(&env, atom));
    // Lifted above the plate there is no contact, so not On either.
    env.set_object_pose("akita_black_bowl_1", [p[0], p[1], p[2] + 0.3], [1.0, 0.0, 0.0, 0.0]).unwrap();
    assert!(!holds(&env, atom));
}

#[test]
fn on_stove_region_and_stove_knob() {
    let mut env = common::env_for("libero_10/KITCHEN_SCENE8_put_both_moka_pots_on_the_stove", "panda", &[]);
    settle(&mut env, 10);
    // KITCHEN_SCENE8's stove starts switched on (knob near 1.44 rad), as in LIBERO.
    assert!(holds(&env, "(turnon flat_stove_1)"));
    env.set_joint("flat_stove_1_button", 0.0).unwrap();
    assert!(!holds(&env, "(turnon flat_stove_1)"));
    env.set_joint("flat_stove_1_button", -0.003).unwrap();
    let off = libero_core::task::bddl::Atom { predicate: "turnoff".into(), args: vec!["flat_stove_1".into()] };
    assert!(State { cs: &env.compiled, data: env.data() }.holds(&off));

    let atom = "(on moka_pot_1 flat_stove_1_cook_region)";
    assert!(!holds(&env, atom));
    let c = site_pos(&env, "flat_stove_1_cook_region");
    env.set_object_pose("moka_pot_1", [c[0], c[1], c[2] + 0.1], [1.0, 0.0, 0.0, 0.0]).unwrap();
    settle(&mut env, 20);
    assert!(holds(&env, atom), "moka pot dropped on the burner is not On it");
}

#[test]
fn microwave_open_and_close_follow_the_door_joint() {
    let mut env = common::env_for(
        "libero_10/KITCHEN_SCENE6_put_the_yellow_and_white_mug_in_the_microwave_and_close_it",
        "panda",
        &[],
    );
    let close = "(close microwave_1)";
    // The door starts open (q = -1.579).
    assert!(!holds(&env, close));
    let open = libero_core::task::bddl::Atom { predicate: "open".into(), args: vec!["microwave_1".into()] };
    assert!(State { cs: &env.compiled, data: env.data() }.holds(&open));
    env.set_joint("microwave_1_microjoint", 0.0).unwrap();
    assert!(holds(&env, close));
    assert!(!State { cs: &env.compiled, data: env.data() }.holds(&open));
}

#[test]
fn osc_pose_moves_the_gripper_along_the_commanded_axis() {
    let mut env = common::env_for("libero_goal/put_the_bowl_on_the_plate", "panda", &[]);
    settle(&mut env, 10);
    let start = env.data().site_xpos()[env.compiled.index.grip_site];
    for _ in 0..10 {
        env.step(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0], |_| {}).unwrap();
    }
    let end = env.data().site_xpos()[env.compiled.index.grip_site];
    let d = [end[0] - start[0], end[1] - start[1], end[2] - start[2]];
    // Each step asks for 5 cm; the impedance controller covers part of it per 50 ms step.
    assert!(d[0] > 0.05 && d[0] < 0.5, "moved {d:?}");
    // Under gravity the impedance lags a little in z (as in robosuite, see the parity test).
    assert!(d[1].abs() < 0.2 * d[0] && d[2].abs() < 0.2 * d[0], "moved off-axis {d:?}");
}

#[test]
fn bad_actions_are_rejected_before_touching_the_simulation() {
    let mut env = common::env_for("libero_goal/put_the_bowl_on_the_plate", "panda", &[]);
    let before = env.data().qpos().to_vec();
    let err = env.step(&[0.0; 6], |_| {}).unwrap_err();
    assert!(matches!(err, EnvError::ActionDim(6)), "{err}");
    let err = env.step(&[0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0, 1.0], |_| {}).unwrap_err();
    assert!(err.to_string().contains("NaN"), "{err}");
    assert_eq!(env.data().qpos(), &before[..]);
}

#[test]
fn sampled_layouts_are_seeded_inside_their_regions_and_apart() {
    let data = DataRoot::locate().unwrap();
    let task = Registry::builtin().task("libero_goal/put_the_bowl_on_the_plate").unwrap();
    let scene = libero_core::sim::build(&data, &task.bddl, "panda", 64, &[]).unwrap().scene;
    let draw = |seed| {
        libero_core::sim::placement::sample_layout(&scene, &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed)).unwrap()
    };
    let (a, b, c) = (draw(3), draw(3), draw(4));
    let poses = |l: &libero_core::sim::placement::Layout| {
        l.objects.iter().chain(&l.fixtures).map(|p| (p.object, p.pos, p.quat)).collect::<Vec<_>>()
    };
    assert_eq!(poses(&a), poses(&b));
    assert_ne!(poses(&a), poses(&c));
    assert_eq!(a.objects.len(), scene.objects.iter().filter(|o| !o.is_fixture).count());
    let o = scene.class.workspace_offset;
    for p in &a.objects {
        let obj = &scene.objects[p.object];
        let atom = scene.problem.init.iter().find(|at| at.args[0] == obj.name).unwrap();
        let r = scene.problem.region(&atom.args[1]).unwrap().ranges[0];
        // The main table's sampler keeps the whole object inside its region (for regions
        // narrower than the object, numpy's uniform(low > high) samples between the bounds).
        let within = |v: f64, lo: f64, hi: f64| {
            let (a, b) = (lo + obj.horizontal_radius, hi - obj.horizontal_radius);
            v >= a.min(b) - 1e-9 && v <= a.max(b) + 1e-9
        };
        let (x, y) = (p.pos[0] - o[0], p.pos[1] - o[1]);
        assert!(within(x, r[0], r[2]) && within(y, r[1], r[3]), "{} at ({x}, {y}) outside {r:?}", obj.name);
        for q in a.objects.iter().filter(|q| q.object != p.object) {
            let other = &scene.objects[q.object];
            let d = ((p.pos[0] - q.pos[0]).powi(2) + (p.pos[1] - q.pos[1]).powi(2)).sqrt();
            assert!(d > obj.horizontal_radius + other.horizontal_radius - 1e-9, "{} overlaps {}", obj.name, other.name);
        }
    }
    let mut env = Env::new(Arc::new(libero_core::sim::build(&data, &task.bddl, "panda", 64, &[]).unwrap()));
    env.reset_sampled(&mut rand_chacha::ChaCha8Rng::seed_from_u64(3)).unwrap();
    settle(&mut env, 20);
    for (obj, ix) in env.scene().objects.iter().zip(&env.compiled.index.objects) {
        let z = env.data().xpos()[ix.body][2];
        assert!((0.85..1.3).contains(&z), "{} ended at z {z}", obj.name);
    }
}

#[test]
fn unsupported_init_atoms_are_named() {
    let data = DataRoot::locate().unwrap();
    let task = Registry::builtin()
        .task("libero_spatial/pick_up_the_black_bowl_on_the_cookie_box_and_place_it_on_the_plate")
        .unwrap();
    let scene = libero_core::sim::build(&data, &task.bddl, "panda", 64, &[]).unwrap().scene;
    let err =
        libero_core::sim::placement::sample_layout(&scene, &mut rand_chacha::ChaCha8Rng::seed_from_u64(0)).unwrap_err();
    assert!(err.to_string().contains("(on akita_black_bowl_1 cookies_1)"), "{err}");
}

/// Simplified render meshes reach only the GL upload: a renderer made with them leaves the
/// model's faces exactly as compiled, draws fewer of them, and the image stays close.
#[test]
fn render_lod_changes_only_what_is_drawn() {
    use libero_core::observe::camera::{Drawing, Renderer};
    use libero_core::observe::render_lod::RenderLod;
    let mut env = common::env_for("libero_goal/put_the_bowl_on_the_plate", "panda", &[]);
    let faces = |env: &Env| {
        let m = env.model().ffi();
        let n: usize = (0..m.nmesh as usize).map(|k| unsafe { *m.mesh_facenum.add(k) } as usize).sum();
        unsafe { std::slice::from_raw_parts(m.mesh_face, 3 * n).to_vec() }
    };
    let before = faces(&env);
    let lod = RenderLod::build(env.model().ffi(), 0.002);
    let (drawn, all) = lod.face_counts(env.model().ffi());
    assert!(drawn < all * 9 / 10, "{drawn} of {all} faces");
    let exact = Renderer::new(&env, 64).unwrap().render(&mut env, "agentview").unwrap();
    let simple = Renderer::with(&env, 64, Drawing { mesh_error_m: 0.002, ..Drawing::default() })
        .unwrap()
        .render(&mut env, "agentview")
        .unwrap();
    assert_eq!(faces(&env), before);
    let mse = exact.data.iter().zip(&simple.data).map(|(a, b)| (*a as f64 - *b as f64).powi(2)).sum::<f64>()
        / exact.data.len() as f64;
    assert!(mse > 0.0 && 10.0 * (255.0f64.powi(2) / mse).log10() > 20.0, "PSNR of the simplified render: mse {mse}");
}

/// An image policy that executes part of each chunk is shown exactly the frames it would see if
/// every step were rendered, though only the steps before its decisions are.
#[test]
fn a_chunked_policy_sees_the_frames_of_its_decision_steps() {
    use libero_core::observe::camera::Renderer;
    use libero_core::run::episode::{Protocol, run};
    use libero_interface::{ActionChunk, Needs, Observation, Policy, PolicyError, RgbImage, TaskInfo};
    use std::collections::BTreeMap;

    struct Watcher {
        random: libero_policies::Random,
        seen: Vec<(u32, BTreeMap<String, RgbImage>)>,
        chunks: Vec<Vec<[f64; 7]>>,
    }
    impl Policy for Watcher {
        fn needs(&self) -> Needs {
            Needs { cameras: vec!["agentview".into(), "wrist".into()], image_size: 64, ..Needs::default() }
        }
        fn reset(&mut self, task: &TaskInfo, seed: u64) -> Result<(), PolicyError> {
            self.random.reset(task, seed)
        }
        fn act(&mut self, obs: &Observation) -> Result<ActionChunk, PolicyError> {
            self.seen.push((obs.step, obs.images.clone()));
            let chunk = self.random.act(obs)?;
            self.chunks.push(chunk.actions.clone());
            Ok(chunk)
        }
    }

    let id = "libero_goal/put_the_bowl_on_the_plate";
    let protocol = Protocol { wait_steps: 0, replan: 3, max_steps: 9 };
    let mut watcher = Watcher { random: libero_policies::Random::new(1), seen: vec![], chunks: vec![] };
    let needs = watcher.needs();
    let (mut env, started) = common::episode_for(id, "panda", &[]);
    watcher.reset(&started.info, 0).unwrap();
    let mut renderer = Renderer::new(&env, 64).unwrap();
    let outcome = run(
        &mut env,
        Some(&mut renderer),
        &mut watcher,
        &needs,
        &started,
        &protocol,
        libero_core::run::episode::on_step(|_, _, _| {}),
    );
    assert_eq!((outcome.steps, outcome.error), (9, None));
    assert_eq!(watcher.seen.iter().map(|(s, _)| *s).collect::<Vec<_>>(), [0, 3, 6]);

    let mut env = common::env_for(id, "panda", &[]);
    let mut renderer = Renderer::new(&env, 64).unwrap();
    let frame = |r: &mut Renderer, e: &mut Env| ["agentview", "wrist"].map(|c| r.render(e, c).unwrap());
    let mut frames = vec![frame(&mut renderer, &mut env)];
    for action in watcher.chunks.iter().flat_map(|c| &c[..3]) {
        let mut f = None;
        env.step(action, |e| f = Some(frame(&mut renderer, e))).unwrap();
        frames.push(f.unwrap());
    }
    for (step, images) in &watcher.seen {
        let [agentview, wrist] = &frames[*step as usize];
        assert!(images["agentview"] == *agentview && images["wrist"] == *wrist, "the frame of step {step} differs");
    }
}

/// Drawing agentview's static part once per episode (`observe::layers`) leaves every frame as
/// the whole frame's, within the 45 dB budget (in fact to the bit on llvmpipe): on each of
/// LIBERO's five problem classes (two of which are drawn whole) while the arm and objects move, across resets that place the
/// fixtures anew, and under camera and light variations applied to a renderer that has already
/// drawn the scene (as a worker keeps its renderer across the tasks of one scene).
#[test]
fn the_static_layer_draws_the_whole_frame_on_every_problem_class_and_variation() {
    use libero_core::observe::camera::{Drawing, Renderer};
    use libero_core::task::EpisodeVariation as E;
    use libero_core::task::variation::{CameraView, Light, RobotInitMode};
    use rand::Rng;
    let psnr = |a: &[u8], b: &[u8]| {
        let mse = a.iter().zip(b).map(|(x, y)| (*x as f64 - *y as f64).powi(2)).sum::<f64>() / a.len() as f64;
        if mse == 0.0 { 100.0 } else { 10.0 * (255.0f64.powi(2) / mse).log10() }
    };
    // The two kitchen classes' tables reflect (reflectance 0.5), so moving bodies show in a
    // static surface: drawn whole.
    let classes = [
        ("libero_goal/open_the_middle_drawer_of_the_cabinet", false),
        ("libero_10/KITCHEN_SCENE3_turn_on_the_stove_and_put_the_moka_pot_on_it", false),
        ("libero_10/LIVING_ROOM_SCENE1_put_both_the_alphabet_soup_and_the_cream_cheese_box_in_the_basket", true),
        ("libero_10/STUDY_SCENE1_pick_up_the_book_and_place_it_in_the_back_compartment_of_the_caddy", true),
        ("libero_object/pick_up_the_alphabet_soup_and_place_it_in_the_basket", true),
    ];
    let data = DataRoot::locate().unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    for (id, layers) in classes {
        let mut env = common::env_for(id, "panda", &[]);
        let mut layered = Renderer::new(&env, 64).unwrap();
        let mut whole = Renderer::with(&env, 64, Drawing { whole_frames: true, ..Drawing::default() }).unwrap();
        let mut check = |env: &mut Env, what: &str| {
            let (a, b) = (layered.render(env, "agentview").unwrap(), whole.render(env, "agentview").unwrap());
            let db = psnr(&a.data, &b.data);
            assert!(db >= 45.0, "{id}, {what}: {db:.1} dB against the whole frame");
        };
        for step in 0..6 {
            let mut a: [f64; 7] = std::array::from_fn(|_| rng.gen_range(-1.0..1.0));
            a[6] = 1.0;
            env.step(&a, |_| {}).unwrap();
            check(&mut env, &format!("step {step}"));
        }
        let task = Registry::builtin().task(id).unwrap();
        let states = libero_core::sim::InitStates::load(&data.file(&task.init_states).unwrap()).unwrap();
        env.reset_to_state(&states, 1, &mut rand_chacha::ChaCha8Rng::seed_from_u64(1)).unwrap();
        check(&mut env, "after a reset");
        let view = CameraView { horizontal: 10.0, vertical: -5.0, scale: 1.1, yaw: 2.0, pitch: -2.0 };
        env.apply(&E::Camera(view), RobotInitMode::default()).unwrap();
        env.forward();
        check(&mut env, "camera variation");
        env.apply(
            &E::Light(Light { intensity: 0.5, color: [1.0, 0.8, 0.7], offset: [0.3, 0.0, 0.2] }),
            RobotInitMode::default(),
        )
        .unwrap();
        env.forward();
        check(&mut env, "light variation");
        let draws = layered.layer_draws(&env, "agentview");
        assert!(if layers { draws >= 3 } else { draws == 0 }, "{id}: the static layer drawn {draws} times");
    }
}

/// FNV-1a over the bits of qpos and qvel after each of `steps` seeded random actions.
fn trajectory_digest(id: &str, embodiment: &str, steps: usize) -> u64 {
    use rand::Rng;
    let mut env = common::env_for(id, embodiment, &[]);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for _ in 0..steps {
        let mut a: [f64; 7] = std::array::from_fn(|_| rng.gen_range(-1.0..1.0));
        a[6] = if a[6] > 0.0 { 1.0 } else { -1.0 };
        env.step(&a, |_| {}).unwrap();
        for v in env.data().qpos().iter().chain(env.data().qvel()) {
            for b in v.to_bits().to_le_bytes() {
                h = (h ^ b as u64).wrapping_mul(0x100_0000_01b3);
            }
        }
    }
    h
}

/// The physics as it was before the substep was split into `mj_step1`/`mj_step2` (one forward
/// pass per substep instead of two): the same trajectories to the bit, recorded with MuJoCo
/// 3.3.7's Linux x86_64 build on 2026-12-17, on the three scene families `bench` compares with
/// Python LIBERO and on the UR5e. A change to the physics that moves a bit fails here; say why
/// in the commit and record the new digests (they print on failure).
#[test]
fn physics_trajectories_are_bit_for_bit_those_recorded() {
    let cases = [
        (
            "libero_10/LIVING_ROOM_SCENE2_put_both_the_alphabet_soup_and_the_tomato_sauce_in_the_basket",
            "panda",
            0x05d48ad57d7088fe,
        ),
        ("libero_goal/put_the_bowl_on_the_plate", "panda", 0xa9d19d89786f9385),
        ("libero_object/pick_up_the_alphabet_soup_and_place_it_in_the_basket", "panda", 0xbb8764fb9dc9b052),
        ("libero_goal/put_the_bowl_on_the_plate", "ur5e", 0x449584a9b13b7296),
    ];
    let found: Vec<u64> = cases.iter().map(|(id, robot, _)| trajectory_digest(id, robot, 40)).collect();
    let expected: Vec<u64> = cases.iter().map(|c| c.2).collect();
    assert_eq!(
        found,
        expected,
        "trajectories moved: {}",
        found.iter().map(|d| format!("{d:#018x}")).collect::<Vec<_>>().join(", ")
    );
}

/// A scene compiled in an earlier process is loaded from `<cache>/models/` and gives the same
/// episode and the same images as a fresh compile; an entry that does not load (cut short here)
/// is compiled again and replaced.
#[test]
fn a_cached_compiled_scene_gives_the_episode_and_images_of_a_fresh_compile() {
    let dir = common::tmp("model-cache");
    let cache = dir.join("cache");
    let task = "libero_object/pick_up_the_ketchup_and_place_it_in_the_basket";
    let run = |name: &str, cap: &str| {
        let (trace, images) = (dir.join(format!("{name}.jsonl")), dir.join(name));
        for args in [
            vec![
                "rollout",
                "--task",
                task,
                "--policy",
                "scripted",
                "--steps",
                "30",
                "--trace",
                trace.to_str().unwrap(),
            ],
            vec!["render", "--task", task, "--size", "96", "--out", images.to_str().unwrap()],
        ] {
            let o = common::bin()
                .args(&args)
                .env("LIBERO_INTEGRAL_DATA", common::data_root())
                .env("LIBERO_INTEGRAL_CACHE", &cache)
                .env("LIBERO_INTEGRAL_MODEL_CACHE_GB", cap)
                .output()
                .unwrap();
            assert!(o.status.success(), "{}", common::stderr(&o));
        }
        let png = |cam: &str| std::fs::read(images.join(format!("{cam}.png"))).unwrap();
        (std::fs::read_to_string(&trace).unwrap(), png("agentview"), png("wrist"))
    };
    let entries = || -> Vec<_> {
        std::fs::read_dir(cache.join("models")).map_or(vec![], |d| d.map(|e| e.unwrap().path()).collect())
    };
    let fresh = run("off", "0");
    assert!(entries().is_empty(), "a cap of 0 keeps nothing");
    let first = run("first", "8");
    let kept = entries();
    assert_eq!(kept.len(), 1, "one scene, one entry: {kept:?}");
    let loaded = run("loaded", "8");
    assert!(fresh == first && fresh == loaded, "the same trace and images compiled or loaded");
    let len = std::fs::metadata(&kept[0]).unwrap().len();
    std::fs::OpenOptions::new().write(true).open(&kept[0]).unwrap().set_len(len / 2).unwrap();
    assert!(run("cut", "8") == fresh, "a cut entry is compiled again");
    assert_eq!(std::fs::metadata(&kept[0]).unwrap().len(), len, "and replaced");
    std::fs::remove_dir_all(&dir).unwrap();
}
