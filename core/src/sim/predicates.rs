//! LIBERO's success predicates (`envs/predicates`, `envs/object_states`), with its exact tests
//! and thresholds, evaluated on MuJoCo state.
//!
//! Positions are body origins (`xpos` of `{name}_main`), contacts are any MuJoCo contact between
//! collision (group 0) geoms of the two objects, as robosuite's `check_contact` counts them.

use std::sync::Arc;

use mujoco_rs::prelude::*;
use nalgebra::{Matrix3, Vector3};

use crate::sim::compiled::CompiledScene;
use crate::task::bddl::Atom;

#[derive(Debug, thiserror::Error)]
pub enum PredicateError {
    #[error("{bddl}: goal {atom}: {message}")]
    Invalid { bddl: String, atom: String, message: String },
}

/// An argument of a predicate: a scene object or a region site.
#[derive(Debug, Clone, Copy)]
enum Arg {
    Object(usize),
    Region(usize),
}

fn resolve(cs: &CompiledScene, name: &str) -> Option<Arg> {
    if let Some(k) = cs.scene.objects.iter().position(|o| o.name == name) {
        return Some(Arg::Object(k));
    }
    cs.scene.regions.iter().position(|r| r.name == name).map(Arg::Region)
}

/// Checks that every atom of the goal can be evaluated in this scene, so that a typo in a BDDL
/// fails at load time rather than as a silent "never succeeds".
pub fn validate(cs: &CompiledScene, atoms: &[Atom]) -> Result<(), PredicateError> {
    for atom in atoms {
        let err = |message: String| PredicateError::Invalid {
            bddl: cs.scene.bddl.display().to_string(),
            atom: atom.to_string(),
            message,
        };
        let arity = match atom.predicate.as_str() {
            "true" | "false" => None,
            "on" | "in" => Some(2),
            "open" | "close" | "turnon" | "turnoff" | "up" | "printjointstate" => Some(1),
            other => {
                return Err(err(format!(
                    "unknown predicate '{other}' (LIBERO has On, In, Open, Close, TurnOn, TurnOff, Up)"
                )));
            }
        };
        if let Some(n) = arity
            && atom.args.len() != n
        {
            return Err(err(format!("expects {n} argument(s), found {}", atom.args.len())));
        }
        for a in &atom.args {
            if resolve(cs, a).is_none() {
                return Err(err(format!("'{a}' is neither an object nor a region of this scene")));
            }
        }
        if atom.predicate == "in" && !matches!(resolve(cs, &atom.args[1]), Some(Arg::Region(_))) {
            return Err(err("the container of In must be a region site (LIBERO would crash here)".into()));
        }
    }
    Ok(())
}

/// Read-only view of a simulation state for predicate evaluation.
pub struct State<'a> {
    pub cs: &'a CompiledScene,
    pub data: &'a MjData<Arc<MjModel>>,
}

