//! The entities a task's goal names, as LIBERO-PRO 2.0's runtime finds them
//! (`_goal_interaction_targets`, `_goal_path_anchors`), and the [`Role`]s resolved on them.

use crate::run::perturb::Role;
use crate::scene::Scene;

/// What the goal of a scene names.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Goal {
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
    pub fn of(scene: &Scene) -> Goal {
        let entity = |name: &str| -> Option<String> {
            if scene.objects.iter().any(|o| o.name == name) {
                return Some(name.to_string());
            }
            scene.regions.iter().find(|r| r.name == name).and_then(|r| r.parent.clone())
        };
        let mut entities: Vec<String> = Vec::new();
        for atom in &scene.problem.goal {
            if let Some(e) = atom.args.first().and_then(|a| entity(a))
                && !entities.contains(&e)
            {
                entities.push(e);
            }
        }
        let path = scene.problem.goal.iter().find_map(|atom| {
            let [object, to] = &atom.args[..] else { return None };
            let object = entity(object)?;
            Some((object, to.clone(), entity(to)))
        });
        let named =
            |n: &str| entities.iter().any(|e| e == n) || path.as_ref().is_some_and(|p| p.2.as_deref() == Some(n));
        let distractor = scene.objects.iter().find(|o| !o.is_fixture && !named(&o.name)).map(|o| o.name.clone());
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
        let goal = Goal::of(&crate::sim::fixture::scene());
        assert_eq!(goal.entities, ["bowl_1", "cabinet_1"]);
        assert_eq!(goal.path, Some(("bowl_1".into(), "plate_1".into(), Some("plate_1".into()))));
        assert_eq!(goal.resolve(&Role::Receiver), ["plate_1"]);
        assert_eq!(goal.distractor, None, "the plate is the receiver");
        assert_eq!(goal.resolve(&Role::Distractor), ["plate_1"], "no distractor: the receiver");
    }
}
