//! The entities a task's goal names, as LIBERO-PRO 2.0's runtime finds them
//! (`_goal_interaction_targets`, `_goal_path_anchors`), and the [`Role`]s resolved on them: what
//! its perturbations act on where no instance names their targets.

use serde::{Deserialize, Serialize};

use crate::task::bddl::Problem;

/// A scene entity a perturbation acts on, resolved from the task's goal (LIBERO-PRO 2.0's
/// instances name theirs in `:perturbation_config`'s targets).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Role {
    /// What the goal moves: the first argument of its first two-place atom (`_goal_path_anchors`),
    /// else of its first atom (a region stands for the object it is on).
    Object,
    /// Where the goal's object goes, where that is an object or fixture; else the goal's object.
    Receiver,
    /// The first movable object the goal does not name; else the receiver.
    Distractor,
    /// Where the goal's object goes as the goal names it: a region (its site) or an object
    /// (`_functional_anchor`); else the goal's object.
    Destination,
    /// Every entity the goal names (`_goal_interaction_targets`).
    GoalEntities,
    /// An object or fixture by name.
    Named(String),
}

/// What the goal of a scene names.
#[derive(Debug, Clone, PartialEq)]
pub struct Goal {
    /// Each atom's first argument as an entity (a region stands for the object it is on), in
    /// goal order, each once.
    pub entities: Vec<String>,
    /// The first two-place atom's object, and where it goes: the region or object named (the
    /// anchor whose position counts) and the object or fixture that is (none for the table).
    pub path: Option<(String, String, Option<String>)>,
    /// The first movable object the goal does not name.
    pub distractor: Option<String>,
}

impl Goal {
    /// The goal of `problem`; `workspace` names the arena's surface (a region on it stands for
    /// no object).
    pub fn of(problem: &Problem, workspace: &str) -> Goal {
        let movable = |name: &str| problem.objects.iter().any(|o| o.name == name);
        let entity = |name: &str| -> Option<String> {
            if movable(name) || problem.fixtures.iter().any(|o| o.name == name) {
                return Some(name.to_string());
            }
            // A region is keyed `{target}_{name}`: its target, unless that is the arena's surface.
            match problem.region(name) {
                Some(r) => Some(r.target.clone()).filter(|t| t != workspace),
                None => problem
                    .objects
                    .iter()
                    .chain(&problem.fixtures)
                    .filter(|o| name.starts_with(&format!("{}_", o.name)))
                    .max_by_key(|o| o.name.len())
                    .map(|o| o.name.clone()),
            }
        };
        let mut entities: Vec<String> = Vec::new();
        for atom in &problem.goal {
            if let Some(e) = atom.args.first().and_then(|a| entity(a))
                && !entities.contains(&e)
            {
                entities.push(e);
            }
        }
        let path = problem.goal.iter().find_map(|atom| {
            let [object, to] = &atom.args[..] else { return None };
            let object = entity(object)?;
            Some((object, to.clone(), entity(to)))
        });
        let named =
            |n: &str| entities.iter().any(|e| e == n) || path.as_ref().is_some_and(|p| p.2.as_deref() == Some(n));
        let distractor = problem.objects.iter().find(|o| !named(&o.name)).map(|o| o.name.clone());
        Goal { entities, path, distractor }
    }

    /// The goal's object.
    pub fn object(&self) -> Option<&str> {
        self.path.as_ref().map(|p| p.0.as_str()).or(self.entities.first().map(String::as_str))
    }

    /// The entities `role` stands for.
    pub fn resolve(&self, role: &Role) -> Vec<String> {
        let object = || self.object().map(str::to_string).into_iter().collect();
        match role {
            Role::Object => object(),
            Role::Receiver => match self.path.as_ref().and_then(|p| p.2.clone()) {
                Some(r) => vec![r],
                None => object(),
            },
            Role::Distractor => match &self.distractor {
                Some(d) => vec![d.clone()],
                None => self.resolve(&Role::Receiver),
            },
            Role::Destination => match &self.path {
                Some(p) => vec![p.1.clone()],
                None => object(),
            },
            Role::GoalEntities => self.entities.clone(),
            Role::Named(n) => vec![n.clone()],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fixture_s_goal_names_the_bowl_on_the_plate_and_the_drawer() {
        // (And (On bowl_1 plate_1) (Open cabinet_1_drawer_region)).
        let scene = crate::sim::fixture::scene();
        let goal = Goal::of(&scene.problem, scene.class.workspace);
        assert_eq!(goal.entities, ["bowl_1", "cabinet_1"]);
        assert_eq!(goal.path, Some(("bowl_1".into(), "plate_1".into(), Some("plate_1".into()))));
        assert_eq!(goal.resolve(&Role::Receiver), ["plate_1"]);
        assert_eq!(goal.distractor, None, "the plate is the receiver");
        assert_eq!(goal.resolve(&Role::Distractor), ["plate_1"], "no distractor: the receiver");
    }
}
