use crate::error::Result;

#[derive(clap::Args)]
pub struct Args {}

/// One line per policy: its syntax and what it is (the README's list is this output).
pub fn exec(_: Args) -> Result<()> {
    for e in libero_world_models::registry().entries() {
        println!("{}\t{}", e.syntax, e.help);
    }
    Ok(())
}
