//! What LIBERO-PRO 2.0's perturbation runtime (`nonphysical_perturbations.py`, commit 0445f96)
//! changes in the simulator: an entity's pose by name (a movable object through its free joint,
//! a fixture through its body pose: `_set_entity_pose`), a move to a collision-clear place near
//! the one asked for (`_safe_offset_pose`), the arm's joints (S17), colours (S13, S14), lights
//! (S14, D09) and a camera (S15, S16, D07). All of it is on this Env's own model copy and state,
//! and what it writes into the model is restored at the next reset ([`crate::sim::edit`]).

use mujoco_rs::prelude::*;

use crate::sim::compiled::{id_of, in_subtree};
use crate::sim::edit;
use crate::sim::env::{Env, EnvError};

/// The gap to every other entity a moved one must keep, in the plane (`minimum_gap`).
const MINIMUM_GAP: f64 = 0.08;

impl Env {
    /// The body of a scene entity: an object or fixture by name, or the arena's table
    /// (`main_table`; robosuite names its body `table`, `_entity_body_id`).
    fn entity_body(&self, name: &str) -> Option<usize> {
        let objects = &self.compiled.scene.objects;
        if let Some(k) = objects.iter().position(|o| o.name == name) {
            return Some(self.compiled.index.objects[k].body);
        }
        let candidates: &[&str] = if name == "main_table" { &["table", "main_table"] } else { &[name] };
        candidates.iter().find_map(|n| id_of(self.model(), MjtObj::mjOBJ_BODY, n))
    }

    /// A scene entity's world position: an object's or fixture's body, or a region's site.
    pub fn entity_position(&self, name: &str) -> Option<[f64; 3]> {
        if let Some(b) = self.entity_body(name) {
            return Some(self.data().xpos()[b]);
        }
        let r = self.compiled.scene.regions.iter().position(|r| r.name == name)?;
        Some(self.data().site_xpos()[self.compiled.index.regions[r].site])
    }

    fn unknown(&self, name: &str) -> EnvError {
        let names: Vec<&str> = self.compiled.scene.objects.iter().map(|o| o.name.as_str()).collect();
        EnvError::UnknownObject(name.to_string(), names.join(", "))
    }

    /// A scene entity's world pose `(position, quaternion [w, x, y, z])`.
    pub fn entity_pose(&self, name: &str) -> Result<([f64; 3], [f64; 4]), EnvError> {
        let b = self.entity_body(name).ok_or_else(|| self.unknown(name))?;
        Ok((self.data().xpos()[b], self.data().xquat()[b]))
    }

    /// Puts an object or fixture at a world pose: a movable object through its free joint (its
    /// velocity kept, as `set_joint_qpos` keeps it), a fixture (welded to the world) through its
    /// body pose.
    pub fn set_entity_pose(&mut self, name: &str, pos: [f64; 3], quat: [f64; 4]) -> Result<(), EnvError> {
        let Some(k) = self.compiled.scene.objects.iter().position(|o| o.name == name) else {
            // A prop (or the table): welded to the world.
            let b = self.entity_body(name).ok_or_else(|| self.unknown(name))?;
            // SAFETY: this Env's own model copy (see `edit`).
            unsafe { edit::set_body_pose(self.model_ptr(), b, pos, quat) };
            self.forward();
            return Ok(());
        };
        let Some((qa, _)) = self.compiled.index.objects[k].free else {
            return self.place_fixture(name, pos, quat);
        };
        let qpos = self.data_mut().qpos_mut();
        qpos[qa..qa + 3].copy_from_slice(&pos);
        qpos[qa + 3..qa + 7].copy_from_slice(&quat);
        self.forward();
        self.update_visual_state();
        self.sample_proprio();
        Ok(())
    }

    /// Every entity a moved one keeps its gap to: the objects and fixtures, the props and the
    /// table.
    fn entities(&self) -> Vec<String> {
        let scene = &self.compiled.scene;
        let mut names: Vec<String> = scene.objects.iter().map(|o| o.name.clone()).chain(scene.props.clone()).collect();
        if self.entity_body("main_table").is_some() && !names.iter().any(|n| n == "main_table") {
            names.push("main_table".into());
        }
        names
    }

