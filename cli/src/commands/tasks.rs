use std::io::Write;

use libero_core::data::DataRoot;
use libero_core::run::availability::Availability;

use crate::common::{SampleArgs, selected_tasks};
use crate::error::Result;

#[derive(clap::Args)]
pub struct Args {
    /// integral, libero_10, libero_goal, libero_object, libero_spatial, libero_90, libero, pro,
    /// plus, all, a LIBERO-PRO suite (libero_goal_swap, ...) or a suite file (.toml); filtered
    /// with `:WORD,...` (plus:camera, plus:level=5,libero_goal, pro:position, plus:available; the
    /// words are in docs/src/variants.md)
    #[arg(long, default_value = "integral")]
    suite: String,
    #[command(flatten)]
    sample: SampleArgs,
    /// Put every task on this embodiment instead of the suite's.
    #[arg(long)]
    embodiment: Option<String>,
    /// Print a JSON array instead of a table.
    #[arg(long)]
    json: bool,
}

pub fn exec(args: Args) -> Result<()> {
    let mut tasks = selected_tasks(&args.suite, &args.sample, args.embodiment.as_deref())?;
    let data = DataRoot::locate()?;
    // Each BDDL is read once (variant tasks share their base task's), for both.
    let mut availability = Availability::new(&data);
    availability.mark(&mut tasks);
    for t in &mut tasks {
        t.language = t.paraphrase().or(availability.language(t)).unwrap_or_default().to_string();
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&tasks)?);
    } else {
        let mut out = std::io::stdout().lock();
        let width = tasks.iter().map(|t| t.id.len()).max().unwrap_or(2);
        writeln!(
            out,
            "{:<5} {:<12} {:<5} {:<6} {:<9} {:<width$} language",
            "#", "category", "level", "robot", "max_steps", "id"
        )?;
        for (i, t) in tasks.iter().enumerate() {
            let category = t.category.as_deref().or(t.dimension.as_deref()).unwrap_or("-");
            let category = category.split_whitespace().next().unwrap_or(category);
            let level = t.level.map_or("-".to_string(), |l| l.to_string());
            let missing =
                if t.available { String::new() } else { format!("  [unavailable: {}]", t.missing.join("; ")) };
            writeln!(
                out,
                "{:<5} {:<12} {:<5} {:<6} {:<9} {:<width$} {}{missing}",
                i, category, level, t.embodiment, t.max_steps, t.id, t.language
            )?;
        }
    }
    let unavailable = tasks.iter().filter(|t| !t.available).count();
    if unavailable > 0 {
        eprintln!(
            "{unavailable} of {} tasks cannot run here: their data is not installed or their runtime not built (`missing` in --json says what each lacks)",
            tasks.len()
        );
    }
    Ok(())
}
