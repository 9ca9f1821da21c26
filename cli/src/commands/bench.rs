use std::sync::Arc;
use std::time::Instant;

use libero_core::bench::{StepBench, StepRate, steps_per_second};
use serde_json::json;

use crate::common::{ImageArgs, find_task, load, policy_help};
use crate::error::{Class, CliError, Result};

#[derive(clap::Args)]
pub struct Args {
    #[arg(
        long,
        default_value = "libero_10/LIVING_ROOM_SCENE2_put_both_the_alphabet_soup_and_the_tomato_sauce_in_the_basket"
    )]
    task: String,
    #[arg(long, default_value_t = 200)]
    steps: u32,
    #[command(flatten)]
    image: ImageArgs,
    /// Comma-separated camera names, or `none` for physics only.
    #[arg(long, default_value = "agentview,wrist")]
    cameras: String,
    /// Parallel environments, one thread each.
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// Where actions come from; job J gets worker J's policy, reset with stream J.
    #[arg(long, default_value = "random", long_help = policy_help())]
    policy: String,
    #[arg(long)]
    json: bool,
}

pub fn exec(args: Args) -> Result<()> {
    let (size, drawing) = args.image.checked()?;
    let cams: Vec<String> =
        if args.cameras == "none" { vec![] } else { args.cameras.split(',').map(str::to_string).collect() };
    for c in &cams {
        if c.parse::<libero_interface::View>().is_err() {
            return Err(CliError::usage(format!(
                "--cameras: unknown camera '{c}' (cameras: agentview, wrist, or none)"
            )));
        }
    }
    if args.jobs == 0 {
        return Err(CliError::usage("--jobs must be at least 1"));
    }
    let catalog = crate::catalog::catalog();
    catalog.policy(&args.policy, 0)?;
    let t0 = Instant::now();
    let loaded = load(find_task(&args.task, None, None)?, size)?;
    let setup = t0.elapsed().as_secs_f64();
    let bench = StepBench { cameras: cams.clone(), size, steps: args.steps, jobs: args.jobs, drawing };
    let make = |j: usize| catalog.policy(&args.policy, j).map_err(|e| e.to_string());
    let StepRate { steps_per_second: rate, seconds: wall } =
        steps_per_second(&loaded.task, &Arc::clone(&loaded.scene), &loaded.states, &bench, &make)
            .map_err(|e| CliError::new(Class::Infrastructure, e))?;
    let (id, steps, jobs) = (&args.task, args.steps, args.jobs);
    if args.json {
        println!(
            "{}",
            json!({"task": id, "steps": steps, "cameras": cams, "size": size, "jobs": jobs, "steps_per_second": rate, "seconds": wall, "setup_seconds": setup})
        );
    } else {
        println!(
            "{id}: {rate:.1} control steps/s ({jobs} job(s) × {steps} steps, cameras: {}, {size}²; setup {setup:.1} s)",
            if cams.is_empty() { "none".to_string() } else { cams.join(",") }
        );
    }
    Ok(())
}
