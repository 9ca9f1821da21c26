//! The runtime on the unit-test scene (`sim::fixture`: a bowl on a plate, a cabinet with a
//! drawer; the goal `(And (On bowl_1 plate_1) (Open cabinet_1_drawer_region))`), each mechanism
//! driven into its trigger by a scripted episode.

use super::*;
use crate::run::perturb::Role;
use crate::sim::fixture;
use libero_interface::Proprio;

fn obs(step: u32, shade: u8) -> Observation {
    let image = RgbImage { width: 1, height: 1, data: vec![shade; 3] };
    Observation {
        step,
        images: [("agentview".to_string(), image)].into(),
        state: Proprio { eef_pos: [f64::from(shade); 3], ..Proprio::default() },
        instruction: "put the bowl on the plate".into(),
        tracks: None,
        world: None,
    }
}

/// Twelve policy steps deciding at every step: the observation taken after step `t` has every
/// value `10 t + 20` (the first, `10`), the action of step `t` every value `t`. What the policy
/// saw and was told, what the controller got, and the events.
fn drive(perturbation: &Perturbation) -> (Vec<u8>, Vec<[f64; 7]>, Vec<String>, Vec<Event>) {
    let mut env = fixture::env(0.0);
    let mut rt = Runtime::new(std::slice::from_ref(perturbation), 7, "put the bowl on the plate", env.scene());
    rt.at_reset(&mut env).unwrap();
    let (mut seen, mut applied, mut told) = (Vec::new(), Vec::new(), Vec::new());
    for step in 0..12 {
        rt.before_step(step, &mut env).unwrap();
        let mut o = obs(step, 10 * step as u8 + 10);
        rt.observe(&mut o, step.checked_sub(1));
        seen.push(o.images["agentview"].data[0]);
        told.push(o.instruction);
        applied.push(rt.act([step as f64; 7]));
    }
    (seen, applied, told, rt.take_events())
}

fn at_step(effect: Effect) -> Perturbation {
    Perturbation { case: "D".into(), trigger: Trigger::Step(3), window: 4, effect }
}

fn steps(events: &[Event]) -> Vec<(u32, &str)> {
    events.iter().map(|e| (e.step, e.event.as_str())).collect()
}

#[test]
fn images_change_for_the_observations_taken_in_the_window() {
    // Started before step 3 for 4 steps: the observations taken after steps 3..=6, which the
    // policy reads at steps 4..=7.
    let (seen, applied, _, events) = drive(&at_step(Effect::Blackout));
    assert_eq!(seen, [10, 20, 30, 40, 0, 0, 0, 0, 90, 100, 110, 120]);
    assert!(applied.iter().enumerate().all(|(i, a)| a[0] == i as f64), "actions untouched");
    assert_eq!(steps(&events), [(3, "start"), (7, "end")]);
    let (seen, ..) = drive(&at_step(Effect::Exposure { gain: 0.45 }));
    // 50 × 0.45 = 22.5 → 22 (truncated, as NumPy's astype).
    assert_eq!(seen, [10, 20, 30, 40, 22, 27, 31, 36, 90, 100, 110, 120]);
    let (seen, ..) = drive(&at_step(Effect::FreezeFrames));
    assert_eq!(seen, [10, 20, 30, 40, 40, 40, 40, 40, 90, 100, 110, 120], "the one before the window");
}

#[test]
fn a_freeze_of_state_and_a_delay_give_earlier_observations() {
    let mut env = fixture::env(0.0);
    let freeze = at_step(Effect::FreezeState);
    let mut rt = Runtime::new(&[freeze], 0, "x", env.scene());
    let mut eef = Vec::new();
    for step in 0..9 {
        rt.before_step(step, &mut env).unwrap();
        let mut o = obs(step, 10 * step as u8 + 10);
        rt.observe(&mut o, step.checked_sub(1));
        eef.push(o.state.eef_pos[0]);
    }
    assert_eq!(eef, [10.0, 20.0, 30.0, 40.0, 40.0, 40.0, 40.0, 40.0, 90.0], "proprioception frozen too");
    // S20: one step late from the start; D12: two steps late in its window.
    let late = Perturbation {
        case: "S20".into(),
        trigger: Trigger::Reset,
        window: 0,
        effect: Effect::Delay { observation: 1, action: 1 },
    };
    let (seen, applied, ..) = drive(&late);
    assert_eq!(seen, [10, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100, 110]);
    assert_eq!(
        applied.iter().map(|a| a[0]).collect::<Vec<_>>(),
        [0.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0]
    );
    let (seen, applied, ..) = drive(&at_step(Effect::Delay { observation: 2, action: 0 }));
    assert_eq!(seen, [10, 20, 30, 40, 30, 40, 50, 60, 90, 100, 110, 120]);
    assert!(applied.iter().enumerate().all(|(i, a)| a[0] == i as f64));
    assert!(!rt.every_frame(), "its window over, the freeze needs no other step's observation");
    let rt = Runtime::new(&[at_step(Effect::FreezeState)], 0, "x", env.scene());
    assert!(rt.every_frame(), "a freeze waiting for its trigger needs every step's observation");
}

