use libero_interface::Registry;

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
    if args.world_models {
        print(&c.world_models)
    } else if args.critics {
        print(&c.critics)
    } else {
        print(&c.policies)
    }
    Ok(())
}

fn print<T: ?Sized>(table: &Registry<T>) {
    for e in table.entries() {
        println!("{}\t{}", e.syntax, e.help);
    }
}