    /// Whether `xy` is inside the workspace (its offset ± 0.42 m in x, ± 0.50 m in y) and at
    /// least `gap` from every other entity but `moving` and `ignored` (`_candidate_is_clear`).
    pub fn is_clear(&self, moving: &str, xy: [f64; 2], gap: f64, ignored: &[String]) -> bool {
        let o = self.compiled.scene.class.workspace_offset;
        if (xy[0] - o[0]).abs() > 0.42 || (xy[1] - o[1]).abs() > 0.50 {
            return false;
        }
        self.entities().iter().filter(|n| n.as_str() != moving && !ignored.contains(n)).all(|n| {
            let p = self.entity_position(n).expect("an entity of this scene");
            (xy[0] - p[0]).hypot(xy[1] - p[1]) >= gap
        })
    }

    /// Moves entity `name` in the plane by `requested` or, where that is not clear, by the first
    /// clear one of its mirror images and then of 1.5 to 3.5 times its length at 16 angles
    /// (`_safe_offset_pose`). Returns the offset applied.
    pub fn move_clear(&mut self, name: &str, requested: [f64; 2], ignored: &[String]) -> Result<[f64; 2], EnvError> {
        let (before, quat) = self.entity_pose(name)?;
        let [x, y] = requested;
        let mut candidates = vec![[x, y], [-x, y], [x, -y], [-x, -y], [y, x], [-y, -x]];
        let length = x.hypot(y);
        if length > 1e-9 {
            let base = y.atan2(x);
            for m in [1.5, 2.0, 2.5, 3.0, 3.5] {
                for k in 0..16 {
                    let a = base + std::f64::consts::TAU * k as f64 / 16.0;
                    let d = [length * m * a.cos(), length * m * a.sin()];
                    // NumPy's `allclose`: |a - b| <= 1e-8 + 1e-5 |b|.
                    let close = |c: &[f64; 2]| (0..2).all(|i| (d[i] - c[i]).abs() <= 1e-8 + 1e-5 * c[i].abs());
                    if !candidates.iter().any(close) {
                        candidates.push(d);
                    }
                }
            }
        }
        for d in candidates {
            let xy = [before[0] + d[0], before[1] + d[1]];
            if self.is_clear(name, xy, MINIMUM_GAP, ignored) {
                self.set_entity_pose(name, [xy[0], xy[1], before[2]], quat)?;
                return Ok(d);
            }
        }
        Err(EnvError::NoClearPlace(name.to_string(), [before[0], before[1]]))
    }

    /// Adds `offset` to the arm's joint positions, leaving the controller's posture target where
    /// the reset put it (S17: its runtime writes `sim.data.qpos` only).
    pub fn offset_arm(&mut self, offset: &[f64]) {
        let arm = self.compiled.index.arm_qpos.clone();
        for (a, d) in arm.iter().zip(offset) {
            self.data_mut().qpos_mut()[*a] += d;
        }
        self.forward();
        self.refresh_arm();
    }

    /// The geoms of entities `names` and of the bodies below them.
    fn geoms_of(&self, names: &[String]) -> Vec<usize> {
        let model = self.model().clone();
        let roots: Vec<usize> = names.iter().filter_map(|n| self.entity_body(n)).collect();
        (0..model.ffi().ngeom as usize)
            .filter(|&g| roots.iter().any(|&r| in_subtree(&model, model.geom_bodyid()[g] as usize, r)))
            .collect()
    }

    /// Gives every geom of entities `names` the colour `rgb` (S13's `_change_appearance`).
    /// Returns how many geoms changed.
    pub fn recolor(&mut self, names: &[String], rgb: [f32; 3]) -> usize {
        let geoms = self.geoms_of(names);
        let m = self.model_ptr();
        // SAFETY: this Env's own model copy (see `edit`).
        geoms.iter().for_each(|&g| unsafe { edit::set_geom_rgb(m, g, rgb) });
        self.forward();
        geoms.len()
    }

    /// Shifts every visible geom's colour towards a cool, less saturated one of its luminance:
    /// `0.52 rgb + 0.48 (0.72 L, 0.86 L, min(1, 1.18 L))` (S14's `_change_scene_domain`).
    pub fn shift_palette(&mut self) -> usize {
        let m = self.model_ptr();
        let mut changed = 0;
        for g in 0..self.model().ffi().ngeom as usize {
            // SAFETY: this Env's own model copy (see `edit`).
            let rgba = unsafe { edit::geom_rgba(m, g) };
            if rgba[3] <= 0.0 {
                continue;
            }
            let l = 0.2126 * rgba[0] + 0.7152 * rgba[1] + 0.0722 * rgba[2];
            let toward = [0.72 * l, 0.86 * l, (1.18 * l).min(1.0)];
            let rgb = std::array::from_fn(|c| (0.52 * rgba[c] + 0.48 * toward[c]).clamp(0.0, 1.0));
            // SAFETY: as above.
            unsafe { edit::set_geom_rgb(m, g, rgb) };
            changed += 1;
        }
        self.forward();
        changed
    }