impl State<'_> {
    fn body_pos(&self, k: usize) -> Vector3<f64> {
        Vector3::from(self.data.xpos()[self.cs.index.objects[k].body])
    }

    fn site(&self, r: usize) -> (Vector3<f64>, Matrix3<f64>) {
        let s = self.cs.index.regions[r].site;
        (Vector3::from(self.data.site_xpos()[s]), Matrix3::from_row_slice(&self.data.site_xmat()[s]))
    }

    /// robosuite's `check_contact` between two objects' collision geoms.
    pub fn in_contact(&self, a: usize, b: usize) -> bool {
        let owner = &self.cs.index.geom_owner;
        self.data.contacts().iter().any(|c| {
            let (g1, g2) = (owner[c.geom1 as usize], owner[c.geom2 as usize]);
            (g1 == Some(a) && g2 == Some(b)) || (g1 == Some(b) && g2 == Some(a))
        })
    }

    fn joint_values<'b>(&'b self, addrs: &'b [usize]) -> impl Iterator<Item = f64> + 'b {
        let qpos = self.data.qpos();
        addrs.iter().map(move |&a| qpos[a])
    }

    /// Evaluates one atom. Atoms must have passed [`validate`].
    pub fn holds(&self, atom: &Atom) -> bool {
        let arg = |i: usize| resolve(self.cs, &atom.args[i]).expect("validated");
        match atom.predicate.as_str() {
            "true" | "printjointstate" => true,
            "false" => false,
            "on" => self.on(arg(0), arg(1)),
            "in" => self.inside(arg(0), arg(1)),
            "up" => self.position(arg(0)).z >= 1.0,
            "open" => self.articulation(arg(0), Joint::Open),
            "close" => self.articulation(arg(0), Joint::Close),
            "turnon" => self.articulation(arg(0), Joint::TurnOn),
            "turnoff" => self.articulation(arg(0), Joint::TurnOff),
            _ => unreachable!("validated"),
        }
    }

    /// For `On(object, region)` where the region lies on the arena's table or floor (it has no
    /// parent object): how far the object's origin is outside the region's rectangle, in metres
    /// (0 inside). `None` for any other atom. Such an atom is a placement of LIBERO's samplers;
    /// LIBERO's own `On` cannot hold for it (its height test wants the origin at least 4.5 cm
    /// above a table region's site), so premises read it as this distance instead.
    pub fn outside_region(&self, atom: &Atom) -> Option<f64> {
        if atom.predicate != "on" {
            return None;
        }
        let (Some(Arg::Object(a)), Some(Arg::Region(r))) =
            (resolve(self.cs, &atom.args[0]), resolve(self.cs, &atom.args[1]))
        else {
            return None;
        };
        if self.cs.index.regions[r].parent.is_some() {
            return None;
        }
        let (p, m) = self.site(r);
        let size = self.cs.scene.regions[r].size;
        let d = m * (self.body_pos(a) - p);
        let out = |v: f64, half: f64| (v.abs() - half).max(0.0);
        Some(out(d.x, size[0]).hypot(out(d.y, size[1])))
    }

    /// Whether every atom holds (LIBERO's goals are conjunctions).
    pub fn all(&self, atoms: &[Atom]) -> bool {
        atoms.iter().all(|a| self.holds(a))
    }

    fn position(&self, a: Arg) -> Vector3<f64> {
        match a {
            Arg::Object(k) => self.body_pos(k),
            Arg::Region(r) => self.site(r).0,
        }
    }

    /// `On(a, b)` = `b.check_ontop(a)`.
    fn on(&self, a: Arg, b: Arg) -> bool {
        let Arg::Object(a) = a else { return false };
        match b {
            Arg::Object(b) => {
                let (pa, pb) = (self.body_pos(a), self.body_pos(b));
                pb.z <= pa.z && self.in_contact(b, a) && (pa.xy() - pb.xy()).norm() < 0.03
            }
            Arg::Region(r) => {
                // SiteObject.under: d = R (p_a - p_site); note R, not R^T, as LIBERO writes it.
                let (p, m) = self.site(r);
                let size = Vector3::from(self.cs.scene.regions[r].size);
                let d = m * (self.body_pos(a) - p);
                let under = size.z - 0.005 < d.z && d.z < size.z + 0.10 && d.x.abs() < size.x && d.y.abs() < size.y;
                let contact = match self.cs.index.regions[r].parent {
                    Some(parent) => self.in_contact(parent, a),
                    None => true,
                };
                under && contact
            }
        }
    }

    /// `In(a, region)`: a's origin strictly inside the site's approximate box |R·size|, with the
    /// lower z bound lowered by 1 cm.
    fn inside(&self, a: Arg, b: Arg) -> bool {
        let (Arg::Object(a), Arg::Region(r)) = (a, b) else { return false };
        let (p, m) = self.site(r);
        let h = (m * Vector3::from(self.cs.scene.regions[r].size)).abs();
        let (mut lb, ub) = (p - h, p + h);
        lb.z -= 0.01;
        let q = self.body_pos(a);
        (0..3).all(|i| q[i] > lb[i] && q[i] < ub[i])
    }

    fn articulation(&self, x: Arg, kind: Joint) -> bool {
        let (object, addrs) = match x {
            Arg::Object(k) => (k, &self.cs.index.objects[k].joint_qpos),
            Arg::Region(r) => match self.cs.index.regions[r].parent {
                Some(p) => (p, &self.cs.index.regions[r].joint_qpos),
                None => return false,
            },
        };
        let info = &self.cs.scene.objects[object].info;
        let test = match kind {
            Joint::Open => &info.open,
            Joint::Close => &info.close,
            Joint::TurnOn => &info.turnon,
            Joint::TurnOff => &info.turnoff,
        };
        let Some(t) = test else { return false };
        let mut values = self.joint_values(addrs);
        // Open and TurnOn hold if any joint passes; Close and TurnOff only if all do.
        match kind {
            Joint::Open | Joint::TurnOn => values.any(|q| t.holds(q)),
            Joint::Close | Joint::TurnOff => values.all(|q| t.holds(q)),
        }
    }
}

