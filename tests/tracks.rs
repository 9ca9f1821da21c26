//! Ground-truth visual tracks on a real scene: projection, gripper keypoints, scene points.

mod common;

use libero_core::observe::camera::mujoco_camera;
use libero_core::observe::tracks::{CameraModel, Tracker, pixel_hit};
use libero_core::sim::env::{DUMMY_ACTION, Env};

const SIZE: usize = 256;

fn camera(env: &Env, name: &str) -> CameraModel {
    CameraModel::of(env, mujoco_camera(env, name).unwrap(), SIZE)
}

#[test]
fn projection_round_trips_and_lands_on_the_gripper() {
    for embodiment in ["panda", "ur5e"] {
        let mut env = common::env_for("libero_goal/put_the_bowl_on_the_plate", embodiment, &[]);
        for _ in 0..10 {
            env.step(&DUMMY_ACTION, |_| {}).unwrap();
        }
        let hand = env.compiled.index.hand_body;
        let tracker = Tracker::new(&env, SIZE).unwrap();
        let tracks = tracker.observe(&env).unwrap();
        let points = tracker.keypoint_positions(&env);
        for (view, name) in [(&tracks.agentview, "agentview"), (&tracks.wrist, "wrist")] {
            let cam = camera(&env, name);
            for (k, (t, p)) in view.gripper.iter().zip(&points).enumerate() {
                let (u, v, d) = cam.project(*p);
                let back = cam.unproject(u, v, d);
                assert!((back - p).norm() < 1e-9, "{embodiment} {name}: unproject(project(p)) != p");
                if t[2] == 1.0 && k != 2 {
                    // A visible keypoint (the TCP, between the fingers, excepted) sits on the
                    // gripper's pixels: the ray through its pixel first hits the hand or gripper.
                    let (body, _) = pixel_hit(&env, &cam, t[0], t[1])
                        .unwrap_or_else(|| panic!("{embodiment} {name} keypoint {k}: ray hits nothing"));
                    assert!(
                        libero_core::sim::compiled::in_subtree(env.model(), body, hand),
                        "{embodiment} {name} keypoint {k} at ({:.1}, {:.1}) shows body {body}",
                        t[0],
                        t[1]
                    );
                }
            }
            assert!(
                view.gripper.iter().filter(|t| t[2] == 1.0).count() >= 2,
                "{embodiment} {name}: most keypoints hidden: {:?}",
                view.gripper
            );
        }
        let k = cam_intr(&camera(&env, "agentview"));
        assert!((k - SIZE as f64 / 2.0 / (22.5f64).to_radians().tan()).abs() < 1e-9, "agentview fovy is 45°");
    }
}

fn cam_intr(c: &CameraModel) -> f64 {
    c.intrinsics()[0][0]
}

#[test]
fn wrist_keypoints_ride_with_the_camera_agentview_ones_follow_the_hand() {
    let mut env = common::env_for("libero_goal/put_the_bowl_on_the_plate", "panda", &[]);
    for _ in 0..10 {
        env.step(&DUMMY_ACTION, |_| {}).unwrap();
    }
    let tracker = Tracker::new(&env, SIZE).unwrap();
    let before = tracker.observe(&env).unwrap();
    for _ in 0..10 {
        env.step(&[0.6, -0.4, 0.3, 0.0, 0.0, 0.2, -1.0], |_| {}).unwrap();
    }
    let after = tracker.observe(&env).unwrap();
    // Keypoints inside the image in both states (the flange sits behind the wrist camera).
    let inside = |t: &[f64; 3]| (0.0..SIZE as f64).contains(&t[0]) && (0.0..SIZE as f64).contains(&t[1]);
    let shift = |a: &[[f64; 3]], b: &[[f64; 3]]| {
        a.iter()
            .zip(b)
            .filter(|(x, y)| inside(x) && inside(y))
            .map(|(x, y)| ((x[0] - y[0]).powi(2) + (x[1] - y[1]).powi(2)).sqrt())
            .fold(0.0, f64::max)
    };
    assert!(shift(&before.wrist.gripper, &after.wrist.gripper) < 2.0, "wrist keypoints moved");
    assert!(
        shift(&before.agentview.gripper, &after.agentview.gripper) > 10.0,
        "agentview keypoints did not follow the hand"
    );
}

