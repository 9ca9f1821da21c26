//! `merge OUT DIR...`: the shard runs of a cluster evaluation joined into one run.

use std::path::PathBuf;

use libero_core::results::merge::{self, MergeError};
use libero_core::results::report;

use crate::error::{Class, CliError, Result};

#[derive(clap::Args)]
pub struct Args {
    /// The merged run directory (new).
    out: PathBuf,
    /// The shard run directories (`eval --shard K/N --out ...`).
    #[arg(required = true, num_args = 1..)]
    dirs: Vec<PathBuf>,
}

/// How many missing episodes are listed one per line.
const LISTED: usize = 20;

pub fn exec(args: Args) -> Result<()> {
    let m = merge::merge(&args.out, &args.dirs).map_err(|e| match e {
        MergeError::RunDir(e) => CliError::from(e),
        e => CliError::usage(e),
    })?;
    for w in &m.warnings {
        eprintln!("warning: {w}");
    }
    let summary = report::write(&args.out)?;
    print!("{}", report::comparison(std::slice::from_ref(&summary), false));
    eprintln!(
        "merged {} runs into {}: {} episode records; wrote run.json, episodes.jsonl, summary.json, report.md",
        args.dirs.len(),
        args.out.display(),
        m.records
    );
    if m.missing.is_empty() {
        return Ok(());
    }
    for x in m.missing.iter().take(LISTED) {
        eprintln!("missing: {}, seed {}, episode {}: {}", x.task, x.seed, x.episode, x.why);
    }
    if m.missing.len() > LISTED {
        eprintln!("missing: … and {} more", m.missing.len() - LISTED);
    }
    Err(CliError::new(
        Class::Infrastructure,
        format!(
            "{} episodes of the run are missing (listed above); run them with the run's own eval arguments, without --shard, and --resume --out {}",
            m.missing.len(),
            args.out.display()
        ),
    ))
}
