//! `collect` on the episode runner ([`libero_core::run::runner`]): every episode watched by a
//! [`Recorder`], handed to the [`DatasetWriter`] in the run's order whatever `--jobs` is, so the
//! same command gives the same dataset. An episode the infrastructure failed stops the
//! collection there (the episodes after it would otherwise be written out of order); the
//! episodes before it are committed, and `--resume` continues from it.

use std::collections::{BTreeMap, BTreeSet};

use libero_core::data::DataRoot;
use libero_core::error::{EpisodeError, ErrorKind};
use libero_core::observe::camera::Renderer;
use libero_core::results::{EpisodeResult, RunSpec};
use libero_core::run::Outcome;
use libero_core::run::runner::{self, Cell, Episodes, Finished, MakePolicy, Runner, Sink};
use libero_core::run::start::Started;
use libero_core::sim::Env;
use libero_core::task::Task;
use libero_interface::{PolicyError, Prompt};
use serde::{Deserialize, Serialize};

use crate::record::{Recorder, Recording};
use crate::writer::{DatasetWriter, Identity, WriteError};

#[derive(Debug, thiserror::Error)]
pub enum CollectError {
    #[error(transparent)]
    Write(#[from] WriteError),
    #[error(transparent)]
    Policy(#[from] PolicyError),
    #[error("{task}, seed {seed}, episode {episode} could not be run ({kind}): {message}")]
    Episode { task: String, seed: u64, episode: usize, kind: &'static str, message: String },
}

impl CollectError {
    fn episode(r: EpisodeResult) -> Self {
        CollectError::Episode {
            task: r.task,
            seed: r.seed,
            episode: r.episode,
            kind: r.error_kind.map_or("internal", |k| k.name()),
            message: r.error.unwrap_or_default(),
        }
    }
}

/// What a collection is, as `meta/libero-integral.json` keeps it: a resumed collection must be
/// the same, and `wm-eval`'s oracle runs its episodes again from it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Collection {
    /// The episodes: policy, tasks, seeds, episodes per seed, protocol.
    pub run: RunSpec,
    pub success_only: bool,
    pub drop_noops: bool,
    /// Which task text the episodes carry (collections from before the choice: the BDDL's).
    #[serde(default)]
    pub prompt: Prompt,
}

/// How episodes are recorded.
#[derive(Debug, Clone)]
pub struct RecordSettings {
    /// Image side.
    pub size: usize,
    /// The joint-state width (the widest arm of the collection).
    pub joints: usize,
    pub drop_noops: bool,
    /// The task text each episode carries, as `eval` would prompt with it.
    pub prompt: Prompt,
}

/// The runner's [`Episodes`] for a dataset: a [`Recorder`] on every episode, keeping the images
/// of chosen frames as drawn (`wm-eval`'s oracle; `collect` keeps none).
pub struct Record {
    pub settings: RecordSettings,
    /// Per (task, seed, episode), the frames whose images to keep.
    pub keep: BTreeMap<(String, u64, usize), BTreeSet<usize>>,
}

impl Episodes for Record {
    type Watch<'r> = Recorder<'r>;
    type Output = (Recording, Identity);

    fn recording_size(&self, _cell: &Cell) -> Option<usize> {
        Some(self.settings.size)
    }

    fn watch<'r>(
        &self,
        cell: &Cell,
        env: &Env,
        recording: Option<&'r mut Renderer>,
        _started: &Started,
    ) -> Result<Recorder<'r>, EpisodeError> {
        let internal = |e: String| EpisodeError::new(ErrorKind::Internal, e);
        let renderer = recording.ok_or_else(|| internal("no recording renderer".into()))?;
        let keep = self.keep.get(&(cell.task.id.clone(), cell.seed, cell.episode)).cloned().unwrap_or_default();
        Ok(Recorder::new(env, renderer, 20.0, self.settings.joints, self.settings.drop_noops)
            .map_err(internal)?
            .keeping(keep))
    }

