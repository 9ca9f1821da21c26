use crate::catalog::catalog;
use crate::error::Result;

#[derive(clap::Args)]
pub struct Args {
    /// List the world models `select:`'s `world_model=` takes instead.
    #[arg(long, conflicts_with = "critics")]
    pub world_models: bool,
    /// List the critics `select:`'s `critic=` takes instead.
    #[arg(long)]
    pub critics: bool,
}

/// One line per entry: its syntax and what it is (the README's list is this output).
pub fn exec(args: Args) -> Result<()> {
    let c = catalog();
    let lines: Vec<(&str, &str)> = if args.world_models {
        c.world_models.entries().iter().map(|e| (e.syntax, e.help)).collect()
    } else if args.critics {
        c.critics.entries().iter().map(|e| (e.syntax, e.help)).collect()
    } else {
        c.policies.entries().iter().map(|e| (e.syntax, e.help)).collect()
    };
    for (syntax, help) in lines {
        println!("{syntax}\t{help}");
    }
    Ok(())
}
