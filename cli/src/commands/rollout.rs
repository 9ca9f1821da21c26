use std::collections::BTreeMap;
use std::io::{BufWriter, Write};
use std::path::PathBuf;

use libero_core::observe::camera::{self, Renderer};
use libero_core::observe::trace::trace_line;
use libero_core::observe::tracks::{self, Tracker};
use libero_core::observe::video::Recorder;
use libero_core::run::{Protocol, episode};

use crate::common::{StartArgs, policy_help, start_episode};
use crate::error::{Class, CliError, Result};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    start: StartArgs,
    #[arg(long, long_help = policy_help())]
    policy: String,
    /// Control steps to run (default: the task's step cap).
    #[arg(long)]
    steps: Option<u32>,
    /// Dummy actions before the policy starts (LIBERO evaluations wait 10).
    #[arg(long, default_value_t = 0)]
    wait: u32,
    /// Actions of each chunk executed before asking the policy again.
    #[arg(long, default_value_t = 5)]
    replan: usize,
    #[arg(long)]
    trace: PathBuf,
    /// Add ground-truth visual tracks to every line.
    #[arg(long)]
    tracks: bool,
    /// Also write an agentview video (GIF, 20 fps) with the tracks drawn on it.
    #[arg(long)]
    video: Option<PathBuf>,
    #[arg(long, default_value_t = 256)]
    size: usize,
}

pub fn exec(args: Args) -> Result<()> {
    crate::common::check_size(args.size)?;
    if args.replan == 0 {
        return Err(CliError::usage("--replan must be at least 1"));
    }
    let mut policy = crate::catalog::catalog().policy(&args.policy, 0)?;
    let needs = policy.needs();
    let size = if needs.cameras.is_empty() { args.size } else { needs.image_size.max(args.size) };
    let (loaded, mut env, started) = start_episode(&args.start, size, args.replan)?;
    policy.reset(&started.info, started.stream)?;
    let mut renderer = if needs.cameras.is_empty() { None } else { Some(Renderer::new(&env, needs.image_size)?) };

    let cannot_write = |e: &dyn std::fmt::Display| {
        CliError::new(Class::Infrastructure, format!("cannot write {}: {e}", args.trace.display()))
    };
    let file = std::fs::File::create(&args.trace).map_err(|e| cannot_write(&e))?;
    let mut out = BufWriter::new(file);
    let mut tracker = if args.tracks { Some(Tracker::new(&env, args.size)?) } else { None };
    let mut video_renderer = if args.video.is_some() { Some(Renderer::new(&env, args.size)?) } else { None };
    let mut video = match (&args.video, video_renderer.as_mut()) {
        (Some(path), Some(r)) => Some(Recorder::create(r, path, started.agentview_noise)?),
        _ => None,
    };
    let mut line0 = trace_line(&env, 0, None);
    let mut tracks0 = None;
    if let Some(t) = tracker.as_mut() {
        t.anchor_grid(&env)?;
        let tr = t.observe(&env)?;
        line0["tracks"] = serde_json::to_value(&tr)?;
        tracks0 = Some(tr);
    }
    if let Some(v) = video.as_mut() {
        v.frame(&mut env, tracks0.as_ref())?;
    }
    let cams: BTreeMap<&str, camera::CameraInfo> = libero_interface::View::ALL
        .iter()
        .map(|v| camera::camera_info(&env, v.name(), args.size).map(|i| (v.name(), i)))
        .collect::<std::result::Result<_, _>>()?;
    line0["cameras"] = serde_json::to_value(cams)?;
    writeln!(out, "{line0}").map_err(|e| cannot_write(&e))?;

    let protocol =
        Protocol { wait_steps: args.wait, replan: args.replan, max_steps: args.steps.unwrap_or(loaded.task.max_steps) };
    let mut write_err: Option<String> = None;
    let outcome = episode::run(
        &mut env,
        renderer.as_mut(),
        policy.as_mut(),
        &needs,
        &started,
        &protocol,
        episode::on_step(|e, step, action| {
            let mut line = trace_line(e, step, Some(action));
            let mut observed_tracks = None;
            if let Some(t) = tracker.as_mut() {
                match t.observe(e) {
                    Ok(tr) => {
                        line["tracks"] = serde_json::to_value(&tr).expect("tracks serialize");
                        observed_tracks = Some(tr);
                    }
                    Err(err) => {
                        write_err.get_or_insert(err.to_string());
                    }
                }
                // The wrist grid starts afresh at every horizon, like a policy's chunk.
                if step % tracks::HORIZON == 0
                    && let Err(err) = t.anchor_grid(e)
                {
                    write_err.get_or_insert(err.to_string());
                }
            }
            if let Some(v) = video.as_mut()
                && let Err(err) = v.frame(e, observed_tracks.as_ref())
            {
                write_err.get_or_insert(err.to_string());
            }
            if let Err(err) = writeln!(out, "{line}") {
                write_err.get_or_insert(err.to_string());
            }
        }),
    );
    if let Some(err) = write_err {
        return Err(cannot_write(&err));
    }
    // The episode's perturbations (LIBERO-PRO 2.0's dynamic cases), with their steps, last.
    if !outcome.perturbations.is_empty() {
        let line = serde_json::json!({ "perturbations": outcome.perturbations });
        writeln!(out, "{line}").map_err(|e| cannot_write(&e))?;
    }
    out.flush().map_err(|e| cannot_write(&e))?;
    if let Some(err) = outcome.error {
        let class = if err.kind.is_policy_fault() { Class::Usage } else { Class::Infrastructure };
        return Err(CliError::new(class, err));
    }
    Ok(())
}
