//! A run's grid: every (task, seed, episode) it holds, in the order `eval` walks them, and the
//! split of that grid into shards for cluster runs (`eval --shard K/N`).
//!
//! A shard is a contiguous stretch of the grid, cut where the running sum of expected cost (a
//! cell costs its task's step cap plus the wait steps) crosses a multiple of total/N. Contiguous
//! stretches keep a task's episodes together, so a shard compiles each scene once. Each shard's
//! cost is within one episode of total/N. The split depends only on the run's arguments.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

use super::run_dir::{RunSpec, TaskEntry};

/// Shard `index` of `count`, counted from 1 as Slurm array tasks and the contract count them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    /// `K/N` with 1 ≤ K ≤ N.
    pub fn parse(text: &str) -> Result<Shard, String> {
        let bad = || format!("--shard {text}: expected K/N with 1 ≤ K ≤ N (e.g. 2/8), or auto");
        let (k, n) = text.split_once('/').ok_or_else(bad)?;
        let (index, count) = (k.trim().parse::<usize>().map_err(|_| bad())?, n.trim().parse::<usize>().map_err(|_| bad())?);
        if index == 0 || index > count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

/// Where `--shard auto` found its shard.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ShardSource {
    Slurm,
    Kubernetes,
}

impl Shard {
    /// `--shard auto`: from a Slurm array task (`SLURM_ARRAY_TASK_ID − SLURM_ARRAY_TASK_MIN + 1`
    /// of `SLURM_ARRAY_TASK_COUNT`, array steps other than 1 refused) or a Kubernetes Indexed
    /// Job (`JOB_COMPLETION_INDEX + 1` of `shards`). `var` reads the environment.
    pub fn auto(shards: Option<usize>, var: impl Fn(&str) -> Option<String>) -> Result<(Shard, ShardSource), String> {
        let number = |name: &str| -> Result<usize, String> {
            let v = var(name).ok_or_else(|| format!("--shard auto: {name} is not set"))?;
            v.trim().parse().map_err(|_| format!("--shard auto: {name}={v} is not a number"))
        };
        if var("SLURM_ARRAY_TASK_ID").is_some() {
            if let Some(step) = var("SLURM_ARRAY_TASK_STEP").filter(|s| s.trim() != "1") {
                return Err(format!("--shard auto: the Slurm array has step {step}; shards need consecutive task ids (--array=1-N, no :STEP)"));
            }
            let (id, min, count) = (number("SLURM_ARRAY_TASK_ID")?, number("SLURM_ARRAY_TASK_MIN")?, number("SLURM_ARRAY_TASK_COUNT")?);
            if id < min || id - min >= count {
                return Err(format!("--shard auto: SLURM_ARRAY_TASK_ID {id} is outside the array ({count} tasks from {min})"));
            }
            if let Some(n) = shards.filter(|&n| n != count) {
                return Err(format!("--shards {n} but the Slurm array has {count} tasks"));
            }
            return Ok((Shard { index: id - min + 1, count }, ShardSource::Slurm));
        }
        if var("JOB_COMPLETION_INDEX").is_some() {
            let index = number("JOB_COMPLETION_INDEX")?;
            let count = shards.ok_or("--shard auto in a Kubernetes Indexed Job needs --shards N (the job's completions)")?;
            if index >= count {
                return Err(format!("--shard auto: JOB_COMPLETION_INDEX {index} is not below --shards {count}"));
            }
            return Ok((Shard { index: index + 1, count }, ShardSource::Kubernetes));
        }
        Err("--shard auto: neither a Slurm array task (SLURM_ARRAY_TASK_ID) nor a Kubernetes Indexed Job (JOB_COMPLETION_INDEX); give --shard K/N".into())
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// One episode of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cell<'a> {
    pub task: &'a TaskEntry,
    pub seed: u64,
    pub episode: usize,
}

/// Which shard each cell of a run falls in.
pub struct Grid<'a> {
    spec: &'a RunSpec,
    /// Per task id: its position and the summed cost of the cells before it.
    tasks: HashMap<&'a str, (usize, u128)>,
    total: u128,
}

