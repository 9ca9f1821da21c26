//! The oracle world model offline: the recorded episodes that hold clips run again from their
//! identities on the episode runner, as `collect` ran them (the collection's run spec, the
//! collecting policy rebuilt from the catalog, the same recorder), the frames of the clips'
//! futures kept as drawn.

use std::collections::{BTreeMap, BTreeSet};

use libero_core::data::DataRoot;
use libero_core::results::TaskEntry;
use libero_core::run::runner::{Cell, Finished, Runner, Sink};
use libero_core::task::Task;
use libero_dataset::collect::{Collection, Record, RecordSettings};
use libero_dataset::read::{Recorded, RecordedEpisode};
use libero_dataset::record::Recording;
use libero_dataset::writer::Identity;
use libero_interface::{Catalog, RgbImage};

use crate::{Clip, OfflineError};

/// The frames kept, by dataset-wide index; a re-run that does not retrace its recording
/// (another build, a policy that is not deterministic) is refused.
struct Keeper<'d> {
    episodes: BTreeMap<(String, u64, usize), &'d RecordedEpisode>,
    frames: BTreeMap<usize, [RgbImage; 2]>,
    bad: &'d dyn Fn(String) -> OfflineError,
}

impl Sink<(Recording, Identity)> for Keeper<'_> {
    type Error = OfflineError;

    fn has(&self, _cell: &Cell) -> bool {
        false
    }

    fn accept(&mut self, f: Finished<'_, (Recording, Identity)>) -> Result<(), OfflineError> {
        let (task, seed, episode) = (f.cell.task.id.clone(), f.cell.seed, f.cell.episode);
        let Some((rec, again)) = f.output else {
            return Err((self.bad)(format!(
                "{task} seed {seed} episode {episode} could not be run: {}",
                f.result.error.unwrap_or_default()
            )));
        };
        let e = self.episodes[&(task, seed, episode)];
        let recorded: Vec<f32> = e.actions.iter().flatten().copied().collect();
        let id = &e.identity;
        if rec.action != recorded || again.success != id.success {
            return Err((self.bad)(format!(
                "{} seed {} episode {} ran differently ({} frames, {} recorded)",
                id.task,
                id.seed,
                id.episode,
                rec.frames,
                e.len()
            )));
        }
        for (t, images) in rec.kept {
            let pair: [RgbImage; 2] =
                images.try_into().map_err(|_| (self.bad)("a frame without both cameras".into()))?;
            self.frames.insert(e.from + t, pair);
        }
        Ok(())
    }
}

/// The oracle's frames: each episode of `d` with clips run again on `jobs` workers, the task of
/// each from `task` (the collection's entry for it), the collecting policy from `catalog`.
pub fn frames(
    catalog: &Catalog,
    d: &Recorded,
    clips: &[Clip],
    horizon: usize,
    data: &DataRoot,
    task: &(dyn Fn(&TaskEntry) -> Result<Task, String> + Sync),
    jobs: usize,
) -> Result<BTreeMap<usize, [RgbImage; 2]>, OfflineError> {
    let bad = |why: String| OfflineError::Protocol(format!("the oracle cannot re-run {}: {why}", d.root.display()));
    let collection: Collection = serde_json::from_value(d.collection.clone())
        .map_err(|e| bad(format!("meta/libero-integral.json holds no collection ({e})")))?;
    let layout = d.layout.as_ref().ok_or_else(|| bad("meta/libero-integral.json has no layout".into()))?;
    let spec = &collection.run;
    let mut wanted: BTreeMap<usize, BTreeSet<usize>> = BTreeMap::new();
    for c in clips {
        wanted.entry(c.episode).or_default().extend(c.start + 1..=c.start + horizon);
    }
    let mut episodes = BTreeMap::new();
    let mut keep = BTreeMap::new();
    let mut tasks: Vec<Task> = Vec::new();
    let mut order = Vec::new();
    // Episodes in dataset order: a task's next to each other, so a worker's slot keeps its scene.
    for (index, frames) in wanted {
        let e = d.episodes.iter().find(|e| e.index == index).ok_or_else(|| bad(format!("no episode {index}")))?;
        let id = &e.identity;
        if !tasks.iter().any(|t| t.id == id.task) {
            let entry = spec
                .tasks
                .iter()
                .find(|t| t.id == id.task)
                .ok_or_else(|| bad(format!("task {} is not in the collection's spec", id.task)))?;
            tasks.push(task(entry).map_err(bad)?);
        }
        let key = (id.task.clone(), id.seed, id.episode);
        keep.insert(key.clone(), frames);
        episodes.insert(key, e);
        order.push((id.task.clone(), id.seed, id.episode));
    }
    let cells = order
        .iter()
        .enumerate()
        .map(|(index, (t, seed, episode))| Cell {
            index,
            task: tasks.iter().find(|x| x.id == *t).expect("pushed above"),
            seed: *seed,
            episode: *episode,
        })
        .collect();
    let runner = Runner { data, spec, jobs, stop_on_error: false };
    let policies = runner.connect(&|worker| catalog.policy(&spec.policy, worker))?;
    let record = Record {
        settings: RecordSettings {
            size: layout.size,
            joints: layout.joints,
            drop_noops: collection.drop_noops,
            prompt: collection.prompt,
        },
        keep,
    };
    let mut keeper = Keeper { episodes, frames: BTreeMap::new(), bad: &bad };
    runner.run(policies, cells, &record, &mut keeper)?;
    Ok(keeper.frames)
}
