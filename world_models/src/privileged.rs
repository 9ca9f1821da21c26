//! The privileged critic: scores a rollout's true final state by progress toward the BDDL goal.
//! Each goal atom that holds counts 1; one that does not counts up to 1/2 by how close it is:
//! the gripper to the object it moves, and (for On and In) the object to its target.

use libero_interface::{Critic, GoalAtom, Needs, Observation, PolicyError, Rollout, World};

pub struct Privileged;

/// Distances (metres) at which a closeness term is worth one half.
const REACH_SCALE: f64 = 0.05;
const PLACE_SCALE: f64 = 0.10;

impl Critic for Privileged {
    fn needs(&self) -> Needs {
        Needs { privileged: true, ..Needs::default() }
    }

    fn score(&mut self, _: &Observation, rollouts: &[Rollout]) -> Result<Vec<f64>, PolicyError> {
        rollouts
            .iter()
            .map(|r| {
                r.world.as_ref().map(progress).ok_or_else(|| {
                    PolicyError::Failed(
                        "the privileged critic reads the true state, which only the oracle world model predicts".into(),
                    )
                })
            })
            .collect()
    }
}

/// Progress toward the goal in [0, number of atoms].
pub fn progress(world: &World) -> f64 {
    world.goal.iter().map(|atom| if atom.holds { 1.0 } else { 0.5 * closeness(world, atom) }).sum()
}

fn closeness(world: &World, atom: &GoalAtom) -> f64 {
    let near = |d: f64, scale: f64| 1.0 / (1.0 + d / scale);
    let position = |name: &str| {
        world.objects.get(name).map(|o| o.frame.pos).or_else(|| world.regions.get(name).map(|r| r.frame.pos))
    };
    let Some(object) = atom.args.first().and_then(|a| position(a)) else { return 0.0 };
    let reach = near(distance(world.grip.pos, object), REACH_SCALE);
    match (atom.predicate.as_str(), atom.args.get(1).and_then(|t| position(t))) {
        ("on" | "in", Some(target)) => 0.3 * reach + 0.7 * near(distance(object, target), PLACE_SCALE),
        _ => reach,
    }
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use libero_interface::{Frame, WorldObject};

    fn object(pos: [f64; 3]) -> WorldObject {
        WorldObject {
            category: "bowl".into(),
            movable: true,
            frame: Frame { pos, mat: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0] },
            bottom_offset: [0.0; 3],
            top_offset: [0.0; 3],
            horizontal_radius: 0.05,
            parts: vec![],
            joints: vec![],
        }
    }

    #[test]
    fn progress_grows_as_the_object_nears_its_target_and_jumps_when_the_atom_holds() {
        let mut w = World::default();
        w.objects.insert("plate".into(), object([0.5, 0.0, 0.0]));
        w.objects.insert("bowl".into(), object([0.0, 0.0, 0.0]));
        w.goal.push(GoalAtom { predicate: "on".into(), args: vec!["bowl".into(), "plate".into()], holds: false });
        let far = progress(&w);
        // Carried toward the plate: the gripper moves with it.
        w.objects.get_mut("bowl").unwrap().frame.pos = [0.4, 0.0, 0.0];
        w.grip.pos = [0.4, 0.0, 0.0];
        let near = progress(&w);
        w.goal[0].holds = true;
        assert!(0.0 < far && far < near && near < 0.5 && progress(&w) == 1.0);
        let no_world = Privileged.score(&Observation::default(), &[Rollout::default()]);
        assert!(no_world.unwrap_err().to_string().contains("oracle"));
    }
}
