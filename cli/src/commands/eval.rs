use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use libero_core::data::DataRoot;
use libero_core::results::records::Shard;
use libero_core::results::{EpisodeResult, RunSpec, report};
use libero_core::run::eval::{self, Options, Progress};
use libero_core::run::preset::Overrides;
use libero_core::scene::EmbodimentSpec;
use libero_core::task::Task;

use crate::cluster::{ShardSource, auto_shard};
use crate::common::{RobotInitArg, SampleArgs, cap_steps, only_tasks, policy_help, selected_tasks};
use crate::error::{Class, CliError, Result};

#[derive(clap::Args)]
pub struct Args {
    /// A suite, filtered as for `tasks` (`plus:camera,level=5`, `pro:position`, ...).
    #[arg(long, default_value = "integral")]
    suite: String,
    #[command(flatten)]
    sample: SampleArgs,
    /// Only these task ids (comma-separated).
    #[arg(long, value_delimiter = ',')]
    tasks: Vec<String>,
    #[arg(long, long_help = policy_help())]
    policy: String,
    /// The protocol: openpi (openpi's LIBERO loop, 3 seeds), plus (LIBERO-Plus's: one episode per
    /// task from init state 0, its step caps, robot-init tasks as it runs them) or tract (the TrAct
    /// paper's: 10 episodes, one seed, chunks of 16). Flags given explicitly override it.
    #[arg(long, value_enum, default_value = "openpi")]
    protocol: ProtocolName,
    /// How LIBERO-Plus robot-init tasks start the arm (default: the protocol's; plus:
    /// as-libero-plus-runs, else perturbed).
    #[arg(long, value_enum)]
    robot_init: Option<RobotInitArg>,
    /// Episodes per task per seed (default: the protocol's, else the suite's, else 10).
    #[arg(long)]
    episodes: Option<usize>,
    /// Seeds (default: the protocol's; openpi 0,1,2).
    #[arg(long, value_delimiter = ',')]
    seeds: Option<Vec<u64>>,
    #[arg(long)]
    out: PathBuf,
    /// Parallel workers (default: all cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Continue an interrupted run in --out, skipping finished episodes.
    #[arg(long)]
    resume: bool,
    /// Dummy actions before the policy starts (default: the protocol's, 10).
    #[arg(long)]
    wait: Option<u32>,
    /// Actions of each chunk executed before asking the policy again (default: the protocol's;
    /// openpi 5, tract 16).
    #[arg(long)]
    replan: Option<usize>,
    /// Write agentview videos (GIF, with gripper tracks) of the first K episodes of the first
    /// seed of every task into DIR/videos/.
    #[arg(long, default_value_t = 0)]
    videos: usize,
    /// Also write every episode as DIR/episodes/TASK_sSEED_eEPISODE.npz: actions, robot state
    /// and ground-truth tracks after each step.
    #[arg(long)]
    export: bool,
    /// Put every task on this embodiment instead of the suite's.
    #[arg(long)]
    embodiment: Option<String>,
    /// Cap every task's policy steps at N (for smoke tests; the cap is part of the run).
    #[arg(long)]
    max_steps: Option<u32>,
    /// Run only shard K of N of the run's (task, seed, episode) grid (K from 1; shards are
    /// contiguous and balanced by step caps), or `auto`: K and N from a Slurm array task or a
    /// Kubernetes Indexed Job (with --shards N). Environment variables are read only with auto.
    /// Put each shard in its own --out and join them with `merge`.
    #[arg(long)]
    shard: Option<String>,
    /// The number of shards, for --shard auto in a Kubernetes Indexed Job (its completions).
    #[arg(long)]
    shards: Option<usize>,
    /// Stop the run at the first episode that could not be run (a dead policy server), recording
    /// nothing for it, instead of going on; finished episodes stay on disk.
    #[arg(long)]
    stop_on_error: bool,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum ProtocolName {
    Openpi,
    Plus,
    Tract,
}

/// A bound on episodes per task and seed, far above any benchmark's, so a typo cannot ask for
/// a grid that never ends.
const MAX_EPISODES: usize = 100_000;

/// An indicatif bar on stderr; indicatif hides it when stderr is not a terminal.
struct Bar(indicatif::ProgressBar, Instant);

impl Progress for Bar {
    fn warn(&mut self, message: &str) {
        self.0.suspend(|| eprintln!("warning: {message}"));
    }
    fn note(&mut self, message: &str) {
        self.0.suspend(|| eprintln!("{message}"));
    }
    fn start(&mut self, total: usize, already_done: usize) {
        self.0.set_length(total as u64);
        self.0.set_position(already_done as u64);
        self.1 = Instant::now();
    }
    fn episode(&mut self, r: &EpisodeResult, successes: usize, finished: usize) {
        let minutes = self.1.elapsed().as_secs_f64() / 60.0;
        let rate = (finished as f64 - self.0.position() as f64 + 1.0).max(1.0) / minutes.max(1e-9);
        self.0.inc(1);
        let task = r.task.rsplit('/').next().unwrap_or(&r.task);
        self.0.set_message(format!(
            "success {successes}/{finished} | {rate:.1} episodes/min | {}",
            &task[..task.len().min(48)]
        ));
    }
    fn finish(&mut self) {
        self.0.finish_and_clear();
    }
}

/// `--shard K/N` as given, or `auto` from the scheduler's environment (said on stderr).
fn shard(args: &Args) -> Result<Option<Shard>> {
    let Some(text) = args.shard.as_deref() else {
        return match args.shards {
            Some(_) => Err(CliError::usage("--shards is for --shard auto")),
            None => Ok(None),
        };
    };
    if text != "auto" {
        let s = Shard::parse(text).map_err(CliError::usage)?;
        if args.shards.is_some_and(|n| n != s.count) {
            return Err(CliError::usage(format!("--shard {text} but --shards {}", args.shards.expect("checked"))));
        }
        return Ok(Some(s));
    }
    let (s, source) = auto_shard(args.shards, |k| std::env::var(k).ok()).map_err(CliError::usage)?;
    let from = match source {
        ShardSource::Slurm => {
            "a Slurm array task (SLURM_ARRAY_TASK_ID − SLURM_ARRAY_TASK_MIN + 1 of SLURM_ARRAY_TASK_COUNT)"
        }
        ShardSource::Kubernetes => "a Kubernetes Indexed Job (JOB_COMPLETION_INDEX + 1 of --shards)",
    };
    eprintln!("shard {s} from {from}");
    Ok(Some(s))
}

pub fn exec(args: Args) -> Result<()> {
    let catalog = crate::catalog::catalog();
    catalog.policy(&args.policy, 0)?;
    let mut tasks: Vec<Task> = selected_tasks(&args.suite, &args.sample, args.embodiment.as_deref())?;
    only_tasks(&mut tasks, &args.tasks, &args.suite)?;
    let preset = libero_core::run::preset::preset(match args.protocol {
        ProtocolName::Openpi => "openpi",
        ProtocolName::Plus => "plus",
        ProtocolName::Tract => "tract",
    })
    .expect("every protocol name has a preset");
    for t in &mut tasks {
        t.max_steps = preset.max_steps(t);
    }
    cap_steps(&mut tasks, args.max_steps)?;
    let overrides = Overrides {
        episodes: args.episodes,
        seeds: args.seeds.clone(),
        wait: args.wait,
        replan: args.replan,
        robot_init: args.robot_init.map(Into::into),
    };
    let spec = RunSpec { shard: shard(&args)?, ..preset.spec(&args.policy, &args.suite, &tasks, overrides) };
    let (episodes, seeds) = (spec.episodes_per_task, &spec.seeds);
    if episodes == 0 || seeds.is_empty() {
        return Err(CliError::usage("--episodes must be at least 1 and --seeds must name at least one seed"));
    }
    if episodes > MAX_EPISODES {
        return Err(CliError::usage(format!("--episodes {episodes}: at most {MAX_EPISODES} per task and seed")));
    }
    if args.jobs == Some(0) || spec.replan == 0 {
        return Err(CliError::usage("--jobs and --replan must be at least 1"));
    }
    if let Some(s) = seeds.iter().enumerate().find_map(|(i, s)| seeds[..i].contains(s).then_some(s)) {
        return Err(CliError::usage(format!("--seeds: seed {s} is given twice")));
    }
    let mut missing: BTreeMap<&str, usize> = BTreeMap::new();
    for t in &tasks {
        if EmbodimentSpec::builtin(&t.embodiment).is_err() {
            *missing.entry(t.embodiment.as_str()).or_default() += 1;
        }
    }
    for (e, n) in &missing {
        eprintln!(
            "warning: {n} task(s) need embodiment '{e}', which is not available yet; their episodes are recorded as errors"
        );
    }
    if let Some(shard) = spec.shard
        && libero_core::results::grid::Grid::new(&spec).is_empty()
    {
        eprintln!("shard {shard} holds no episode of this run (more shards than episodes)");
    }
    let data = DataRoot::locate()?;
    let mut availability = libero_core::run::availability::Availability::new(&data);
    let unavailable = tasks.iter().filter(|t| !availability.missing(t).is_empty()).count();
    if unavailable > 0 {
        eprintln!(
            "warning: {unavailable} of {} tasks cannot run here, their data is not installed or their runtime not built (`tasks --suite {} --json` says what each lacks); their episodes are recorded as not run. Add `:available` to the suite to leave them out",
            tasks.len(),
            args.suite
        );
    }
    let jobs = args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let bar = indicatif::ProgressBar::new(0).with_style(
        indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} episodes | {msg}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    let make = |worker| catalog.policy(&args.policy, worker);
    let options = Options {
        jobs,
        resume: args.resume,
        videos: args.videos,
        export: args.export,
        stop_on_error: args.stop_on_error,
    };
    let outcome = eval::run(&data, &tasks, &spec, &args.out, &options, &make, &mut Bar(bar, Instant::now()))?;
    let summary = report::write(&args.out)?;
    print!("{}", report::comparison(std::slice::from_ref(&summary), false));
    eprintln!("wrote {}/episodes.jsonl, summary.json, report.md, categories.svg", args.out.display());
    if !outcome.not_run.is_empty() {
        let n: usize = outcome.not_run.values().sum();
        let kinds: Vec<String> = outcome.not_run.iter().map(|(k, n)| format!("{} {n}", k.name())).collect();
        return Err(CliError::new(
            Class::Infrastructure,
            format!(
                "{} not run ({}), left out of the rates; their errors are in episodes.jsonl; fix the cause and continue with --resume",
                if n == 1 { "1 episode was".to_string() } else { format!("{n} episodes were") },
                kinds.join(", ")
            ),
        ));
    }
    policy_errors(&summary)
}

/// Says how many episodes were the policy's errors, by kind (a 0% table alone reads like a
/// policy that tried); every one of them is exit 1: the run finished, but nothing was evaluated.
fn policy_errors(summary: &libero_core::results::summary::Summary) -> Result<()> {
    let (run, errors) = summary.policy_errors();
    let n: usize = errors.values().sum();
    if n == 0 {
        return Ok(());
    }
    let kinds: Vec<String> = errors.iter().map(|(k, n)| format!("{k} {n}")).collect();
    let line = format!("{n} of {run} episodes ended in the policy's error ({}); see episodes.jsonl", kinds.join(", "));
    if n < run {
        eprintln!("{line}");
        return Ok(());
    }
    Err(CliError::new(
        Class::Failed,
        format!(
            "every episode ended in the policy's error ({}); check what the policy sends (episodes.jsonl holds each error)",
            kinds.join(", ")
        ),
    ))
}
