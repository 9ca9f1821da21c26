//! Edits to an episode's own copy of the model, the way LIBERO and LIBERO-Plus write into
//! `env.sim.model`: fixture poses at reset, camera poses and lights for variations, and the
//! burner sites that follow a stove's state. What variations change is restored from
//! [`Pristine`] at every reset.
//!
//! SAFETY (of every function here): `m` is an `Env`'s own model copy, which no other thread
//! reads, and no Rust slice into its arrays is alive while it is written; indices are in range
//! because they were resolved on this model.

use mujoco_rs::mujoco_c::mjModel;

#[derive(Debug, Clone)]
pub(crate) struct Pristine {
    cam_pos: Vec<f64>,
    cam_quat: Vec<f64>,
    light_pos: Vec<f64>,
    light_diffuse: Vec<f32>,
    light_specular: Vec<f32>,
    light_ambient: Vec<f32>,
    cam_fovy: Vec<f64>,
    geom_rgba: Vec<f32>,
    body_pos: Vec<f64>,
    body_quat: Vec<f64>,
}

impl Pristine {
    /// SAFETY (of the reads and writes): MuJoCo's arrays are plain C memory of this Env's own
    /// model copy, sized by the model's counts; no Rust slice into them is alive meanwhile.
    pub(crate) fn read(m: &mjModel) -> Self {
        let (nc, nl, ng, nb) = (m.ncam as usize, m.nlight as usize, m.ngeom as usize, m.nbody as usize);
        unsafe {
            Pristine {
                cam_pos: std::slice::from_raw_parts(m.cam_pos, 3 * nc).to_vec(),
                cam_quat: std::slice::from_raw_parts(m.cam_quat, 4 * nc).to_vec(),
                light_pos: std::slice::from_raw_parts(m.light_pos, 3 * nl).to_vec(),
                light_diffuse: std::slice::from_raw_parts(m.light_diffuse, 3 * nl).to_vec(),
                light_specular: std::slice::from_raw_parts(m.light_specular, 3 * nl).to_vec(),
                light_ambient: std::slice::from_raw_parts(m.light_ambient, 3 * nl).to_vec(),
                cam_fovy: std::slice::from_raw_parts(m.cam_fovy, nc).to_vec(),
                geom_rgba: std::slice::from_raw_parts(m.geom_rgba, 4 * ng).to_vec(),
                body_pos: std::slice::from_raw_parts(m.body_pos, 3 * nb).to_vec(),
                body_quat: std::slice::from_raw_parts(m.body_quat, 4 * nb).to_vec(),
            }
        }
    }

    pub(crate) fn restore(&self, m: &mjModel) {
        unsafe {
            std::ptr::copy_nonoverlapping(self.cam_pos.as_ptr(), m.cam_pos, self.cam_pos.len());
            std::ptr::copy_nonoverlapping(self.cam_quat.as_ptr(), m.cam_quat, self.cam_quat.len());
            std::ptr::copy_nonoverlapping(self.light_pos.as_ptr(), m.light_pos, self.light_pos.len());
            std::ptr::copy_nonoverlapping(self.light_diffuse.as_ptr(), m.light_diffuse, self.light_diffuse.len());
            std::ptr::copy_nonoverlapping(self.light_specular.as_ptr(), m.light_specular, self.light_specular.len());
            std::ptr::copy_nonoverlapping(self.light_ambient.as_ptr(), m.light_ambient, self.light_ambient.len());
            std::ptr::copy_nonoverlapping(self.cam_fovy.as_ptr(), m.cam_fovy, self.cam_fovy.len());
            std::ptr::copy_nonoverlapping(self.geom_rgba.as_ptr(), m.geom_rgba, self.geom_rgba.len());
            std::ptr::copy_nonoverlapping(self.body_pos.as_ptr(), m.body_pos, self.body_pos.len());
            std::ptr::copy_nonoverlapping(self.body_quat.as_ptr(), m.body_quat, self.body_quat.len());
        }
    }
}

