//! Geoms wholly outside a camera's view left out of its frame. MuJoCo hands OpenGL every geom
//! and lets it clip; on a software rasterizer a geom behind the camera still costs its
//! vertices. The wrist camera sees a small part of the scene (about a quarter of LIBERO's faces
//! lie outside its view). A geom whose bounding sphere (MuJoCo's `geom_rbound` about the geom's
//! frame) lies outside one plane of the view frustum draws no fragment, so leaving it out changes
//! no pixel.

use mujoco_rs::mujoco_c::{mjtGeom, mjtRndFlag, mjvGLCamera, mjvGeom, mjvScene};

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// Whether a sphere lies wholly outside the view of `cam` (mono, as `mjr_render` sets its view
/// in `setView`: `mjr_lookAt(pos, forward, up)` and `glFrustum`/`glOrtho` over the frustum).
pub(crate) fn outside(cam: &mjvGLCamera, aspect: f32, center: [f32; 3], radius: f32) -> bool {
    let d = [0, 1, 2].map(|k| center[k] - cam.pos[k]);
    let right = cross(cam.forward, cam.up);
    let (x, y, z) = (dot(d, right), dot(d, cam.up), dot(d, cam.forward));
    let half = if cam.frustum_width != 0.0 {
        cam.frustum_width
    } else {
        0.5 * aspect * (cam.frustum_top - cam.frustum_bottom)
    };
    let (left, right, bottom, top) =
        (cam.frustum_center - half, cam.frustum_center + half, cam.frustum_bottom, cam.frustum_top);
    // A margin for rounding: only what is clearly outside is left out.
    let r = radius * 1.01 + 1e-3;
    if z + r < cam.frustum_near || z - r > cam.frustum_far {
        return true;
    }
    let n = cam.frustum_near;
    // Signed distances to the side planes, positive outside.
    let side = |a: f32, edge: f32, sign: f32| sign * (a * n - edge * z) / (n * n + edge * edge).sqrt();
    if cam.orthographic != 0 {
        return x - r > right || x + r < left || y - r > top || y + r < bottom;
    }
    side(x, right, 1.0) > r || side(x, left, -1.0) > r || side(y, top, 1.0) > r || side(y, bottom, -1.0) > r
}

/// Whether `mjr_render` will draw a reflection in `scn` (`isReflective`: a plane or box with
/// reflectance, the reflection flag on): the reflection shows every geom, in view or not, and
/// the moving ones on the reflecting surface.
pub(crate) fn reflects(scn: &mjvScene, geoms: &[mjvGeom]) -> bool {
    let reflective = |g: &mjvGeom| {
        (g.type_ == mjtGeom::mjGEOM_PLANE as i32 || g.type_ == mjtGeom::mjGEOM_BOX as i32)
            && g.reflectance > 0.0
            && g.rgba[3] >= 0.995
    };
    scn.flags[mjtRndFlag::mjRND_REFLECTION as usize] != 0 && geoms.iter().any(reflective)
}

/// Whether `mjr_render` will draw shadows in `scn`: its shadow pass draws every geom of the scene
/// from each shadow-casting light, so a geom outside the camera's view may still darken what is
/// in it (LIBERO-Plus's shifted cameras see the floor in the shadow of geoms they do not see).
pub(crate) fn casts_shadows(scn: &mjvScene) -> bool {
    scn.flags[mjtRndFlag::mjRND_SHADOW as usize] != 0
        && scn.lights[..scn.nlight.clamp(0, scn.lights.len() as i32) as usize].iter().any(|l| l.castshadow != 0)
}

/// Removes from `scn` the geoms outside its camera's view, keeping the order of the rest.
/// Planes (unbounded) always stay; nothing is removed from a scene with a reflective geom, whose
/// reflection shows what lies outside the view (the kitchen tables), nor from one with shadows
/// ([`casts_shadows`]).
///
/// # Safety
/// `scn.geoms` holds `scn.ngeom` geoms.
pub(crate) unsafe fn cull(scn: &mut mjvScene, aspect: f32) {
    let geoms = unsafe { std::slice::from_raw_parts_mut(scn.geoms, scn.ngeom.max(0) as usize) };
    if scn.stereo != 0 || scn.enabletransform != 0 || reflects(scn, geoms) || casts_shadows(scn) {
        return;
    }
    let cam = scn.camera[0].clone();
    let keep = |g: &mjvGeom| {
        g.type_ == mjtGeom::mjGEOM_PLANE as i32 || g.modelrbound <= 0.0 || !outside(&cam, aspect, g.pos, g.modelrbound)
    };
    let mut n = 0;
    for i in 0..geoms.len() {
        if keep(&geoms[i]) {
            if n != i {
                geoms[n] = geoms[i].clone();
            }
            n += 1;
        }
    }
    scn.ngeom = n as i32;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spheres_outside_any_plane_of_the_frustum_are_outside() {
        // Looking along +x from the origin, z up, 90° vertical field of view, near 0.1, far 10.
        let cam = mjvGLCamera {
            pos: [0.0; 3],
            forward: [1.0, 0.0, 0.0],
            up: [0.0, 0.0, 1.0],
            frustum_center: 0.0,
            frustum_width: 0.0,
            frustum_bottom: -0.1,
            frustum_top: 0.1,
            frustum_near: 0.1,
            frustum_far: 10.0,
            orthographic: 0,
        };
        let out = |c: [f32; 3], r: f32| outside(&cam, 1.0, c, r);
        assert!(!out([2.0, 0.0, 0.0], 0.1));
        assert!(out([-1.0, 0.0, 0.0], 0.5), "behind the camera");
        assert!(out([20.0, 0.0, 0.0], 1.0), "beyond far");
        assert!(!out([2.0, 0.0, 2.5], 0.5), "straddles the top plane");
        assert!(out([2.0, 0.0, 3.0], 0.5), "above the top plane");
        assert!(out([2.0, 3.0, 0.0], 0.5), "left of the view");
        assert!(!out([2.0, -2.2, 0.0], 0.5), "straddles the right plane");
        assert!(!out([-0.05, 0.0, 0.0], 0.2), "around the eye");
    }
}
