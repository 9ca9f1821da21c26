use std::path::PathBuf;

use libero_core::results::{compare, report};

use crate::error::{Class, CliError, Result};

#[derive(Clone, Copy, clap::ValueEnum)]
enum Format {
    Md,
    Latex,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum Reference {
    /// The published rows of the runs' benchmark.
    Paper,
    /// The TrAct paper's LIBERO-INTEGRAL rows.
    Tract,
    /// LIBERO-Plus's leaderboard.
    Plus,
    /// LIBERO-PRO's leaderboard.
    Pro,
    /// LIBERO-PRO 2.0's static and runtime leaderboards.
    Pro2,
}

#[derive(clap::Args)]
pub struct Args {
    /// Run directories (two or more, or one with --reference).
    #[arg(required = true, num_args = 1..)]
    dirs: Vec<PathBuf>,
    /// Add published results as rows, with their sources.
    #[arg(long, value_enum)]
    reference: Option<Reference>,
    #[arg(long, value_enum, default_value = "md")]
    format: Format,
    /// Also write a bar chart of success by category.
    #[arg(long)]
    svg: Option<PathBuf>,
    /// Row labels, one per run (comma-separated; default: each run's policy).
    #[arg(long, value_delimiter = ',')]
    names: Vec<String>,
}

pub fn exec(args: Args) -> Result<()> {
    if !args.names.is_empty() && args.names.len() != args.dirs.len() {
        return Err(CliError::usage(format!("--names: {} names for {} runs", args.names.len(), args.dirs.len())));
    }
    if args.dirs.len() < 2 && args.reference.is_none() {
        return Err(CliError::usage("compare needs two run directories, or one with --reference"));
    }
    let refs = match args.reference {
        None => compare::References::None,
        Some(Reference::Paper) => compare::References::Paper,
        Some(Reference::Tract) => compare::References::Of("integral"),
        Some(Reference::Plus) => compare::References::Of("plus"),
        Some(Reference::Pro) => compare::References::Of("pro"),
        Some(Reference::Pro2) => compare::References::Of("pro2"),
    };
    let (text, runs) = compare::compare(&args.dirs, &args.names, matches!(args.format, Format::Latex), refs)?;
    // Runs side by side should differ only in the policy: say where their fingerprints do not.
    let first = runs.first().and_then(|r| r.fingerprint.as_ref());
    for (dir, run) in args.dirs.iter().zip(&runs).skip(1) {
        if let (Some(a), Some(b)) = (first, run.fingerprint.as_ref()) {
            let d = a.differences(b);
            for field in d.results.iter().chain(&d.project) {
                eprintln!("warning: {} vs {}: {field}", args.dirs[0].display(), dir.display());
            }
        }
    }
    print!("{text}");
    if let Some(path) = &args.svg {
        std::fs::write(path, report::svg_chart(&runs))
            .map_err(|e| CliError::new(Class::Infrastructure, format!("cannot write {}: {e}", path.display())))?;
    }
    Ok(())
}
