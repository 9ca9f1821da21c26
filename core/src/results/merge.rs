//! `merge OUT DIR...`: a sharded run's shard directories put back together into one run
//! directory, whose episodes are those of the same run on one machine.
//!
//! Records are resolved by the run-file rules: a finished record supersedes a not-run one, and
//! two finished records that disagree are an error. The merged `run.json` is the unsharded
//! run's, so `eval --resume --out OUT` with the run's own arguments runs exactly what is missing.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use super::fingerprint::Fingerprint;
use super::grid::Grid;
use super::records::{EpisodeResult, RunSpec};
use super::run_dir::{RunDir, RunDirError, differences};

#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    #[error(transparent)]
    RunDir(#[from] RunDirError),
    #[error("merge needs at least one run directory")]
    Nothing,
    #[error("{0} already holds a run; merge into a new folder")]
    OutExists(PathBuf),
    #[error("{dir} is not a shard of the same run as {first} ({detail})")]
    NotSameRun { dir: PathBuf, first: PathBuf, detail: String },
    #[error("{dir} was recorded on another simulator, data or protocol than {first}: {detail}")]
    Drift { dir: PathBuf, first: PathBuf, detail: String },
    #[error(
        "{first} and {second} record different outcomes of {task}, seed {seed}, episode {episode}; remove the wrong one"
    )]
    Conflict { first: PathBuf, second: PathBuf, task: String, seed: u64, episode: usize },
}

/// An episode of the run with no finished record.
#[derive(Debug, Clone, PartialEq)]
pub struct Missing {
    pub task: String,
    pub seed: u64,
    pub episode: usize,
    /// Why: `not run (KIND)` where a shard recorded that, `no record` where none did.
    pub why: String,
}

/// What a merge produced.
#[derive(Debug)]
pub struct Merged {
    pub spec: RunSpec,
    /// Records written to `OUT/episodes.jsonl` (not-run ones included).
    pub records: usize,
    pub missing: Vec<Missing>,
    /// Differences in the project's version or revision, and shards without a fingerprint.
    pub warnings: Vec<String>,
}

/// Merges the run directories `dirs` into `out` (a new folder): `run.json` and `episodes.jsonl`.
pub fn merge(out: &Path, dirs: &[PathBuf]) -> Result<Merged, MergeError> {
    let first_dir = dirs.first().ok_or(MergeError::Nothing)?;
    let out_run = RunDir::new(out);
    if out.join(super::run_dir::RUN_FILE).exists() {
        return Err(MergeError::OutExists(out.to_path_buf()));
    }
    let mut base: Option<(RunSpec, Option<Fingerprint>)> = None;
    let mut warnings = Vec::new();
    let mut kept: HashMap<(String, u64, usize), (usize, EpisodeResult)> = HashMap::new();
    for (i, dir) in dirs.iter().enumerate() {
        let run = RunDir::new(dir);
        let spec = run.spec()?;
        let fingerprint = run.fingerprint()?;
        let whole = RunSpec { shard: None, ..spec.clone() };
        match &base {
            None => base = Some((whole, fingerprint.clone())),
            Some((b, bf)) => {
                if *b != whole {
                    return Err(MergeError::NotSameRun {
                        dir: dir.clone(),
                        first: first_dir.clone(),
                        detail: differences(b, &whole),
                    });
                }
                match (bf, &fingerprint) {
                    (Some(a), Some(f)) => {
                        let d = a.differences(f);
                        if let Some(first) = d.results.first() {
                            return Err(MergeError::Drift { dir: dir.clone(), first: first_dir.clone(), detail: first.clone() });
                        }
                        warnings.extend(d.project.into_iter().map(|w| format!("{}: {w}", dir.display())));
                    }
                    (None, None) => {}
                    _ => warnings.push(format!("{} or {} has no fingerprint (recorded by an older version); their simulators were not compared", dir.display(), first_dir.display())),
                }
            }
        }
        for r in run.records(&spec)? {
            let key = (r.task.clone(), r.seed, r.episode);
            match kept.get(&key) {
                Some((j, old)) if old.finished() && r.finished() && !same_outcome(old, &r) => {
                    return Err(MergeError::Conflict {
                        first: dirs[*j].clone(),
                        second: dir.clone(),
                        task: r.task,
                        seed: r.seed,
                        episode: r.episode,
                    });
                }
                Some((_, old)) if old.finished() || !r.finished() => {}
                _ => {
                    kept.insert(key, (i, r));
                }
            }
        }
    }
    let (spec, fingerprint) = base.expect("at least one directory was read");
    let grid = Grid::new(&spec);
    let mut records = Vec::new();
    let mut missing = Vec::new();
    for c in grid.all() {
        let key = (c.task.id.clone(), c.seed, c.episode);
        let why = match kept.remove(&key) {
            Some((_, r)) => {
                let why =
                    (!r.finished()).then(|| format!("not run ({})", r.error_kind.map_or("unknown", |k| k.name())));
                records.push(r);
                why
            }
            None => Some("no record".to_string()),
        };
        if let Some(why) = why {
            missing.push(Missing { task: key.0, seed: key.1, episode: key.2, why });
        }
    }
    let _lock = out_run.lock()?;
    // run.json last: its presence is what makes the folder a run, so a merge killed partway
    // leaves a folder the next merge writes over.
    out_run.write_episodes(&records)?;
    out_run.write_spec(&spec, fingerprint.as_ref())?;
    Ok(Merged { spec, records: records.len(), missing, warnings })
}

