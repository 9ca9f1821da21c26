//! Visual tracks from the simulator: the camera model, the embodiment's 7 gripper keypoints
//! projected into each camera, and a 5×5 grid of wrist-view scene points followed through time.
//!
//! Pixels are those of an upright image of `size`×`size`: u to the right, v down, origin at the
//! top-left pixel's corner (pixel centres at half-integers). Visibility is exact: a ray cast from
//! the camera through MuJoCo's visual geoms (group 1, what the renderer draws) must reach the
//! point before anything else does.

use mujoco_rs::mujoco_c::mj_ray;
use nalgebra::{Matrix3, Vector3};

use crate::sim::env::Env;

/// Pinhole model of a MuJoCo camera at an image size.
#[derive(Debug, Clone, Copy)]
pub struct CameraModel {
    pub pos: Vector3<f64>,
    /// Columns are the camera's x (right), y (up) and z (backwards) axes in the world.
    pub rot: Matrix3<f64>,
    pub focal: f64,
    pub size: usize,
}

impl CameraModel {
    pub fn of(env: &Env, camera_id: usize, size: usize) -> Self {
        let fovy = env.model().cam_fovy()[camera_id].to_radians();
        CameraModel {
            pos: Vector3::from(env.data().cam_xpos()[camera_id]),
            rot: Matrix3::from_row_slice(&env.data().cam_xmat()[camera_id]),
            focal: size as f64 / 2.0 / (fovy / 2.0).tan(),
            size,
        }
    }

    /// The intrinsic matrix `[[f, 0, c], [0, f, c], [0, 0, 1]]` for upright pixels.
    pub fn intrinsics(&self) -> [[f64; 3]; 3] {
        let c = self.size as f64 / 2.0;
        [[self.focal, 0.0, c], [0.0, self.focal, c], [0.0, 0.0, 1.0]]
    }

    /// `(u, v, depth)` of a world point; depth is the distance along the viewing axis.
    pub fn project(&self, p: Vector3<f64>) -> (f64, f64, f64) {
        let d = self.rot.transpose() * (p - self.pos);
        let depth = -d.z;
        let c = self.size as f64 / 2.0;
        (c + self.focal * d.x / depth, c - self.focal * d.y / depth, depth)
    }

    /// The world point at pixel `(u, v)` and viewing depth `depth`.
    pub fn unproject(&self, u: f64, v: f64, depth: f64) -> Vector3<f64> {
        let c = self.size as f64 / 2.0;
        let d = Vector3::new((u - c) / self.focal * depth, -(v - c) / self.focal * depth, -depth);
        self.pos + self.rot * d
    }

    /// Unit direction of the ray through pixel `(u, v)`.
    pub fn ray(&self, u: f64, v: f64) -> Vector3<f64> {
        (self.unproject(u, v, 1.0) - self.pos).normalize()
    }
}

/// The first visual geom a ray from `from` along `dir` hits: `(distance, geom id)`.
fn cast(env: &Env, from: Vector3<f64>, dir: Vector3<f64>) -> Option<(f64, usize)> {
    let groups: [u8; 6] = [0, 1, 0, 0, 0, 0];
    let mut geom = -1i32;
    // SAFETY: plain MuJoCo query on this environment's model and data.
    let dist = unsafe {
        mj_ray(env.model().ffi(), env.data().ffi(), from.as_ptr(), dir.as_ptr(), groups.as_ptr(), 1, -1, &mut geom)
    };
    (geom >= 0).then_some((dist, geom as usize))
}

pub use libero_interface::{TrackPoint, Tracks, ViewTracks};

