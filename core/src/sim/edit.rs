//! Edits to an episode's own copy of the model, the way LIBERO and LIBERO-Plus write into
//! `env.sim.model`: fixture poses at reset, camera poses and lights for variations, and the
//! burner sites that follow a stove's state. What variations change is restored from
//! [`Pristine`] at every reset.

use mujoco_rs::mujoco_c::mjModel;
use mujoco_rs::prelude::*;

use crate::sim::compiled::id_of;
use crate::sim::env::{Env, EnvError};

#[derive(Debug, Clone)]
pub(crate) struct Pristine {
    cam_pos: Vec<f64>,
    cam_quat: Vec<f64>,
    light_pos: Vec<f64>,
    light_diffuse: Vec<f32>,
    light_specular: Vec<f32>,
}

impl Pristine {
    /// SAFETY (of the reads and writes): MuJoCo's arrays are plain C memory of this Env's own
    /// model copy, sized by the model's counts; no Rust slice into them is alive meanwhile.
    pub(crate) fn read(m: &mjModel) -> Self {
        let (nc, nl) = (m.ncam as usize, m.nlight as usize);
        unsafe {
            Pristine {
                cam_pos: std::slice::from_raw_parts(m.cam_pos, 3 * nc).to_vec(),
                cam_quat: std::slice::from_raw_parts(m.cam_quat, 4 * nc).to_vec(),
                light_pos: std::slice::from_raw_parts(m.light_pos, 3 * nl).to_vec(),
                light_diffuse: std::slice::from_raw_parts(m.light_diffuse, 3 * nl).to_vec(),
                light_specular: std::slice::from_raw_parts(m.light_specular, 3 * nl).to_vec(),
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
        }
    }
}

impl Env {
    /// Moves a fixture (parity tests replay the poses Python LIBERO sampled).
    pub fn place_fixture(&mut self, name: &str, pos: [f64; 3], quat: [f64; 4]) -> Result<(), EnvError> {
        let scene = &self.compiled.scene;
        let k = scene.objects.iter().position(|o| o.name == name && o.is_fixture).ok_or_else(|| {
            EnvError::UnknownObject(name.to_string(), scene.objects.iter().map(|o| o.name.as_str()).collect::<Vec<_>>().join(", "))
        })?;
        self.set_fixture_pose(k, pos, quat);
        self.forward();
        self.sample_proprio();
        Ok(())
    }

    /// Puts fixture `k` (an index into the scene's objects) at a pose, as LIBERO writes
    /// `model.body_pos/body_quat` at reset.
    pub(crate) fn set_fixture_pose(&mut self, k: usize, pos: [f64; 3], quat: [f64; 4]) {
        let body = self.compiled.index.objects[k].body;
        // SAFETY: the model is this Env's own copy (see `new`) and no Rust slice into its
        // arrays is alive while we write.
        unsafe {
            let m = &*self.model_ptr();
            for i in 0..3 {
                *m.body_pos.add(3 * body + i) = pos[i];
            }
            for i in 0..4 {
                *m.body_quat.add(4 * body + i) = quat[i];
            }
        }
    }

    /// Scales every light's diffuse and specular colour by `intensity × color` and moves it by
    /// `offset` (light variations).
    pub fn scale_lights(&mut self, intensity: f64, color: [f64; 3], offset: [f64; 3]) {
        // SAFETY: see `Pristine`.
        unsafe {
            let m = &*self.model_ptr();
            for l in 0..m.nlight as usize {
                for c in 0..3 {
                    let k = (intensity * color[c]) as f32;
                    *m.light_diffuse.add(3 * l + c) *= k;
                    *m.light_specular.add(3 * l + c) *= k;
                    *m.light_pos.add(3 * l + c) += offset[c];
                }
            }
        }
        self.forward();
    }

    /// Moves a world-fixed camera (`agentview` viewpoint variations).
    pub fn set_camera_pose(&mut self, name: &str, pos: [f64; 3], quat: [f64; 4]) -> Result<(), EnvError> {
        let id = id_of(self.model(), MjtObj::mjOBJ_CAMERA, name).ok_or_else(|| EnvError::UnknownCamera(name.to_string()))?;
        // SAFETY: this Env's own model copy (see `new`); no Rust slice into its arrays is alive.
        unsafe {
            let m = &*self.model_ptr();
            for i in 0..3 {
                *m.cam_pos.add(3 * id + i) = pos[i];
            }
            for i in 0..4 {
                *m.cam_quat.add(4 * id + i) = quat[i];
            }
        }
        self.forward();
        Ok(())
    }

    /// LIBERO's `_post_process`: a stove's burner site shows while the stove is on.
    pub(crate) fn update_visual_state(&mut self) {
        let scene = &self.compiled.scene;
        let qpos = self.data().qpos();
        let mut updates = Vec::new();
        for (obj, ix) in scene.objects.iter().zip(&self.compiled.index.objects) {
            if ix.visual_sites.is_empty() {
                continue;
            }
            let Some(on) = &obj.info.turnon else { continue };
            let lit = ix.joint_qpos.iter().any(|&a| on.holds(qpos[a]));
            updates.extend(ix.visual_sites.iter().map(|&s| (s, lit)));
        }
        // SAFETY: this Env's own model copy; no Rust slice into site_rgba is alive.
        unsafe {
            let m = &*self.model_ptr();
            for (site, lit) in updates {
                let alpha = m.site_rgba.add(4 * site + 3);
                if (*alpha > 0.0) != lit {
                    *alpha = 1.0 - *alpha;
                }
            }
        }
    }
}