#[derive(Clone, Copy)]
enum Joint {
    Open,
    Close,
    TurnOn,
    TurnOff,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{DUMMY_ACTION, Env, fixture};

    fn settle(env: &mut Env) {
        for _ in 0..20 {
            env.step(&DUMMY_ACTION, |_| {}).unwrap();
        }
    }

    fn holds(env: &Env, goal: &str) -> bool {
        let atoms = crate::task::variation::parse_goal(goal).unwrap();
        validate(&env.compiled, &atoms).unwrap();
        State { cs: &env.compiled, data: env.data() }.all(&atoms)
    }

    #[test]
    fn on_needs_contact_and_alignment() {
        let mut on = fixture::env(0.0);
        settle(&mut on);
        assert!(holds(&on, "(On bowl_1 plate_1)"));
        assert!(!holds(&on, "(On plate_1 bowl_1)"), "the lower object is not on the upper one");
        let mut beside = fixture::env(0.2);
        settle(&mut beside);
        assert!(!holds(&beside, "(On bowl_1 plate_1)"));
        // In: the origin strictly inside the site's box, its floor lowered by 1 cm.
        assert!(!holds(&beside, "(In bowl_1 main_table_front_region)"));
        beside.set_object_pose("bowl_1", [0.55, 0.05, 0.80], [1.0, 0.0, 0.0, 0.0]).unwrap();
        assert!(
            holds(&beside, "(In bowl_1 main_table_front_region)")
                && !holds(&beside, "(In plate_1 main_table_front_region)")
        );
    }

    #[test]
    fn open_and_close_use_the_category_thresholds() {
        let mut env = fixture::env(0.0);
        // wooden_cabinet is closed above 0 and open below -0.14 (LIBERO's `is_close`, `is_open`).
        env.set_joint("cabinet_1_drawer_joint", 0.005).unwrap();
        assert!(holds(&env, "(Close cabinet_1_drawer_region)") && !holds(&env, "(Open cabinet_1_drawer_region)"));
        env.set_joint("cabinet_1_drawer_joint", -0.16).unwrap();
        assert!(holds(&env, "(Open cabinet_1_drawer_region)") && holds(&env, "(Open cabinet_1)"));
        assert!(!holds(&env, "(Close cabinet_1)"));
    }

    #[test]
    fn goals_that_name_nothing_fail_validation() {
        let cs = fixture::compiled();
        let check =
            |goal: &str| validate(&cs, &crate::task::variation::parse_goal(goal).unwrap()).err().map(|e| e.to_string());
        assert!(check("(On bowl_1 teapot_1)").unwrap().contains("'teapot_1' is neither an object nor a region"));
        assert!(check("(In bowl_1 plate_1)").unwrap().contains("must be a region site"));
        assert!(check("(Levitate bowl_1)").unwrap().contains("unknown predicate"));
        assert!(check("(And (On bowl_1 plate_1) (Open cabinet_1_drawer_region))").is_none());
    }
}