/// Projects `p` and decides whether the camera sees it: nothing may lie in front of it, except,
/// for a keypoint, the robot's own hand within 5 cm (a point inside a finger is seen where the
/// finger's surface is).
fn visible_point(env: &Env, cam: &CameraModel, p: Vector3<f64>, hand: Option<usize>) -> TrackPoint {
    let (u, v, depth) = cam.project(p);
    // A point in the camera's plane or behind it has no pixel (the wrist camera sits on the
    // flange keypoint); its projection would be ±1e17 px or mirrored.
    if depth <= 1e-6 {
        return [f64::NAN, f64::NAN, 0.0];
    }
    let inside = depth > 0.0 && (0.0..cam.size as f64).contains(&u) && (0.0..cam.size as f64).contains(&v);
    let dist = (p - cam.pos).norm();
    let seen = inside
        && cast(env, cam.pos, (p - cam.pos) / dist).is_none_or(|(hit, geom)| {
            hit >= dist - 0.005
                || (hand.is_some_and(|h| {
                    crate::sim::compiled::in_subtree(env.model(), env.model().geom_bodyid()[geom] as usize, h)
                }) && hit >= dist - 0.05)
        });
    [u, v, if seen { 1.0 } else { 0.0 }]
}

/// The first visual geom's body and the hit point along the ray through pixel `(u, v)`.
pub fn pixel_hit(env: &Env, cam: &CameraModel, u: f64, v: f64) -> Option<(usize, Vector3<f64>)> {
    let dir = cam.ray(u, v);
    cast(env, cam.pos, dir).map(|(d, g)| (env.model().geom_bodyid()[g] as usize, cam.pos + dir * d))
}

/// A scene point attached to a body: `local` is in the body's frame.
#[derive(Debug, Clone, Copy)]
struct Anchor {
    body: usize,
    local: Vector3<f64>,
}

/// Resolved keypoints and the current wrist grid of one environment.
pub struct Tracker {
    keypoints: Vec<(usize, Vector3<f64>)>,
    grid: Vec<Option<Anchor>>,
    size: usize,
}

pub const GRID: usize = 5;

#[derive(Debug, thiserror::Error)]
pub enum TrackError {
    #[error("embodiment '{0}' defines no keypoints; add [[keypoints]] to its spec")]
    NoKeypoints(String),
    #[error(transparent)]
    Camera(#[from] crate::observe::camera::CameraError),
}

fn body_pose(env: &Env, body: usize) -> (Vector3<f64>, Matrix3<f64>) {
    (Vector3::from(env.data().xpos()[body]), Matrix3::from_row_slice(&env.data().xmat()[body]))
}

/// A point fixed in a body, in world coordinates.
pub fn body_point(env: &Env, body: usize, offset: &Vector3<f64>) -> Vector3<f64> {
    let (p, r) = body_pose(env, body);
    p + r * offset
}

impl Tracker {
    pub fn new(env: &Env, size: usize) -> Result<Self, TrackError> {
        let spec = &env.scene().embodiment;
        if spec.keypoints.is_empty() {
            return Err(TrackError::NoKeypoints(spec.name.clone()));
        }
        let keypoints = env.compiled.index.keypoints.iter().map(|(b, o)| (*b, Vector3::from(*o))).collect();
        Ok(Tracker { keypoints, grid: vec![None; GRID * GRID], size })
    }

    /// Re-seeds the wrist grid: the scene points under a uniform 5×5 grid of pixels, attached to
    /// the body each lies on (world points on static geometry stay put).
    pub fn anchor_grid(&mut self, env: &Env) -> Result<(), TrackError> {
        let cam = CameraModel::of(env, crate::observe::camera::mujoco_camera(env, "wrist")?, self.size);
        let step = self.size as f64 / GRID as f64;
        for (i, slot) in self.grid.iter_mut().enumerate() {
            let (u, v) = (step * ((i % GRID) as f64 + 0.5), step * ((i / GRID) as f64 + 0.5));
            let dir = cam.ray(u, v);
            *slot = cast(env, cam.pos, dir).map(|(dist, geom)| {
                let body = env.model().geom_bodyid()[geom] as usize;
                let (bp, br) = body_pose(env, body);
                Anchor { body, local: br.transpose() * (cam.pos + dir * dist - bp) }
            });
        }
        Ok(())
    }

    fn gripper(&self, env: &Env, cam: &CameraModel, points: &[Vector3<f64>]) -> Vec<TrackPoint> {
        points.iter().map(|p| visible_point(env, cam, *p, Some(env.compiled.index.hand_body))).collect()
    }

