use std::io::Write;

use libero_core::data::DataRoot;

use crate::common::selected_tasks;
use crate::error::Result;

#[derive(clap::Args)]
pub struct Args {
    /// integral, libero_10, libero_goal, libero_object, libero_spatial, libero_90, libero, pro,
    /// all, or a suite file (.toml)
    #[arg(long, default_value = "integral")]
    suite: String,
    /// Put every task on this embodiment instead of the suite's.
    #[arg(long)]
    embodiment: Option<String>,
    /// Print a JSON array instead of a table.
    #[arg(long)]
    json: bool,
}

pub fn exec(args: Args) -> Result<()> {
    let mut tasks = selected_tasks(&args.suite, args.embodiment.as_deref())?;
    let data = DataRoot::locate()?;
    for t in &mut tasks {
        t.language = match t.paraphrase() {
            Some(p) => p.to_string(),
            None => libero_core::task::bddl::parse_file(&data.file(&t.bddl)?)?.language,
        };
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&tasks)?);
    } else {
        let mut out = std::io::stdout().lock();
        let width = tasks.iter().map(|t| t.id.len()).max().unwrap_or(2);
        writeln!(out, "{:<4} {:<10} {:<6} {:<10} {:<width$} language", "#", "category", "robot", "max_steps", "id")?;
        for (i, t) in tasks.iter().enumerate() {
            writeln!(out, "{:<4} {:<10} {:<6} {:<10} {:<width$} {}", i, t.category.as_deref().unwrap_or("-"), t.embodiment, t.max_steps, t.id, t.language)?;
        }
    }
    Ok(())
}
