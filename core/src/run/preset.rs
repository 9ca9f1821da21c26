//! Named evaluation protocols, so a run can be set up the way a paper ran its numbers:
//! - `openpi`: openpi's LIBERO loop (`examples/libero/main.py`): 10 dummy steps, 5 actions of each
//!   chunk executed, LIBERO's step caps (the OpenVLA convention), 3 seeds here;
//! - `plus`: LIBERO-Plus's (its README: "adjust `num_trials_per_task` from 50 to 1"): one episode
//!   per task from `init_states[0]`, LeRobot's LIBERO-Plus step caps (spatial 280, object 280,
//!   goal 300, libero_10 520, libero_90 400), and robot-init tasks as its evaluation runs them
//!   ([`RobotInitMode::AsLiberoPlusRuns`]);
//! - `tract`: the TrAct paper's LIBERO-INTEGRAL tables: 10 episodes per task, one seed, chunks of 16
//!   actions executed whole.
//!
//! Explicit `--episodes`, `--seeds`, `--wait` and `--replan` override a preset's values.

use crate::task::Task;
use crate::task::variation::RobotInitMode;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Preset {
    pub name: &'static str,
    /// Episodes per task and seed; `None` leaves it to the suite (else 10).
    pub episodes: Option<usize>,
    pub seeds: &'static [u64],
    pub wait: u32,
    pub replan: usize,
    pub robot_init: RobotInitMode,
    /// Whether the step caps are LIBERO-Plus's rather than the task's.
    plus_caps: bool,
}

pub const PRESETS: [Preset; 3] = [
    Preset { name: "openpi", episodes: None, seeds: &[0, 1, 2], wait: 10, replan: 5, robot_init: RobotInitMode::Perturbed, plus_caps: false },
    Preset { name: "plus", episodes: Some(1), seeds: &[0], wait: 10, replan: 5, robot_init: RobotInitMode::AsLiberoPlusRuns, plus_caps: true },
    Preset { name: "tract", episodes: Some(10), seeds: &[0], wait: 10, replan: 16, robot_init: RobotInitMode::Perturbed, plus_caps: false },
];

pub fn preset(name: &str) -> Option<Preset> {
    PRESETS.into_iter().find(|p| p.name == name)
}

impl Preset {
    /// The episode step cap of `task` under this protocol.
    pub fn max_steps(&self, task: &Task) -> u32 {
        if !self.plus_caps {
            return task.max_steps;
        }
        match task.base_suite.as_str() {
            "libero_spatial" | "libero_object" => 280,
            "libero_goal" => 300,
            "libero_90" => 400,
            _ => task.max_steps.max(520),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::Registry;

    #[test]
    fn presets_set_what_their_papers_ran() {
        let r = Registry::builtin();
        let spatial = r.task("libero_spatial_swap/pick_up_the_black_bowl_on_the_ramekin_and_place_it_on_the_plate").unwrap();
        let plus = preset("plus").unwrap();
        assert_eq!((plus.episodes, plus.seeds, plus.max_steps(&spatial)), (Some(1), &[0u64][..], 280));
        assert_eq!(preset("openpi").unwrap().max_steps(&spatial), 220);
        let tract = preset("tract").unwrap();
        assert_eq!((tract.episodes, tract.replan, tract.seeds.len()), (Some(10), 16, 1));
        assert!(preset("nope").is_none());
    }
}
