//! Where a prop goes, as LIBERO-PRO 2.0's runtime computes it (`apply_static`,
//! `before_simulation_step`, `_camera_occluder_pose`).

use super::{Placement, Role};
use crate::sim::{Env, EnvError};
use crate::task::goal::Goal;

/// A rotation about the vertical (`_yaw_quaternion`).
pub(super) fn yaw(angle: f64) -> [f64; 4] {
    let (s, c) = (angle / 2.0).sin_cos();
    [c, 0.0, 0.0, s]
}

fn position(env: &Env, name: &str) -> Result<[f64; 3], EnvError> {
    env.entity_position(name).ok_or_else(|| EnvError::UnknownObject(name.to_string(), "the scene".into()))
}

fn first(goal: &Goal, role: &Role) -> String {
    goal.resolve(role).into_iter().next().unwrap_or_default()
}

/// The prop's pose for `at`, and the entity it was placed by (a static placement keeps clear of
/// the others but that one). `Under` raises its entity first.
pub(super) fn pose(goal: &Goal, at: &Placement, env: &mut Env) -> Result<([f64; 3], [f64; 4], String), EnvError> {
    Ok(match at {
        Placement::Under { of, raise } => {
            let of = first(goal, of);
            let (p, q) = env.entity_pose(&of)?;
            env.set_entity_pose(&of, [p[0], p[1], p[2] + raise], q)?;
            ([p[0], p[1], p[2] - 0.01], yaw(0.0), of)
        }
        Placement::Across { fraction, aside } => {
            let object = first(goal, &Role::Object);
            let (t, r) = (position(env, &object)?, position(env, &first(goal, &Role::Destination))?);
            let (dx, dy) = (r[0] - t[0], r[1] - t[1]);
            let n = dx.hypot(dy);
            let (ux, uy) = if n < 1e-6 { (0.0, 1.0) } else { (dx / n, dy / n) };
            let mut p: [f64; 3] = std::array::from_fn(|i| t[i] + fraction * (r[i] - t[i]));
            p[0] -= uy * aside;
            p[1] += ux * aside;
            (p, yaw(uy.atan2(ux) + std::f64::consts::FRAC_PI_2), object)
        }
        Placement::Beside { of, offset } => {
            let of = first(goal, of);
            let p = position(env, &of)?;
            (std::array::from_fn(|i| p[i] + offset[i]), yaw(0.0), of)
        }
        Placement::InView { of, fraction } => {
            let of = first(goal, of);
            let t = position(env, &of)?;
            let c = env.data().cam_xpos()[env.compiled.index.agentview_camera];
            let mut p: [f64; 3] = std::array::from_fn(|i| c[i] + fraction * (t[i] - c[i]));
            let (nx, ny) = (c[0] - p[0], c[1] - p[1]);
            p[2] -= 0.08;
            (p, yaw((-nx).atan2(ny)), of)
        }
    })
}