    /// World positions of the keypoints.
    pub fn keypoint_positions(&self, env: &Env) -> Vec<Vector3<f64>> {
        self.keypoints.iter().map(|(body, offset)| body_point(env, *body, offset)).collect()
    }

    /// Tracks of the current state.
    pub fn observe(&self, env: &Env) -> Result<Tracks, TrackError> {
        let points = self.keypoint_positions(env);
        let view = |name: &str| -> Result<CameraModel, TrackError> {
            Ok(CameraModel::of(env, crate::observe::camera::mujoco_camera(env, name)?, self.size))
        };
        let (agent, wrist) = (view("agentview")?, view("wrist")?);
        let grid = self
            .grid
            .iter()
            .map(|a| match a {
                Some(a) => {
                    let (bp, br) = body_pose(env, a.body);
                    visible_point(env, &wrist, bp + br * a.local, None)
                }
                None => [f64::NAN, f64::NAN, 0.0],
            })
            .collect();
        Ok(Tracks {
            agentview: ViewTracks { gripper: self.gripper(env, &agent, &points), grid: None },
            wrist: ViewTracks { gripper: self.gripper(env, &wrist, &points), grid: Some(grid) },
        })
    }
}

/// The horizon of tracks (the action-chunk length); the wrist grid is re-seeded this often.
pub const HORIZON: u32 = 16;

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;

    use super::*;
    use crate::sim::fixture;

    #[test]
    fn the_camera_model_projects_as_a_pinhole() {
        let env = fixture::env(0.0);
        let cam = CameraModel::of(&env, crate::observe::camera::mujoco_camera(&env, "agentview").unwrap(), 128);
        // fovy 45°: f = 64 / tan(22.5°).
        assert!((cam.focal - 64.0 / 22.5f64.to_radians().tan()).abs() < 1e-9);
        // The point 1 m along the viewing axis is the image centre, 1 m deep.
        let ahead = cam.pos - cam.rot.column(2).into_owned();
        let (u, v, d) = cam.project(ahead);
        assert!((u - 64.0).abs() < 1e-9 && (v - 64.0).abs() < 1e-9 && (d - 1.0).abs() < 1e-12);
        // A point up in the camera frame is above the centre (smaller v); unproject inverts project.
        let p = Vector3::new(0.45, 0.1, 0.9);
        let (u, v, d) = cam.project(p);
        assert!((cam.unproject(u, v, d) - p).norm() < 1e-12);
        assert!(cam.project(ahead + cam.rot.column(1).into_owned() * 0.1).1 < 64.0);
    }

    #[test]
    fn a_point_at_or_behind_the_camera_has_no_pixel() {
        let env = fixture::env(0.0);
        // The fixture's hand camera sits at the hand body's origin, where the flange keypoint is.
        let tracks = Tracker::new(&env, 64).unwrap().observe(&env).unwrap();
        let flange = tracks.wrist.gripper[0];
        assert!(flange[0].is_nan() && flange[1].is_nan() && flange[2] == 0.0, "{flange:?}");
        assert!(tracks.agentview.gripper[0][0].is_finite());
    }

    #[test]
    fn keypoints_follow_their_bodies() {
        let mut env = fixture::env(0.0);
        let tracker = Tracker::new(&env, 64).unwrap();
        let before = tracker.keypoint_positions(&env);
        let hand = env.compiled.index.hand_body;
        assert_eq!(before[0], Vector3::from(env.data().xpos()[hand]), "the flange is the hand body's origin");
        env.set_arm_joints(&[0.5, 0.6, -0.9]);
        let after = tracker.keypoint_positions(&env);
        // Turning the base by 0.5 rad about z keeps the height and the distance to the z axis.
        let radius = |p: &Vector3<f64>| p.xy().norm();
        assert!((after[0].z - before[0].z).abs() < 1e-9 && (radius(&after[0]) - radius(&before[0])).abs() < 1e-9);
        assert!((after[0] - before[0]).norm() > 0.05);
    }
}