#[test]
fn commands_held_repeated_replayed_taken_over_or_opened() {
    let firsts = |applied: &[[f64; 7]]| applied.iter().map(|a| a[0]).collect::<Vec<_>>();
    let (seen, applied, _, _) = drive(&at_step(Effect::HoldArm));
    assert_eq!(seen[3], 40, "images untouched");
    for (i, a) in applied.iter().enumerate() {
        let arm = if (3..7).contains(&i) { 2.0 } else { i as f64 };
        assert!(a[..6].iter().all(|v| *v == arm) && a[6] == i as f64, "step {i}: {a:?}");
    }
    let (_, applied, _, _) = drive(&at_step(Effect::RepeatCommand));
    assert_eq!(firsts(&applied), [0.0, 1.0, 2.0, 2.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0]);
    // D15: the last 2 commands before the window, then the last of them again.
    let (_, applied, _, _) = drive(&at_step(Effect::StaleChunk { chunk: 2 }));
    assert_eq!(firsts(&applied), [0.0, 1.0, 2.0, 1.0, 2.0, 2.0, 2.0, 7.0, 8.0, 9.0, 10.0, 11.0]);
    let nudge = [0.12, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let (_, applied, _, _) = drive(&at_step(Effect::Takeover { action: nudge }));
    assert!(applied.iter().enumerate().all(|(i, a)| if (3..7).contains(&i) { *a == nudge } else { a[0] == i as f64 }));
    let (_, applied, _, _) = drive(&at_step(Effect::Gripper { command: -1.0 }));
    assert!(applied.iter().enumerate().all(|(i, a)| a[6] == if (3..7).contains(&i) { -1.0 } else { i as f64 }));
}

#[test]
fn a_restatement_holds_from_its_step_and_is_recorded() {
    let said = "once more: put the bowl on the plate";
    let restate = Effect::Restate { instruction: "once more: {instruction}".into() };
    let p = Perturbation { case: "D21".into(), trigger: Trigger::Step(5), window: 0, effect: restate };
    let (_, _, told, events) = drive(&p);
    // Started before step 5, read from the observation taken after it.
    assert!(told[..6].iter().all(|t| t == "put the bowl on the plate") && told[6..].iter().all(|t| t == said));
    assert_eq!((events.len(), events[0].step, events[0].detail.as_str()), (1, 5, said));
    assert!(Perturbation { effect: Effect::Exposure { gain: f32::NAN }, ..p.clone() }.validate().is_err());
    assert!(Perturbation { effect: Effect::StaleChunk { chunk: 5 }, ..p.clone() }.validate().is_err());
    assert!(Perturbation { trigger: Trigger::Near { distance: f64::NAN }, ..p }.validate().is_err());
}

#[test]
fn a_variations_file_carries_a_perturbation() {
    #[derive(serde::Deserialize)]
    struct File {
        variations: Vec<crate::task::Variation>,
    }
    let text = r#"variations = [{ perturbation = { case = "mine", trigger = { near = { distance = 0.15 } }, window = 10, effect = { exposure = { gain = 0.5 } } } }]"#;
    let file: File = toml::from_str(text).unwrap();
    let [crate::task::Variation::Episode(crate::task::EpisodeVariation::Perturbation(p))] = &file.variations[..] else {
        panic!("{:?}", file.variations)
    };
    assert_eq!(
        (p.trigger.clone(), p.window, p.effect.clone()),
        (Trigger::Near { distance: 0.15 }, 10, Effect::Exposure { gain: 0.5 })
    );
    let moved = r#"variations = [{ perturbation = { case = "mine", trigger = "reset", window = 0, effect = { move = { object = { named = "bowl_1" }, offset = [0.1, 0.0] } } } }]"#;
    assert!(toml::from_str::<File>(moved).is_ok());
}

#[test]
fn static_corruptions_act_from_the_first_observation() {
    let whole = |effect| Perturbation { case: "S".into(), trigger: Trigger::Reset, window: 0, effect };
    let (seen, ..) = drive(&whole(Effect::Degrade { gain: 0.82, sigma: 12.0 }));
    let clean = |i: usize| 0.82 * (10.0 * i as f64 + 10.0);
    assert!(seen.iter().enumerate().all(|(i, &v)| (f64::from(v) - clean(i)).abs() < 60.0));
    assert_eq!(drive(&whole(Effect::Degrade { gain: 0.82, sigma: 12.0 })).0, seen, "the same stream, the same noise");
    assert!(seen.iter().enumerate().any(|(i, &v)| v != clean(i) as u8), "noise drawn");

    let mut env = fixture::env(0.0);
    let mut rt = Runtime::new(&[whole(Effect::Calibration { offset: [0.006, -0.004, 0.003] })], 0, "x", env.scene());
    rt.at_reset(&mut env).unwrap();
    rt.before_step(0, &mut env).unwrap();
    let mut o = obs(0, 0);
    o.state.joint_pos = vec![0.0; 7];
    rt.observe(&mut o, None);
    assert_eq!(o.state.eef_pos, [0.006, -0.004, 0.003]);
    assert_eq!(o.state.joint_pos, [0.006, -0.004, 0.003, 0.0, 0.0, 0.0, 0.0]);
    assert!(whole(Effect::Shift { divisor: 0 }).validate().is_err());
}

/// Puts `object` so its body is `d` from the end effector (along x).
fn bring(env: &mut Env, object: &str, d: f64) {
    let eef = env.grip_pose().0;
    let (_, q) = env.entity_pose(object).unwrap();
    env.set_entity_pose(object, [eef[0] + d, eef[1], eef[2]], q).unwrap();
}

/// Steps 0..10 with `script(env, step)` before each and the gripper command `grip`: the events.
fn script(p: &Perturbation, grip: f64, mut script: impl FnMut(&mut Env, u32)) -> (Env, Vec<Event>) {
    let mut env = fixture::env(0.0);
    let mut rt = Runtime::new(std::slice::from_ref(p), 0, "x", env.scene());
    rt.at_reset(&mut env).unwrap();
    for step in 0..10 {
        script(&mut env, step);
        rt.before_step(step, &mut env).unwrap();
        rt.act([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, grip]);
    }
    (env, rt.take_events())
}

#[test]
fn triggers_fire_at_the_step_their_condition_first_holds() {
    let dynamic = |trigger| Perturbation { case: "D".into(), trigger, window: 24, effect: Effect::Blackout };
    let starts = |events: &[Event]| events.iter().filter(|e| e.event == "start").map(|e| e.step).collect::<Vec<_>>();
    // task_phase: within 0.15 m of anything the goal names (the bowl, the cabinet).
    let (_, e) = script(&dynamic(Trigger::Near { distance: 0.15 }), 0.0, |env, s| {
        if s == 4 {
            bring(env, "bowl_1", 0.14);
        }
    });
    assert_eq!(starts(&e), [4]);
    // A grasp attempt needs the gripper closing as well.
    let attempt = dynamic(Trigger::GraspAttempt { distance: 0.12, of: None });
    let (_, e) = script(&attempt, -1.0, |env, s| {
        if s == 2 {
            bring(env, "bowl_1", 0.05)
        }
    });
    assert!(e.is_empty(), "the gripper opening");
    let (_, e) = script(&attempt, 1.0, |env, s| {
        if s == 2 {
            bring(env, "bowl_1", 0.05)
        }
    });
    assert_eq!(starts(&e), [2]);
    // Transport: moved from where it was at step 0 and held near the end effector, closing.
    let transport = dynamic(Trigger::Transport { lift: 0.04, slide: 0.06, distance: 0.18, any: false, of: None });
    let (_, e) = script(&transport, 1.0, |env, s| {
        if s == 6 {
            bring(env, "bowl_1", 0.1)
        }
    });
    assert_eq!(starts(&e), [6]);
    // Pre-place: the bowl moved, the end effector within 0.16 m of the plate.
    let preplace = dynamic(Trigger::Preplace { distance: 0.16 });
    let (_, e) = script(&preplace, 0.0, |env, s| {
        if s == 3 {
            bring(env, "plate_1", 0.3);
            bring(env, "bowl_1", 0.4);
        }
        if s == 7 {
            bring(env, "plate_1", 0.1);
        }
    });
    assert_eq!(starts(&e), [7]);
}

#[test]
fn a_move_teleports_clear_of_the_rest_and_turns() {
    let d01 = Perturbation {
        case: "D01".into(),
        trigger: Trigger::Approach { distance: 0.12, of: None },
        window: 24,
        effect: Effect::Move { object: Role::Object, offset: [0.075, 0.035], yaw: 0.28, drop: false },
    };
    let mut at = None;
    let (env, e) = script(&d01, 0.0, |env, s| {
        if s == 5 {
            bring(env, "bowl_1", 0.1);
            at = Some(env.entity_pose("bowl_1").unwrap());
        }
    });
    assert_eq!((e[0].step, e[0].case.as_str()), (5, "D01"));
    assert!(e[0].detail.starts_with("moved bowl_1 by"), "{}", e[0].detail);
    let ((p0, q0), (p1, q1)) = (at.unwrap(), env.entity_pose("bowl_1").unwrap());
    let d = [p1[0] - p0[0], p1[1] - p0[1]];
    assert!(d[0].hypot(d[1]) >= 0.08 - 1e-9, "moved by {d:?}");
    // Turned 0.28 rad about z: the quaternion's angle to the old one.
    let dot: f64 = q0.iter().zip(q1).map(|(a, b)| a * b).sum();
    assert!((2.0 * dot.abs().acos() - 0.28).abs() < 1e-6, "{q0:?} → {q1:?}");
}

#[test]
fn static_scene_cases_are_staged_at_reset() {
    let mut env = fixture::env(0.0);
    let reset = |case: &str, effect| Perturbation { case: case.into(), trigger: Trigger::Reset, window: 0, effect };
    let (bowl, plate) = (env.entity_pose("bowl_1").unwrap().0, env.entity_pose("plate_1").unwrap().0);
    let fovy = env.model().cam_fovy()[0];
    let q = env.data().qpos()[env.compiled.index.arm_qpos[1]];
    let all = [
        reset("S04", Effect::Swap { a: Role::Object, b: Role::Receiver }),
        reset("S13", Effect::Recolor { objects: Role::GoalEntities, rgb: [0.18, 0.72, 0.38] }),
        reset("S16", Effect::Camera { camera: "agentview".into(), offset: [0.0; 3], fovy: 1.12 }),
        reset("S17", Effect::ArmOffset { offset: vec![0.035, -0.025, 0.02] }),
    ];
    let mut rt = Runtime::new(&all, 0, "x", env.scene());
    rt.at_reset(&mut env).unwrap();
    let events = rt.take_events();
    assert_eq!(
        events.iter().map(|e| (e.step, e.case.as_str())).collect::<Vec<_>>(),
        [(0, "S04"), (0, "S13"), (0, "S16"), (0, "S17")]
    );
    let (b, p) = (env.entity_pose("bowl_1").unwrap().0, env.entity_pose("plate_1").unwrap().0);
    assert_eq!(([b[0], b[1], b[2]], [p[0], p[1], p[2]]), ([plate[0], plate[1], bowl[2]], [bowl[0], bowl[1], plate[2]]));
    assert!(events[1].detail.contains("bowl_1, cabinet_1"), "{}", events[1].detail);
    assert!((env.model().cam_fovy()[0] - fovy * 1.12).abs() < 1e-9);
    assert!((env.data().qpos()[env.compiled.index.arm_qpos[1]] - q + 0.025).abs() < 1e-12);
}

#[test]
fn props_are_placed_as_its_runtime_places_them_and_leave_at_the_window_s_end() {
    use crate::run::perturb::Placement;
    use rand::SeedableRng;
    let mut env = Env::new(fixture::compiled_with_prop("screen"));
    env.reset_to_state(&fixture::states(0.0), 0, &mut rand_chacha::ChaCha8Rng::seed_from_u64(0)).unwrap();
    let place = |at| Effect::Place { prop: "screen".into(), at };
    // D04: between the camera and the bowl, 0.62 of the way, for 3 steps.
    let d04 = Perturbation {
        case: "D04".into(),
        trigger: Trigger::Step(2),
        window: 3,
        effect: place(Placement::InView { of: Role::Object, fraction: 0.62 }),
    };
    let mut rt = Runtime::new(&[d04], 0, "x", env.scene());
    let camera = env.data().cam_xpos()[env.compiled.index.agentview_camera];
    let bowl = env.entity_position("bowl_1").unwrap();
    let mut at = Vec::new();
    for step in 0..7 {
        rt.before_step(step, &mut env).unwrap();
        at.push(env.entity_position("screen").unwrap());
    }
    assert_eq!(at[1], [0.0, 0.0, -5.0], "out of sight before");
    let expected: [f64; 3] =
        std::array::from_fn(|i| camera[i] + 0.62 * (bowl[i] - camera[i]) - if i == 2 { 0.08 } else { 0.0 });
    assert!((0..3).all(|i| (at[2][i] - expected[i]).abs() < 1e-9), "{:?} vs {expected:?}", at[2]);
    assert_eq!(at[5], [0.0, 0.0, -5.0], "gone at the end");
    assert_eq!(steps(&rt.take_events()), [(2, "start"), (5, "end")]);

    // S03: under the receiver (the plate), which is raised 0.05 m.
    env.reset_to_state(&fixture::states(0.0), 0, &mut rand_chacha::ChaCha8Rng::seed_from_u64(0)).unwrap();
    let plate = env.entity_position("plate_1").unwrap();
    let s03 = Perturbation {
        case: "S03".into(),
        trigger: Trigger::Reset,
        window: 0,
        effect: place(Placement::Under { of: Role::Receiver, raise: 0.05 }),
    };
    let mut rt = Runtime::new(&[s03], 0, "x", env.scene());
    rt.at_reset(&mut env).unwrap();
    assert!((env.entity_position("plate_1").unwrap()[2] - plate[2] - 0.05).abs() < 1e-9);
    assert!((env.entity_position("screen").unwrap()[2] - (plate[2] - 0.01)).abs() < 1e-9);

    // S05: across the path from the bowl to the plate (the same place: any direction will do).
    let s05 = Perturbation {
        case: "S05".into(),
        trigger: Trigger::Reset,
        window: 0,
        effect: place(Placement::Across { fraction: 0.58, aside: 0.035 }),
    };
    let mut rt = Runtime::new(&[s05], 0, "x", env.scene());
    rt.at_reset(&mut env).unwrap();
    assert!(rt.take_events()[0].detail.starts_with("placed screen at"));
}

#[test]
fn a_partial_goal_is_undone_by_moving_its_object_or_its_joint() {
    // The bowl is on the plate, the drawer shut: (On bowl_1 plate_1) holds, (Open ...) not.
    let d20 = Perturbation {
        case: "D20".into(),
        trigger: Trigger::PartialGoal { from: 2 },
        window: 24,
        effect: Effect::Regress,
    };
    let on = |env: &Env| {
        let cs = &env.compiled;
        crate::sim::predicates::State { cs, data: env.data() }.holds(&cs.scene.problem.goal[0])
    };
    let mut env = fixture::env(0.0);
    env.step(&crate::sim::DUMMY_ACTION, |_| {}).unwrap();
    assert!(on(&env), "the fixture's bowl rests on its plate");
    let mut rt = Runtime::new(std::slice::from_ref(&d20), 0, "x", env.scene());
    for step in 0..4 {
        rt.before_step(step, &mut env).unwrap();
    }
    let events = rt.take_events();
    assert_eq!(events[0].step, 2, "{events:?}");
    assert!(events[0].detail.contains("bowl_1 moved by"), "{}", events[0].detail);
    assert!(!on(&env), "undone");

    // The drawer open, the bowl away: the drawer is shut again.
    let mut env = fixture::env(0.0);
    env.set_joint("cabinet_1_drawer_joint", -0.15).unwrap();
    let (_, q) = env.entity_pose("bowl_1").unwrap();
    env.set_entity_pose("bowl_1", [0.2, 0.0, 0.9], q).unwrap();
    let mut rt = Runtime::new(&[d20], 0, "x", env.scene());
    for step in 0..4 {
        rt.before_step(step, &mut env).unwrap();
    }
    let events = rt.take_events();
    assert!(events[0].detail.contains("cabinet_1's joints set to"), "{events:?}");
    let cs = &env.compiled;
    assert!(!crate::sim::predicates::State { cs, data: env.data() }.holds(&cs.scene.problem.goal[1]));
}