#[test]
fn scene_points_stay_on_static_geometry_and_move_with_objects() {
    let mut env = common::env_for("libero_goal/put_the_bowl_on_the_plate", "panda", &[]);
    for _ in 0..10 {
        env.step(&DUMMY_ACTION, |_| {}).unwrap();
    }
    let mut tracker = Tracker::new(&env, SIZE).unwrap();
    tracker.anchor_grid(&env).unwrap();
    let wrist = camera(&env, "wrist");
    // The points under each grid pixel now, and which body they are on.
    let step = SIZE as f64 / 5.0;
    let seeds: Vec<_> = (0..25)
        .map(|i| pixel_hit(&env, &wrist, step * ((i % 5) as f64 + 0.5), step * ((i / 5) as f64 + 0.5)))
        .collect();
    for _ in 0..8 {
        env.step(&[0.4, 0.3, 0.2, 0.0, 0.0, 0.0, -1.0], |_| {}).unwrap();
    }
    let grid = tracker.observe(&env).unwrap().wrist.grid.unwrap();
    let moved_cam = camera(&env, "wrist");
    let mut checked = 0;
    for (g, seed) in grid.iter().zip(&seeds) {
        let Some((body, point)) = seed else { continue };
        if env.model().body_weldid()[*body] != 0 || g[2] != 1.0 {
            continue;
        }
        // A static point re-projects to the pixel where that same point now renders.
        let (_, hit) = pixel_hit(&env, &moved_cam, g[0], g[1]).unwrap();
        assert!((hit - point).norm() < 0.005, "static point {point:?} re-projects onto {hit:?}");
        checked += 1;
    }
    assert!(checked > 0, "no grid point on static geometry stayed visible");

    // Points on the bowl move with it.
    let bowl = env.scene().objects.iter().position(|o| o.name == "akita_black_bowl_1").unwrap();
    let bowl_body = env.compiled.index.objects[bowl].body;
    // After a step the kinematics lag one substep (as in LIBERO); settle them so that only the
    // bowl moves below.
    env.forward();
    let mut tracker = Tracker::new(&env, SIZE).unwrap();
    tracker.anchor_grid(&env).unwrap();
    let before = tracker.observe(&env).unwrap().wrist.grid.unwrap();
    let cam = camera(&env, "wrist");
    let bodies: Vec<Option<usize>> = (0..25)
        .map(|i| pixel_hit(&env, &cam, step * ((i % 5) as f64 + 0.5), step * ((i / 5) as f64 + 0.5)).map(|(b, _)| b))
        .collect();
    let (p, q) = env.object_pose("akita_black_bowl_1").unwrap();
    env.set_object_pose("akita_black_bowl_1", [p[0] + 0.03, p[1], p[2]], q).unwrap();
    let after = tracker.observe(&env).unwrap().wrist.grid.unwrap();
    for i in 0..25 {
        let d = ((before[i][0] - after[i][0]).powi(2) + (before[i][1] - after[i][1]).powi(2)).sqrt();
        if bodies[i] == Some(bowl_body) {
            assert!(d > 3.0, "grid point {i} on the bowl did not move");
        } else if bodies[i].is_some_and(|b| env.model().body_weldid()[b] == 0) {
            assert!(d < 1e-9, "grid point {i} on static geometry moved");
        }
    }
}

/// Asks for tracks and predicts that every point stays where it is while holding still.
struct StillPredictor {
    saw_tracks: bool,
}

impl libero_interface::Policy for StillPredictor {
    fn needs(&self) -> libero_interface::Needs {
        libero_interface::Needs { cameras: vec![], image_size: 128, tracks: true, ..Default::default() }
    }
    fn reset(&mut self, _: &libero_interface::TaskInfo, _: u64) -> Result<(), libero_interface::PolicyError> {
        Ok(())
    }
    fn act(
        &mut self,
        obs: &libero_interface::Observation,
    ) -> Result<libero_interface::ActionChunk, libero_interface::PolicyError> {
        let t = obs.tracks.as_ref().expect("tracks were asked for");
        self.saw_tracks = true;
        let hold = |v: &libero_interface::ViewTracks| v.points().map(|p| vec![[p[0], p[1]]; 5]).collect::<Vec<_>>();
        let tracks = [("agentview".to_string(), hold(&t.agentview)), ("wrist".to_string(), hold(&t.wrist))].into();
        Ok(libero_interface::ActionChunk { actions: vec![DUMMY_ACTION; 5], tracks: Some(tracks), ..Default::default() })
    }
}

#[test]
fn episodes_score_predicted_tracks() {
    let (mut env, started) = common::episode_for("libero_goal/put_the_bowl_on_the_plate", "panda", &[]);
    let mut policy = StillPredictor { saw_tracks: false };
    let needs = libero_interface::Policy::needs(&policy);
    let protocol = libero_core::run::episode::Protocol { wait_steps: 10, replan: 5, max_steps: 20 };
    let out = libero_core::run::episode::run(
        &mut env,
        None,
        &mut policy,
        &needs,
        &started,
        &protocol,
        libero_core::run::episode::on_step(|_, _, _| {}),
    );
    assert!(policy.saw_tracks && out.error.is_none());
    let (err, delta) = out.tracks.expect("tracks were scored");
    // Holding still, the points barely move: small error, most within TAP-Vid's thresholds.
    assert!(err < 2.0 && delta > 0.6, "error {err} px, δ_avg {delta}");
}