    fn finish(
        &self,
        cell: &Cell,
        watch: Recorder<'_>,
        started: &Started,
        outcome: &Outcome,
    ) -> Result<(Recording, Identity), EpisodeError> {
        let rec = watch.finish().map_err(|e| EpisodeError::new(ErrorKind::Internal, e))?;
        let id = Identity {
            task: cell.task.id.clone(),
            instruction: self.settings.prompt.text(&started.info).to_string(),
            seed: cell.seed,
            episode: cell.episode,
            init_index: started.init_index,
            variant: started.variant,
            success: outcome.success,
        };
        Ok((rec, id))
    }
}

/// What a collection did.
#[derive(Debug, Default)]
pub struct Collected {
    pub kept: usize,
    pub left_out: usize,
    pub frames: usize,
    pub already: usize,
}

/// The dataset writer as the runner's sink: episodes put back in the run's order, then
/// written (or, with `success_only`, marked left out).
struct Writing<'w, P> {
    writer: &'w mut DatasetWriter,
    success_only: bool,
    /// The indices of the cells to run, in order, and how many are written.
    order: Vec<usize>,
    next: usize,
    waiting: BTreeMap<usize, (Recording, Identity)>,
    collected: Collected,
    progress: P,
}

impl<P: FnMut(usize, usize, &Identity)> Sink<(Recording, Identity)> for Writing<'_, P> {
    type Error = CollectError;

    fn has(&self, cell: &Cell) -> bool {
        self.writer.has(&cell.task.id, cell.seed, cell.episode)
    }

    fn start(&mut self, todo: &[Cell], already: usize) {
        self.order = todo.iter().map(|c| c.index).collect();
        self.collected.already = already;
    }

    /// The writer takes episodes in run order; cells taken in that order keep few waiting.
    fn in_order(&self) -> bool {
        true
    }

    fn accept(&mut self, f: Finished<'_, (Recording, Identity)>) -> Result<(), CollectError> {
        // The runner stops at an episode that was not run; one of those never reaches here.
        let Some(out) = f.output else { return Err(CollectError::episode(f.result)) };
        self.waiting.insert(f.cell.index, out);
        while let Some((rec, id)) = self.order.get(self.next).and_then(|i| self.waiting.remove(i)) {
            self.next += 1;
            if self.success_only && !id.success {
                self.writer.skip(&id);
                self.collected.left_out += 1;
            } else {
                self.writer.append(&rec, &id)?;
                self.collected.kept += 1;
                self.collected.frames += rec.frames;
            }
            (self.progress)(self.next, self.order.len(), &id);
        }
        Ok(())
    }
}

/// Runs `spec`'s episodes of `tasks` into `writer` on `jobs` workers, one policy per worker from
/// `make_policy`; `progress(done, total, identity)` after each written episode.
#[allow(clippy::too_many_arguments)]
pub fn collect(
    data: &DataRoot,
    tasks: &[Task],
    spec: &RunSpec,
    settings: RecordSettings,
    success_only: bool,
    jobs: usize,
    writer: &mut DatasetWriter,
    make_policy: &MakePolicy,
    progress: impl FnMut(usize, usize, &Identity),
) -> Result<Collected, CollectError> {
    let runner = Runner { data, spec, jobs, stop_on_error: true };
    let policies = runner.connect(make_policy)?;
    let episodes = Record { settings, keep: BTreeMap::new() };
    let mut sink = Writing {
        writer,
        success_only,
        order: vec![],
        next: 0,
        waiting: BTreeMap::new(),
        collected: Collected::default(),
        progress,
    };
    let ran = runner.run(policies, runner::cells(tasks, spec), &episodes, &mut sink);
    // What was written before a failure is committed either way.
    let Writing { writer, collected, .. } = sink;
    writer.commit()?;
    match ran?.stopped {
        Some(r) => Err(CollectError::episode(r)),
        None => Ok(collected),
    }
}