/// Whether two finished records of one episode agree (success, steps, init index, error kind).
fn same_outcome(a: &EpisodeResult, b: &EpisodeResult) -> bool {
    (a.success, a.steps, a.init_index, a.error_kind) == (b.success, b.steps, b.init_index, b.error_kind)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::{EpisodeError, ErrorKind};
    use crate::results::records::Shard;
    use crate::results::records::TaskEntry;
    use crate::task::variation::RobotInitMode;

    fn spec(shard: Option<Shard>) -> RunSpec {
        let tasks = (0..3)
            .map(|i| TaskEntry {
                id: format!("t{i}"),
                category: None,
                embodiment: "panda".into(),
                max_steps: 100 * (i + 1),
                base_suite: None,
                dimension: None,
                level: None,
            })
            .collect();
        RunSpec {
            policy: "zero".into(),
            suite: "s".into(),
            tasks,
            seeds: vec![0, 1],
            episodes_per_task: 2,
            wait_steps: 10,
            replan: 5,
            protocol: "openpi".into(),
            robot_init: RobotInitMode::Perturbed,
            shard,
        }
    }

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("merge-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    fn outcome(task: &str, seed: u64, episode: usize) -> EpisodeResult {
        let success = (seed as usize + episode + task.len()).is_multiple_of(2);
        EpisodeResult {
            success,
            steps: 5,
            error: None,
            error_kind: None,
            ..EpisodeResult::failed(task, seed, episode, episode, EpisodeError::new(ErrorKind::Internal, ""))
        }
    }

    /// Shard `k` of 3 recorded as a run directory, with every one of its episodes.
    fn shard(root: &Path, k: usize, skip: usize) -> PathBuf {
        let s = spec(Some(Shard { index: k, count: 3 }));
        let dir = root.join(format!("shard-{k}"));
        let run = RunDir::new(&dir);
        run.prepare(&s, || None, false).unwrap();
        let mut a = run.appender().unwrap();
        for c in Grid::new(&s).cells().skip(skip) {
            a.append(&outcome(&c.task.id, c.seed, c.episode)).unwrap();
        }
        dir
    }

    #[test]
    fn merged_shards_equal_the_whole_run_and_a_lost_shard_is_listed() {
        let root = tmp("whole");
        let dirs: Vec<PathBuf> = (1..=3).map(|k| shard(&root, k, 0)).collect();
        let m = merge(&root.join("merged"), &dirs).unwrap();
        assert!(m.missing.is_empty() && m.warnings.is_empty());
        let merged = RunDir::new(&root.join("merged"));
        assert_eq!(merged.spec().unwrap(), spec(None));
        let whole: Vec<EpisodeResult> =
            Grid::new(&spec(None)).all().map(|c| outcome(&c.task.id, c.seed, c.episode)).collect();
        assert_eq!(merged.records(&spec(None)).unwrap(), whole);
        assert!(matches!(merge(&root.join("merged"), &dirs), Err(MergeError::OutExists(_))));
        // A merge killed before its run.json: the next one writes over what it left.
        std::fs::remove_file(root.join("merged").join(crate::results::run_dir::RUN_FILE)).unwrap();
        std::fs::write(root.join("merged").join("episodes.jsonl"), "{\"torn").unwrap();
        merge(&root.join("merged"), &dirs).unwrap();
        assert_eq!(merged.records(&spec(None)).unwrap(), whole);
        // Shard 2 lost: its episodes are listed as having no record.
        let m = merge(&root.join("partial"), &[dirs[0].clone(), dirs[2].clone()]).unwrap();
        let lost: Vec<(String, u64, usize)> = Grid::new(&spec(Some(Shard { index: 2, count: 3 })))
            .cells()
            .map(|c| (c.task.id.clone(), c.seed, c.episode))
            .collect();
        assert_eq!(m.missing.iter().map(|x| (x.task.clone(), x.seed, x.episode)).collect::<Vec<_>>(), lost);
        assert!(m.missing.iter().all(|x| x.why == "no record"));
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn shards_of_another_run_and_disagreeing_records_are_refused() {
        let root = tmp("refused");
        let a = shard(&root, 1, 0);
        let other = root.join("other");
        RunDir::new(&other)
            .prepare(&RunSpec { replan: 8, ..spec(Some(Shard { index: 2, count: 3 })) }, || None, false)
            .unwrap();
        let err = merge(&root.join("m1"), &[a.clone(), other]).unwrap_err().to_string();
        assert!(err.contains("not a shard of the same run") && err.contains("replan 5 there, 8 now"), "{err}");
        // The same shard run twice with a different outcome for one episode.
        let b = a;
        let again = root.join("again");
        std::fs::create_dir_all(&again).unwrap();
        std::fs::copy(b.join("run.json"), again.join("run.json")).unwrap();
        let one = spec(Some(Shard { index: 1, count: 3 }));
        let c = Grid::new(&one).cells().next().unwrap();
        let flipped = EpisodeResult {
            success: !outcome(&c.task.id, c.seed, c.episode).success,
            ..outcome(&c.task.id, c.seed, c.episode)
        };
        RunDir::new(&again).appender().unwrap().append(&flipped).unwrap();
        let err = merge(&root.join("m2"), &[b, again]).unwrap_err().to_string();
        assert!(err.contains("record different outcomes of t0, seed 0, episode 0"), "{err}");
        std::fs::remove_dir_all(&root).unwrap();
    }
}