impl<'a> Grid<'a> {
    pub fn new(spec: &'a RunSpec) -> Self {
        let per_task = (spec.seeds.len() * spec.episodes_per_task) as u128;
        let mut tasks = HashMap::new();
        let mut total = 0u128;
        for (i, t) in spec.tasks.iter().enumerate() {
            tasks.entry(t.id.as_str()).or_insert((i, total));
            total += per_task * cost(spec, t);
        }
        Grid { spec, tasks, total }
    }

    /// Every cell of the whole run, whatever its shard, in the order `eval` walks them.
    pub fn all(&self) -> impl Iterator<Item = Cell<'a>> + 'a {
        let spec = self.spec;
        spec.tasks.iter().flat_map(move |task| spec.seeds.iter().flat_map(move |&seed| (0..spec.episodes_per_task).map(move |episode| Cell { task, seed, episode })))
    }

    /// The cells this run holds: all of them, or its shard's.
    pub fn cells(&self) -> impl Iterator<Item = Cell<'a>> + '_ {
        self.all().filter(|c| self.holds(&c.task.id, c.seed, c.episode))
    }

    /// The shard (counted from 1) that a cell of the whole run falls in under `count` shards;
    /// `None` for a cell outside the run.
    pub fn shard_of(&self, task: &str, seed: u64, episode: usize, count: usize) -> Option<usize> {
        let &(t, before) = self.tasks.get(task)?;
        let s = self.spec.seeds.iter().position(|&x| x == seed)?;
        if episode >= self.spec.episodes_per_task {
            return None;
        }
        let c = cost(self.spec, &self.spec.tasks[t]);
        let prefix = before + (s * self.spec.episodes_per_task + episode) as u128 * c;
        // The cell's midpoint, in units of total / count.
        let k = (count as u128 * (2 * prefix + c)) / (2 * self.total).max(1);
        Some((k as usize).min(count - 1) + 1)
    }

    /// Whether the run (its shard, if it is one) holds this cell.
    pub fn holds(&self, task: &str, seed: u64, episode: usize) -> bool {
        match (self.shard_of(task, seed, episode, self.spec.shard.map_or(1, |s| s.count)), self.spec.shard) {
            (None, _) => false,
            (Some(_), None) => true,
            (Some(k), Some(shard)) => k == shard.index,
        }
    }