    /// Scales every light's diffuse and ambient colour (`_set_lighting`).
    pub fn dim_lights(&mut self, factor: f64) {
        // SAFETY: this Env's own model copy (see `edit`).
        unsafe { edit::dim_lights(self.model_ptr(), factor) };
        self.forward();
    }

    /// Moves camera `name` by `delta` and scales its field of view by `fovy` (`_offset_camera`,
    /// S16's `cam_fovy`).
    pub fn shift_camera(&mut self, name: &str, delta: [f64; 3], fovy: f64) -> Result<(), EnvError> {
        let id = id_of(self.model(), MjtObj::mjOBJ_CAMERA, name)
            .ok_or_else(|| EnvError::UnknownObject(name.to_string(), "cameras of the scene".into()))?;
        // SAFETY: this Env's own model copy (see `edit`).
        unsafe { edit::shift_camera(self.model_ptr(), id, delta, fovy) };
        self.forward();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use crate::sim::fixture;

    #[test]
    fn a_move_takes_the_first_clear_place_and_keeps_height_and_turn() {
        let mut env = fixture::env(0.0);
        let (start, quat) = env.entity_pose("bowl_1").unwrap();
        env.set_entity_pose("bowl_1", [0.2, 0.25, start[2]], quat).unwrap();
        // The bowl is to go on the plate: ignored, as a case's own targets are.
        let ignored = vec!["plate_1".to_string()];
        let d = env.move_clear("bowl_1", [0.075, 0.035], &ignored).unwrap();
        assert_eq!(d, [0.075, 0.035], "the requested place is clear");
        let (after, q) = env.entity_pose("bowl_1").unwrap();
        assert!((after[0] - 0.275).abs() < 1e-9 && (after[2] - start[2]).abs() < 1e-9);
        assert!(q.iter().zip(quat).all(|(a, b)| (a - b).abs() < 1e-9));
        // 0.45 m is outside the workspace (x within ± 0.42 m): the mirror image, 0.15 m from the
        // plate, is taken.
        env.set_entity_pose("bowl_1", [0.40, 0.25, start[2]], quat).unwrap();
        assert_eq!(env.move_clear("bowl_1", [0.05, 0.0], &[]).unwrap(), [-0.05, 0.0]);
        // Nowhere clear inside the workspace: an error naming the entity.
        let far = env.move_clear("bowl_1", [3.0, 3.0], &[]).unwrap_err().to_string();
        assert!(far.contains("bowl_1"), "{far}");
    }

    #[test]
    fn colours_lights_cameras_and_the_arm_change_on_this_env_only_until_its_reset() {
        let mut env = fixture::env(0.0);
        let other = fixture::env(0.0);
        let model = env.model().clone();
        let bowl_geom =
            (0..model.ffi().ngeom as usize).find(|&g| env.geoms_of(&["bowl_1".to_string()]).contains(&g)).unwrap();
        assert_eq!(env.recolor(&["bowl_1".to_string()], [0.18, 0.72, 0.38]), 1);
        assert_eq!(&env.model().geom_rgba()[bowl_geom][..3], &[0.18, 0.72, 0.38]);
        assert_ne!(&other.model().geom_rgba()[bowl_geom][..3], &[0.18, 0.72, 0.38], "another env's model is its own");
        let fovy = env.model().cam_fovy()[0];
        env.shift_camera("agentview", [0.045, -0.035, 0.025], 1.12).unwrap();
        assert!((env.model().cam_fovy()[0] - fovy * 1.12).abs() < 1e-9);
        let diffuse = env.model().light_diffuse()[0];
        env.dim_lights(0.64);
        assert!((env.model().light_diffuse()[0][0] - diffuse[0] * 0.64).abs() < 1e-6);
        let q = env.data().qpos()[env.compiled.index.arm_qpos[0]];
        env.offset_arm(&[0.035, -0.025, 0.02]);
        assert!((env.data().qpos()[env.compiled.index.arm_qpos[0]] - q - 0.035).abs() < 1e-12);
        assert!(env.shift_palette() > 3);
        use rand::SeedableRng;
        env.reset_to_state(&fixture::states(0.0), 0, &mut rand_chacha::ChaCha8Rng::seed_from_u64(0)).unwrap();
        assert_eq!(env.model().geom_rgba()[bowl_geom], other.model().geom_rgba()[bowl_geom], "restored at reset");
        assert_eq!(env.model().cam_fovy()[0], fovy);
        assert_eq!(env.model().light_diffuse()[0], diffuse);
    }
}
