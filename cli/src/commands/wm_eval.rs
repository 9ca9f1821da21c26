//! `wm-eval --dataset DIR --world-model SPEC... --out DIR`: world models scored offline on a
//! dataset's recorded clips (the `libero-wm-eval` crate), written as `scores.json` and
//! `report.md`. World models scored into the same `--out` on the same clips are reported side
//! by side, paired against the first.

use std::path::PathBuf;

#[derive(Clone, Copy, clap::ValueEnum)]
enum Condition {
    Tracks,
    Actions,
}

#[derive(clap::Args)]
pub struct Args {
    /// A dataset `collect` wrote (LeRobot v3.0 or v2.1).
    #[arg(long)]
    dataset: PathBuf,
    /// `copy-last-frame` (the floor), `oracle` (the simulator's own future: each episode run
    /// again from its identity) or `ws://HOST:PORT` (a remote world model), optionally named
    /// for the report as `NAME=SPEC` (`twm=ws://gpu1:8001`); repeat to score several on the
    /// same clips.
    #[arg(long = "world-model", required = true, value_name = "SPEC")]
    world_models: Vec<String>,
    /// What a remote world model is conditioned on: the clip's ground-truth gripper tracks or
    /// its recorded actions.
    #[arg(long, value_enum, default_value = "tracks")]
    condition: Condition,
    /// Predicted steps per clip (the TrAct paper's chunk horizon).
    #[arg(long, default_value_t = 16)]
    horizon: usize,
    /// Clips per task.
    #[arg(long, default_value_t = 10)]
    clips: usize,
    /// Seed of the clips' draw.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The learned metrics' networks, as ONNX files you export (`lpips=FILE.onnx`,
    /// `fid=FILE.onnx`, `fvd=FILE.onnx`; the docs' "Scoring world models" says how); repeat for
    /// several. PSNR and SSIM need none.
    #[arg(long = "metric-model", value_name = "KIND=FILE")]
    metric_models: Vec<String>,
    /// Workers for the oracle's re-runs (default: one per core).
    #[arg(long)]
    jobs: Option<usize>,
    /// Where `scores.json` and `report.md` go; world models already scored there on the same
    /// clips stay in the report. Both are rewritten after each world model.
    #[arg(long)]
    out: PathBuf,
    /// Continue an interrupted wm-eval: world models already scored in --out on the same clips
    /// are kept and not scored again.
    #[arg(long)]
    resume: bool,
}

#[cfg(not(feature = "wm-eval"))]
pub fn exec(_args: Args) -> crate::error::Result<()> {
    Err(crate::error::CliError::not_built("wm-eval", "wm-eval"))
}

#[cfg(feature = "wm-eval")]
pub use built::exec;

#[cfg(feature = "wm-eval")]
mod built {
    use std::path::Path;

    use libero_core::data::DataRoot;
    use libero_core::results::lock::DirLock;
    use libero_dataset::read::{ReadError, Recorded};
    use libero_interface::Conditioning;
    use libero_policies::openpi::Remote;
    use libero_wm_eval::networks::{self, Metric, Network};
    use libero_wm_eval::{self as offline, Model, Networks, Protocol, Scores};
    use libero_world_models::remote::RemoteWorldModel;

    use super::{Args, Condition};
    use crate::common::find_task;
    use crate::error::{Class, CliError, Result};

    fn model(spec: &str, d: &Recorded, clips: &[offline::Clip], horizon: usize, jobs: usize) -> Result<Model> {
        match spec {
            "copy-last-frame" => Ok(Model::CopyLastFrame),
            "oracle" => {
                let data = DataRoot::locate()?;
                let task = |e: &libero_core::results::TaskEntry| {
                    let mut t = find_task(&e.id, None, Some(&e.embodiment)).map_err(|e| e.to_string())?;
                    t.max_steps = e.max_steps;
                    Ok(t)
                };
                eprintln!("oracle: running the clips' episodes again from their identities");
                Ok(Model::Oracle(
                    libero_wm_eval::oracle::frames(crate::catalog::catalog(), d, clips, horizon, &data, &task, jobs)
                        .map_err(|e| CliError::new(Class::Usage, e))?,
                ))
            }
            remote if remote.starts_with("ws://") => {
                let mut m = RemoteWorldModel::new(Remote::parse(remote)?, 0)?;
                libero_interface::WorldModel::connect(&mut m)?;
                Ok(Model::Remote(Box::new(m)))
            }
            other => Err(CliError::usage(format!(
                "--world-model '{other}': expected copy-last-frame, oracle or ws://HOST:PORT"
            ))),
        }
    }

    /// The scores already in `out`, which must be of the same dataset and protocol.
    fn existing(out: &Path, dataset: &str, protocol: &Protocol) -> Result<Vec<Scores>> {
        let path = out.join("scores.json");
        let Ok(text) = std::fs::read_to_string(&path) else { return Ok(vec![]) };
        let all: Vec<Scores> = serde_json::from_str::<serde_json::Value>(&text)
            .ok()
            .and_then(|v| serde_json::from_value(v["world_models"].clone()).ok())
            .ok_or_else(|| {
                CliError::usage(format!("{} is not a wm-eval scores file; use another --out", path.display()))
            })?;
        if let Some(s) = all.iter().find(|s| s.dataset != dataset || &s.protocol != protocol) {
            return Err(CliError::usage(format!(
                "{} holds scores of {} with {:?}; use another --out for {dataset} with {protocol:?}",
                path.display(),
                s.dataset,
                s.protocol
            )));
        }
        Ok(all)
    }