/// Puts body `body` at a pose (LIBERO writes `model.body_pos/body_quat` for fixtures at reset).
pub(crate) unsafe fn set_body_pose(m: *mut mjModel, body: usize, pos: [f64; 3], quat: [f64; 4]) {
    unsafe {
        let m = &*m;
        std::slice::from_raw_parts_mut(m.body_pos.add(3 * body), 3).copy_from_slice(&pos);
        std::slice::from_raw_parts_mut(m.body_quat.add(4 * body), 4).copy_from_slice(&quat);
    }
}

/// Moves camera `id`. LIBERO-Plus's `_setup_camera` writes the pose into the arena's XML before
/// compiling; a pose given here must be the compiled one (rounded as written, the quaternion
/// normalised: `CameraView::compiled_pose`), which is what MuJoCo would have put in `cam_pos` and
/// `cam_quat`.
pub(crate) unsafe fn set_camera_pose(m: *mut mjModel, id: usize, pos: [f64; 3], quat: [f64; 4]) {
    unsafe {
        let m = &*m;
        std::slice::from_raw_parts_mut(m.cam_pos.add(3 * id), 3).copy_from_slice(&pos);
        std::slice::from_raw_parts_mut(m.cam_quat.add(4 * id), 4).copy_from_slice(&quat);
    }
}

/// Scales every light's diffuse and specular colour by `intensity × color` and moves it by
/// `offset` (LIBERO-Plus's light variations).
pub(crate) unsafe fn scale_lights(m: *mut mjModel, intensity: f64, color: [f64; 3], offset: [f64; 3]) {
    unsafe {
        let m = &*m;
        for l in 0..m.nlight as usize {
            for c in 0..3 {
                let k = (intensity * color[c]) as f32;
                *m.light_diffuse.add(3 * l + c) *= k;
                *m.light_specular.add(3 * l + c) *= k;
                *m.light_pos.add(3 * l + c) += offset[c];
            }
        }
    }
}

/// Moves camera `id` by `delta` and scales its vertical field of view by `fovy`, clipped to
/// 20–100° (LIBERO-PRO 2.0's `_offset_camera` and S16's `cam_fovy × 1.12`).
pub(crate) unsafe fn shift_camera(m: *mut mjModel, id: usize, delta: [f64; 3], fovy: f64) {
    unsafe {
        let m = &*m;
        for (c, d) in delta.iter().enumerate() {
            *m.cam_pos.add(3 * id + c) += d;
        }
        if fovy != 1.0 {
            let f = m.cam_fovy.add(id);
            *f = (*f * fovy).clamp(20.0, 100.0);
        }
    }
}

/// Scales every light's diffuse and ambient colour by `factor` (LIBERO-PRO 2.0's
/// `_set_lighting`).
pub(crate) unsafe fn dim_lights(m: *mut mjModel, factor: f64) {
    unsafe {
        let m = &*m;
        for k in 0..3 * m.nlight as usize {
            *m.light_diffuse.add(k) *= factor as f32;
            *m.light_ambient.add(k) *= factor as f32;
        }
    }
}

/// Geom `geom`'s colour.
pub(crate) unsafe fn geom_rgba(m: *const mjModel, geom: usize) -> [f32; 4] {
    unsafe { std::array::from_fn(|c| *(*m).geom_rgba.add(4 * geom + c)) }
}

/// Sets geom `geom`'s red, green and blue, keeping its alpha.
pub(crate) unsafe fn set_geom_rgb(m: *mut mjModel, geom: usize, rgb: [f32; 3]) {
    unsafe { std::slice::from_raw_parts_mut((*m).geom_rgba.add(4 * geom), 3).copy_from_slice(&rgb) }
}

/// Shows or hides sites by the sign trick robosuite uses (a visible site has positive alpha).
pub(crate) unsafe fn show_sites(m: *mut mjModel, sites: &[(usize, bool)]) {
    unsafe {
        let m = &*m;
        for &(site, lit) in sites {
            let alpha = m.site_rgba.add(4 * site + 3);
            if (*alpha > 0.0) != lit {
                *alpha = 1.0 - *alpha;
            }
        }
    }
}