    pub fn len(&self) -> usize {
        self.cells().count()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A cell's expected cost in control steps: its step cap and the wait before it.
fn cost(spec: &RunSpec, task: &TaskEntry) -> u128 {
    (task.max_steps + spec.wait_steps).max(1) as u128
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::variation::RobotInitMode;

    fn spec(caps: &[u32], seeds: usize, episodes: usize) -> RunSpec {
        let tasks = caps
            .iter()
            .enumerate()
            .map(|(i, &max_steps)| TaskEntry { id: format!("t{i}"), category: None, embodiment: "panda".into(), max_steps, base_suite: None, dimension: None, level: None })
            .collect();
        RunSpec {
            policy: "zero".into(),
            suite: "s".into(),
            tasks,
            seeds: (0..seeds as u64).collect(),
            episodes_per_task: episodes,
            wait_steps: 10,
            replan: 5,
            protocol: "openpi".into(),
            robot_init: RobotInitMode::Perturbed,
            shard: None,
        }
    }

    fn sharded(s: &RunSpec, index: usize, count: usize) -> RunSpec {
        RunSpec { shard: Some(Shard { index, count }), ..s.clone() }
    }

    #[test]
    fn shards_are_disjoint_contiguous_balanced_and_cover_the_grid() {
        let whole = spec(&[220, 280, 300, 520, 400, 220, 300], 3, 10);
        let all: Vec<_> = Grid::new(&whole).all().map(|c| (c.task.id.clone(), c.seed, c.episode)).collect();
        for n in [1, 2, 4, 7, 13] {
            let mut union = Vec::new();
            let mut loads = Vec::new();
            for k in 1..=n {
                let s = sharded(&whole, k, n);
                let cells: Vec<_> = Grid::new(&s).cells().map(|c| ((c.task.id.clone(), c.seed, c.episode), c.task.max_steps + 10)).collect();
                loads.push(cells.iter().map(|(_, c)| *c as f64).sum::<f64>());
                union.extend(cells.into_iter().map(|(c, _)| c));
            }
            // Shard 1's cells, then shard 2's, ...: exactly the grid in its order.
            assert_eq!(union, all, "{n} shards");
            let mean = loads.iter().sum::<f64>() / n as f64;
            assert!(loads.iter().all(|l| (l - mean).abs() <= 530.0), "{n} shards: {loads:?}");
        }
    }

    #[test]
    fn the_split_is_the_same_for_the_same_arguments_and_more_shards_than_cells_leave_some_empty() {
        let whole = spec(&[100, 200], 1, 1);
        let a: Vec<usize> = (1..=5).map(|k| Grid::new(&sharded(&whole, k, 5)).len()).collect();
        let b: Vec<usize> = (1..=5).map(|k| Grid::new(&sharded(&whole, k, 5)).len()).collect();
        assert_eq!(a, b);
        assert_eq!(a.iter().sum::<usize>(), 2);
        assert!(Grid::new(&whole).holds("t1", 0, 0) && !Grid::new(&whole).holds("t1", 0, 1) && !Grid::new(&whole).holds("t9", 0, 0));
    }

    #[test]
    fn auto_reads_slurm_and_kubernetes_and_refuses_what_would_mis_shard() {
        let env = |pairs: &'static [(&'static str, &'static str)]| move |k: &str| pairs.iter().find(|(n, _)| *n == k).map(|(_, v)| v.to_string());
        const SLURM: &[(&str, &str)] = &[("SLURM_ARRAY_TASK_ID", "7"), ("SLURM_ARRAY_TASK_MIN", "5"), ("SLURM_ARRAY_TASK_COUNT", "4"), ("SLURM_ARRAY_TASK_STEP", "1")];
        assert_eq!(Shard::auto(None, env(SLURM)), Ok((Shard { index: 3, count: 4 }, ShardSource::Slurm)));
        assert!(Shard::auto(Some(8), env(SLURM)).unwrap_err().contains("--shards 8 but the Slurm array has 4"));
        const STEPPED: &[(&str, &str)] = &[("SLURM_ARRAY_TASK_ID", "2"), ("SLURM_ARRAY_TASK_MIN", "0"), ("SLURM_ARRAY_TASK_COUNT", "4"), ("SLURM_ARRAY_TASK_STEP", "2")];
        assert!(Shard::auto(None, env(STEPPED)).unwrap_err().contains("step 2"));
        const K8S: &[(&str, &str)] = &[("JOB_COMPLETION_INDEX", "0")];
        assert_eq!(Shard::auto(Some(3), env(K8S)), Ok((Shard { index: 1, count: 3 }, ShardSource::Kubernetes)));
        assert!(Shard::auto(None, env(K8S)).unwrap_err().contains("needs --shards N"));
        assert!(Shard::auto(Some(3), env(&[("JOB_COMPLETION_INDEX", "3")])).unwrap_err().contains("not below --shards 3"));
        assert!(Shard::auto(None, env(&[])).unwrap_err().contains("give --shard K/N"));
    }

    #[test]
    fn shard_arguments_are_checked() {
        assert_eq!(Shard::parse("2/8"), Ok(Shard { index: 2, count: 8 }));
        for bad in ["0/4", "5/4", "2", "a/b", "1/0"] {
            assert!(Shard::parse(bad).unwrap_err().contains("expected K/N"), "{bad}");
        }
    }
}