    /// `--metric-model`s, each file read now so that a bad one fails before any clip is scored.
    fn metric_networks(specs: &[String]) -> Result<Networks> {
        let mut nets = Networks::default();
        for spec in specs {
            let (metric, file) = networks::parse(spec).map_err(CliError::usage)?;
            let net = Some(Network::load(&file).map_err(CliError::usage)?);
            match metric {
                Metric::Lpips => nets.lpips = net,
                Metric::Fid => nets.fid = net,
                Metric::Fvd => nets.fvd = net,
            }
        }
        Ok(nets)
    }

    /// `scores.json` and `report.md` of the world models scored so far, each written whole and
    /// renamed into place, so an interrupted run leaves the last complete pair.
    fn write(out: &Path, all: &[Scores]) -> Result<String> {
        let report = offline::report(all);
        for (file, text) in [
            ("scores.json", serde_json::to_string_pretty(&serde_json::json!({"world_models": all}))?),
            ("report.md", report.clone()),
        ] {
            libero_core::results::run_dir::replace_file(&out.join(file), text.as_bytes())?;
        }
        Ok(report)
    }

    /// What is not a dataset is bad input (2); a dataset's unreadable or corrupt file, parquet or
    /// video alike, is corrupt data (3).
    fn read_error(e: ReadError) -> CliError {
        match e {
            ReadError::NotADataset(..) => CliError::usage(e),
            ReadError::File(..) | ReadError::Video(_) => CliError::new(Class::Data, e),
        }
    }

    pub fn exec(args: Args) -> Result<()> {
        if args.horizon == 0 || args.clips == 0 {
            return Err(CliError::usage("--horizon and --clips must be at least 1"));
        }
        let mut nets = metric_networks(&args.metric_models)?;
        // One spelling of the dataset, so that scores added to `--out` later find it the same.
        let d = Recorded::open(&std::fs::canonicalize(&args.dataset).unwrap_or_else(|_| args.dataset.clone()))
            .map_err(read_error)?;
        let protocol = Protocol { horizon: args.horizon, clips_per_task: args.clips, seed: args.seed };
        let condition = match args.condition {
            Condition::Tracks => Conditioning::Tracks,
            Condition::Actions => Conditioning::Actions,
        };
        let clips = offline::clips(&d, &protocol);
        if clips.is_empty() {
            return Err(CliError::usage(format!(
                "{}: no episode has more than {} frames; lower --horizon",
                args.dataset.display(),
                args.horizon
            )));
        }
        let dataset = d.root.display().to_string();
        let _lock = DirLock::take(&args.out).map_err(CliError::usage)?;
        let mut all = existing(&args.out, &dataset, &protocol)?;
        let bar = indicatif::ProgressBar::new(clips.len() as u64).with_style(
            indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} clips | {msg}")
                .expect("valid template")
                .progress_chars("=> "),
        );
        for named in &args.world_models {
            // `NAME=SPEC`; a name has no `:`, `/` or `?`, so an address's query is not one.
            let (name, spec) = match named.split_once('=') {
                Some((n, s)) if !n.contains([':', '/', '?']) => (n, s),
                _ => (named.as_str(), named.as_str()),
            };
            let earlier = all.iter().find(|s| s.world_model == name).filter(|_| args.resume);
            if earlier.is_some_and(|s| s.stopped.is_none()) {
                eprintln!("{name}: already scored in {}, kept (--resume)", args.out.display());
                continue;
            }
            // A model stopped by a failure goes on after the clips it scored.
            let kept = earlier.filter(|_| !nets.need_every_clip()).map(|s| s.clips.clone()).unwrap_or_default();
            if !kept.is_empty() {
                eprintln!(
                    "{name}: {} of {} clips scored in {}, going on (--resume)",
                    kept.len(),
                    clips.len(),
                    args.out.display()
                );
            }
            let jobs = args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
            let mut m = model(spec, &d, &clips, args.horizon, jobs)?;
            bar.reset();
            bar.set_message(name.to_string());
            let scores =
                offline::evaluate(&d, &clips, &protocol, condition, name, &mut m, &mut nets, &kept, |done, _| {
                    bar.set_position(done as u64)
                })
                .map_err(|e| match e {
                    offline::OfflineError::Model(p) => CliError::from(p),
                    offline::OfflineError::Read(r) => read_error(r),
                    e => CliError::usage(e),
                })?;
            all.retain(|s| s.world_model != scores.world_model);
            all.push(scores);
            write(&args.out, &all)?;
        }
        bar.finish_and_clear();
        let report = write(&args.out, &all)?;
        print!("{report}");
        eprintln!(
            "scored {} clips; wrote {}",
            clips.len(),
            ["scores.json", "report.md"].map(|f| args.out.join(f).display().to_string()).join(", ")
        );
        let stopped: Vec<_> = all.iter().filter_map(|s| s.stopped.as_ref().map(|n| (s, n))).collect();
        if stopped.is_empty() {
            return Ok(());
        }
        let infrastructure = stopped.iter().any(|(_, n)| {
            libero_core::error::ErrorKind::from_name(&n.error_kind).is_some_and(|k| !k.is_policy_fault())
        });
        let lines: Vec<String> = stopped
            .iter()
            .map(|(s, n)| {
                format!(
                    "{}: {} of {} clips scored, stopped at {}",
                    s.world_model,
                    s.clips.len(),
                    clips.len(),
                    n.describe()
                )
            })
            .collect();
        Err(CliError::new(
            if infrastructure { Class::Infrastructure } else { Class::Failed },
            format!(
                "{}; the clips scored are kept in scores.json; fix the cause and continue with --resume",
                lines.join("; ")
            ),
        ))
    }
}
