//! Poses read and set by name, for variations (swap, position), `rollout --set`, the parity
//! tests' fixture poses and the tests: movable objects' free joints, hinged joints, fixtures and
//! the grip site.

use mujoco_rs::prelude::*;

use crate::sim::compiled::id_of;
use crate::sim::env::{Env, EnvError};

impl Env {
    /// The index of object `name` in the scene (a fixture only, with `fixture`).
    fn object_index(&self, name: &str, fixture: bool) -> Result<usize, EnvError> {
        let objects = &self.compiled.scene.objects;
        objects.iter().position(|o| o.name == name && (o.is_fixture || !fixture)).ok_or_else(|| {
            EnvError::UnknownObject(
                name.to_string(),
                objects.iter().map(|o| o.name.as_str()).collect::<Vec<_>>().join(", "),
            )
        })
    }

    /// Moves a fixture (parity tests replay the poses Python LIBERO sampled).
    pub fn place_fixture(&mut self, name: &str, pos: [f64; 3], quat: [f64; 4]) -> Result<(), EnvError> {
        let k = self.object_index(name, true)?;
        self.set_fixture_pose(k, pos, quat);
        self.forward();
        self.sample_proprio();
        Ok(())
    }

    /// A movable object's free-joint pose `(pos, quat [w, x, y, z])`.
    pub fn object_pose(&self, name: &str) -> Result<([f64; 3], [f64; 4]), EnvError> {
        let k = self.object_index(name, false)?;
        let (qa, _) = self.compiled.index.objects[k].free.ok_or_else(|| EnvError::NotMovable(name.to_string()))?;
        let q = &self.data().qpos()[qa..qa + 7];
        Ok(([q[0], q[1], q[2]], [q[3], q[4], q[5], q[6]]))
    }

    /// Overwrites a movable object's free-joint pose and zeroes its velocity (`rollout --set`).
    pub fn set_object_pose(&mut self, name: &str, pos: [f64; 3], quat: [f64; 4]) -> Result<(), EnvError> {
        let k = self.object_index(name, false)?;
        let (_, da) = self.compiled.index.objects[k].free.ok_or_else(|| EnvError::NotMovable(name.to_string()))?;
        self.data_mut().qvel_mut()[da..da + 6].fill(0.0);
        self.set_entity_pose(name, pos, quat)
    }

    /// Sets one hinge or slide joint by name (a door, drawer or knob) and zeroes its velocity.
    pub fn set_joint(&mut self, name: &str, q: f64) -> Result<(), EnvError> {
        let model = self.model().clone();
        let id = id_of(&model, MjtObj::mjOBJ_JOINT, name)
            .ok_or_else(|| EnvError::UnknownObject(name.to_string(), "joints of the scene".into()))?;
        let (qa, da) = (model.jnt_qposadr()[id] as usize, model.jnt_dofadr()[id] as usize);
        self.data_mut().qpos_mut()[qa] = q;
        self.data_mut().qvel_mut()[da] = 0.0;
        self.forward();
        self.update_visual_state();
        Ok(())
    }

    /// The grip site's world pose `(position, row-major rotation)`.
    pub fn grip_pose(&self) -> ([f64; 3], [f64; 9]) {
        let s = self.compiled.index.grip_site;
        (self.data().site_xpos()[s], self.data().site_xmat()[s])
    }
}
