//! D20's partial-goal regression (`_partial_goal_regression`, `_regress_completed_predicate`):
//! once a task of several goal atoms has some done and some not, the first done one is undone —
//! an object moved to a clear place where the atom no longer holds, or an articulated part set
//! to the middle of the opposite state's default range.

use crate::sim::predicates::State;
use crate::sim::{Env, EnvError};
use crate::task::bddl::Atom;
use crate::task::goal::Goal;

/// The first goal atom that holds while another does not, whose object the goal names.
pub(super) fn partial(env: &Env, goal: &Goal) -> Option<Atom> {
    let cs = &env.compiled;
    let atoms = &cs.scene.problem.goal;
    if atoms.len() < 2 {
        return None;
    }
    let state = State { cs, data: env.data() };
    let done: Vec<bool> = atoms.iter().map(|a| state.holds(a)).collect();
    if done.iter().all(|d| *d) || !done.iter().any(|d| *d) {
        return None;
    }
    atoms
        .iter()
        .zip(&done)
        .find(|(a, d)| **d && entity(env, a).is_some_and(|e| goal.entities.contains(&e)))
        .map(|(a, _)| a.clone())
}

/// The entity an atom is about: its first argument, a region standing for its object.
fn entity(env: &Env, atom: &Atom) -> Option<String> {
    let scene = &env.compiled.scene;
    let a = atom.args.first()?;
    if scene.objects.iter().any(|o| &o.name == a) {
        return Some(a.clone());
    }
    scene.regions.iter().find(|r| &r.name == a).and_then(|r| r.parent.clone())
}

fn holds(env: &Env, atom: &Atom) -> bool {
    State { cs: &env.compiled, data: env.data() }.holds(atom)
}

/// Undoes `atom`; what it did, for the event.
pub(super) fn regress(env: &mut Env, atom: &Atom, goal: &Goal) -> Result<String, EnvError> {
    let fail = || EnvError::NotRegressible(atom.to_string());
    let name = entity(env, atom).ok_or_else(fail)?;
    let opposite = match atom.predicate.as_str() {
        "open" => Some("close"),
        "close" => Some("open"),
        "turnon" => Some("turnoff"),
        "turnoff" => Some("turnon"),
        _ => None,
    };
    if let Some(opposite) = opposite {
        let k = env.compiled.scene.objects.iter().position(|o| o.name == name).ok_or_else(fail)?;
        let info = &env.compiled.scene.objects[k].info;
        let t = match opposite {
            "close" => &info.close,
            "open" => &info.open,
            "turnoff" => &info.turnoff,
            _ => &info.turnon,
        };
        let q = t.as_ref().map(|t| (t.ranges[0] + t.ranges[1]) / 2.0).ok_or_else(fail)?;
        let region = env.compiled.scene.regions.iter().position(|r| r.name == atom.args[0]);
        let addrs = match region {
            Some(r) => env.compiled.index.regions[r].joint_qpos.clone(),
            None => env.compiled.index.objects[k].joint_qpos.clone(),
        };
        let before: Vec<f64> = addrs.iter().map(|&a| env.data().qpos()[a]).collect();
        addrs.iter().for_each(|&a| env.data_mut().qpos_mut()[a] = q);
        env.forward();
        if holds(env, atom) {
            addrs.iter().zip(&before).for_each(|(&a, &v)| env.data_mut().qpos_mut()[a] = v);
            env.forward();
            return Err(fail());
        }
        return Ok(format!("{atom} undone: {name}'s joints set to {q:.4}"));
    }
    let (before, quat) = env.entity_pose(&name)?;
    let ignored: Vec<String> = goal.entities.iter().filter(|e| **e != name).cloned().collect();
    let directions =
        [[-1.0, -0.8], [-1.0, 0.8], [1.0, -0.8], [1.0, 0.8], [0.0, -1.0], [0.0, 1.0], [-1.0, 0.0], [1.0, 0.0]];
    for distance in [0.10, 0.14, 0.18, 0.22] {
        for [x, y] in directions {
            let n = f64::hypot(x, y);
            let xy = [before[0] + x / n * distance, before[1] + y / n * distance];
            if !env.is_clear(&name, xy, 0.08, &ignored) {
                continue;
            }
            env.set_entity_pose(&name, [xy[0], xy[1], before[2]], quat)?;
            if !holds(env, atom) {
                return Ok(format!(
                    "{atom} undone: {name} moved by [{:.4}, {:.4}]",
                    xy[0] - before[0],
                    xy[1] - before[1]
                ));
            }
        }
    }
    env.set_entity_pose(&name, before, quat)?;
    Err(fail())
}
