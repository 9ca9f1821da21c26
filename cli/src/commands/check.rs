use std::time::Instant;

use libero_core::data::DataRoot;
use libero_core::run::Start;
use libero_core::sim::{DUMMY_ACTION, Env};

use crate::common::{SampleArgs, find_task, load, selected_tasks};
use crate::error::{Class, CliError, Result};

#[derive(clap::Args)]
pub struct Args {
    /// A suite, filtered as for `tasks` (`pro`, `plus:camera`, ...).
    #[arg(long, default_value = "libero")]
    suite: String,
    #[command(flatten)]
    sample: SampleArgs,
    /// Only tasks whose id contains this text.
    #[arg(long)]
    filter: Option<String>,
    /// Only these task ids (comma-separated; any suite's).
    #[arg(long, value_delimiter = ',')]
    tasks: Vec<String>,
    #[arg(long)]
    embodiment: Option<String>,
    /// Tasks checked in parallel.
    #[arg(long, default_value_t = 1)]
    jobs: usize,
}

pub fn exec(args: Args) -> Result<()> {
    if args.jobs == 0 {
        return Err(CliError::usage("--jobs must be at least 1"));
    }
    let tasks: Vec<_> = if args.tasks.is_empty() {
        selected_tasks(&args.suite, &args.sample, args.embodiment.as_deref())?
            .into_iter()
            .filter(|t| args.filter.as_deref().is_none_or(|f| t.id.contains(f)))
            .collect()
    } else {
        args.tasks.iter().map(|id| find_task(id, None, args.embodiment.as_deref())).collect::<Result<_>>()?
    };
    if tasks.is_empty() {
        return Err(CliError::usage(format!("no task of suite '{}' matches the filter", args.suite)));
    }
    DataRoot::locate()?;
    let total = tasks.len();
    let mut failures = Vec::new();
    libero_core::run::pool::run(
        args.jobs,
        tasks.into_iter().enumerate(),
        |_| (),
        |_, (i, task)| {
            let t0 = Instant::now();
            // Build, start from init state 0 with the task's variations and each entry of its
            // variant pool in turn, and take one step.
            let outcome = (|| -> Result<(i32, i32)> {
                let loaded = load(task.clone(), 64)?;
                let mut env = Env::new(loaded.scene.clone());
                for variant in 0..task.pool.len().max(1) {
                    libero_core::run::start(&mut env, &loaded.states, &task, &Start { variant, ..Start::default() })
                        .map_err(|e| {
                            crate::error::CliError::new(crate::error::Class::Failed, format!("variant {variant}: {e}"))
                        })?;
                }
                env.step(&DUMMY_ACTION, |_| {})?;
                let f = loaded.scene.model.ffi();
                Ok((f.nq, f.nbody))
            })();
            (i, task.id, t0.elapsed().as_secs_f64(), outcome)
        },
        |_| false,
        |(i, id, seconds, outcome)| -> Result<()> {
            match outcome {
                Ok((nq, nbody)) => {
                    println!("[{:>3}/{total}] ok    {id} (nq {nq}, {nbody} bodies, {seconds:.1} s)", i + 1)
                }
                Err(e) => {
                    println!("[{:>3}/{total}] FAIL  {id}: {e}", i + 1);
                    failures.push(id);
                }
            }
            Ok(())
        },
    )?;
    if failures.is_empty() {
        println!("all {total} tasks build and step");
        Ok(())
    } else {
        Err(CliError::new(
            Class::Failed,
            format!("{} of {total} tasks failed: {}", failures.len(), failures.join(", ")),
        ))
    }
}
