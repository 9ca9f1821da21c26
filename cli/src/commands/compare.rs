use std::path::PathBuf;

use libero_core::results::{compare, report};

use crate::error::{CliError, Class, Result};

#[derive(Clone, Copy, clap::ValueEnum)]
enum Format {
    Md,
    Latex,
}

#[derive(clap::Args)]
pub struct Args {
    #[arg(required = true, num_args = 2..)]
    dirs: Vec<PathBuf>,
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
    let (text, runs) = compare::compare(&args.dirs, &args.names, matches!(args.format, Format::Latex))?;
    print!("{text}");
    if let Some(path) = &args.svg {
        std::fs::write(path, report::svg_chart(&runs)).map_err(|e| CliError::new(Class::Infrastructure, format!("cannot write {}: {e}", path.display())))?;
    }
    Ok(())
}
