//! `libero-integral`: the command line. One file per command under `commands/`, each a clap
//! `Args` struct and an `exec`; `catalog.rs` wires the policy, world-model and critic tables in; this file maps errors to exit
//! codes.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod catalog;
mod cluster;
mod commands;
mod common;
mod error;

use commands::*;

#[derive(Parser)]
#[command(name = "libero-integral", version, about = "LIBERO and LIBERO-INTEGRAL on MuJoCo, in Rust")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List tasks of a suite.
    Tasks(tasks::Args),
    /// Render a task's init state from the agent-view and wrist cameras.
    Render(render::Args),
    /// Run one episode (or N steps) and write a JSONL trace, one line per control step.
    Rollout(rollout::Args),
    /// Evaluate a policy on a suite: episodes × seeds per task, in parallel, resumable.
    Eval(eval::Args),
    /// Run a policy (the scripted expert by default) over a suite and write a LeRobot dataset:
    /// both cameras, state, actions, the task, ground-truth tracks and each episode's identity.
    Collect(collect::Args),
    /// Join the shard runs of a cluster evaluation (`eval --shard K/N`) into one run, refusing
    /// shards of another run, simulator, data or protocol, and list what is missing.
    Merge(merge::Args),
    /// Rebuild summary.json, report.md and categories.svg of a run and print one format.
    Report(report::Args),
    /// Put several runs side by side (best per column marked), with paired comparisons against
    /// the first run where the task × seed × episode grids match.
    Compare(compare::Args),
    /// Build every task of a suite: parse, assemble and compile its scene, load init state 0 and
    /// take one control step. Prints one line per task and fails if any task fails.
    Check(check::Args),
    /// Solve an embodiment's home arm pose so that its grip site starts where the Panda's does
    /// (position and orientation), and print it for the embodiment's spec file.
    Calibrate(calibrate::Args),
    /// Measure simulation throughput in control steps per second.
    Bench(bench::Args),
    /// List the policies `--policy` accepts (and `select:`'s world models and critics).
    Policies(policies::Args),
    /// List the EGL devices cameras can render on, and which one each worker takes.
    Gpus(gpus::Args),
    /// Check this installation against Python LIBERO's recorded settling, controller, predicates
    /// and images; run it after changing MuJoCo, the data, the machine or the GPU driver.
    Verify(verify::Args),
    /// Score world models offline on a dataset's recorded clips: PSNR and SSIM of their
    /// predicted frames against the recorded future, per view, in the TrAct paper's layout.
    #[command(name = "wm-eval")]
    WmEval(wm_eval::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    libero_core::sim::messages::route_mujoco_messages_to_stderr();
    let result = match cli.command {
        Command::Tasks(a) => tasks::exec(a),
        Command::Render(a) => render::exec(a),
        Command::Rollout(a) => rollout::exec(a),
        Command::Eval(a) => eval::exec(a),
        Command::Collect(a) => collect::exec(a),
        Command::Merge(a) => merge::exec(a),
        Command::Report(a) => report::exec(a),
        Command::Compare(a) => compare::exec(a),
        Command::Check(a) => check::exec(a),
        Command::Calibrate(a) => calibrate::exec(a),
        Command::Bench(a) => bench::exec(a),
        Command::Policies(a) => policies::exec(a),
        Command::Gpus(a) => gpus::exec(a),
        Command::Verify(a) => verify::exec(a),
        Command::WmEval(a) => wm_eval::exec(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
