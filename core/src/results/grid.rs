//! A run's grid: every (task, seed, episode) it holds, in the order `eval` walks them, and the
//! split of that grid into shards for cluster runs (`eval --shard K/N`).
//!
//! A shard is a contiguous stretch of the grid, cut where the running sum of expected cost (a
//! cell costs its task's step cap plus the wait steps) crosses a multiple of total/N. Contiguous
//! stretches keep a task's episodes together, so a shard compiles each scene once. Each shard's
//! cost is within one episode of total/N. The split depends only on the run's arguments.

use std::collections::HashMap;

use super::records::{RunSpec, TaskEntry};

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
        spec.tasks.iter().flat_map(move |task| {
            spec.seeds
                .iter()
                .flat_map(move |&seed| (0..spec.episodes_per_task).map(move |episode| Cell { task, seed, episode }))
        })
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
    use crate::results::records::Shard;
    use crate::task::variation::RobotInitMode;

    fn spec(caps: &[u32], seeds: usize, episodes: usize) -> RunSpec {
        let tasks = caps
            .iter()
            .enumerate()
            .map(|(i, &max_steps)| TaskEntry {
                id: format!("t{i}"),
                category: None,
                embodiment: "panda".into(),
                max_steps,
                base_suite: None,
                dimension: None,
                level: None,
            })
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
                let cells: Vec<_> = Grid::new(&s)
                    .cells()
                    .map(|c| ((c.task.id.clone(), c.seed, c.episode), c.task.max_steps + 10))
                    .collect();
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
        assert!(
            Grid::new(&whole).holds("t1", 0, 0)
                && !Grid::new(&whole).holds("t1", 0, 1)
                && !Grid::new(&whole).holds("t9", 0, 0)
        );
    }
}
