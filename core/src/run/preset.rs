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

use crate::results::{RunSpec, TaskEntry};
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
    Preset {
        name: "openpi",
        episodes: None,
        seeds: &[0, 1, 2],
        wait: 10,
        replan: 5,
        robot_init: RobotInitMode::Perturbed,
        plus_caps: false,
    },
    Preset {
        name: "plus",
        episodes: Some(1),
        seeds: &[0],
        wait: 10,
        replan: 5,
        robot_init: RobotInitMode::AsLiberoPlusRuns,
        plus_caps: true,
    },
    Preset {
        name: "tract",
        episodes: Some(10),
        seeds: &[0],
        wait: 10,
        replan: 16,
        robot_init: RobotInitMode::Perturbed,
        plus_caps: false,
    },
];

pub fn preset(name: &str) -> Option<Preset> {
    PRESETS.into_iter().find(|p| p.name == name)
}

/// What a command line sets over a preset's values (`None`: the preset's).
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    pub episodes: Option<usize>,
    pub seeds: Option<Vec<u64>>,
    pub wait: Option<u32>,
    pub replan: Option<usize>,
    pub robot_init: Option<RobotInitMode>,
}

impl Preset {
    /// The run of `policy` over `tasks` (of `suite`, their step caps as the run caps them)
    /// under this protocol: the one way a `RunSpec` is made. Episodes per seed: the override,
    /// else the preset's, else the suite's, else 10.
    pub fn spec(&self, policy: &str, suite: &str, tasks: &[Task], o: Overrides) -> RunSpec {
        RunSpec {
            policy: policy.to_string(),
            suite: suite.to_string(),
            tasks: tasks.iter().map(TaskEntry::of).collect(),
            seeds: o.seeds.unwrap_or_else(|| self.seeds.to_vec()),
            episodes_per_task: o
                .episodes
                .or(self.episodes)
                .or_else(|| tasks.iter().find_map(|t| t.episodes))
                .unwrap_or(10),
            wait_steps: o.wait.unwrap_or(self.wait),
            replan: o.replan.unwrap_or(self.replan),
            protocol: self.name.to_string(),
            robot_init: o.robot_init.unwrap_or(self.robot_init),
            shard: None,
        }
    }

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
        let spatial =
            r.task("libero_spatial_swap/pick_up_the_black_bowl_on_the_ramekin_and_place_it_on_the_plate").unwrap();
        let plus = preset("plus").unwrap();
        assert_eq!((plus.episodes, plus.seeds, plus.max_steps(&spatial)), (Some(1), &[0u64][..], 280));
        assert_eq!(preset("openpi").unwrap().max_steps(&spatial), 220);
        let tract = preset("tract").unwrap();
        assert_eq!((tract.episodes, tract.replan, tract.seeds.len()), (Some(10), 16, 1));
        assert!(preset("nope").is_none());
    }
}
