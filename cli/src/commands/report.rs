use std::path::PathBuf;

use libero_core::results::report;

use crate::error::Result;

#[derive(Clone, Copy, clap::ValueEnum)]
enum Format {
    Md,
    Csv,
    Latex,
    Svg,
    Json,
}

#[derive(clap::Args)]
pub struct Args {
    dir: PathBuf,
    #[arg(long, value_enum, default_value = "md")]
    format: Format,
}

pub fn exec(args: Args) -> Result<()> {
    let s = report::write(&args.dir)?;
    let text = match args.format {
        Format::Md => report::markdown(&s),
        Format::Csv => report::csv(&s),
        Format::Latex => {
            report::comparison(std::slice::from_ref(&s), true)
                + "\n"
                + &libero_core::results::breakdown::tables(&s, true)
        }
        Format::Svg => report::svg_chart(std::slice::from_ref(&s)),
        Format::Json => serde_json::to_string_pretty(&s)?,
    };
    print!("{text}");
    Ok(())
}
