//! `collect`: a suite's episodes, run by a policy, written as a LeRobot dataset with images and
//! ground-truth tracks.

use std::path::PathBuf;

use crate::common::{SampleArgs, policy_help};

#[derive(Clone, Copy, clap::ValueEnum)]
enum Format {
    /// LeRobot v3.0: many episodes per parquet and MP4 file (LeRobot ≥ 0.4).
    LerobotV3,
    /// LeRobot v2.1: one parquet and one MP4 per episode (GR00T and older tools).
    #[value(name = "lerobot-v2.1")]
    LerobotV21,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum KeyNames {
    /// openpi's physical-intelligence/libero: image, wrist_image, state, actions.
    Openpi,
    /// LeRobot's LIBERO copies: observation.images.image, observation.state, action, ...
    Lerobot,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum PromptArg {
    /// The BDDL's language instruction.
    Bddl,
    /// LIBERO's task.language from the file name.
    Libero,
}

impl From<PromptArg> for libero_interface::Prompt {
    fn from(p: PromptArg) -> Self {
        match p {
            PromptArg::Bddl => libero_interface::Prompt::Bddl,
            PromptArg::Libero => libero_interface::Prompt::Libero,
        }
    }
}

#[derive(clap::Args)]
pub struct Args {
    /// A suite, filtered as for `tasks`.
    #[arg(long, default_value = "integral")]
    suite: String,
    #[command(flatten)]
    sample: SampleArgs,
    /// Only these task ids (comma-separated).
    #[arg(long, value_delimiter = ',')]
    tasks: Vec<String>,
    #[arg(long, default_value = "scripted", long_help = policy_help())]
    policy: String,
    /// Episodes per task per seed.
    #[arg(long, default_value_t = 10)]
    episodes: usize,
    #[arg(long, value_delimiter = ',', default_value = "0")]
    seeds: Vec<u64>,
    /// Parallel workers (default: all cores); the dataset is the same for any number.
    #[arg(long)]
    jobs: Option<usize>,
    #[arg(long)]
    out: PathBuf,
    #[arg(long, value_enum, default_value = "lerobot-v3")]
    format: Format,
    #[arg(long, value_enum, default_value = "openpi")]
    keys: KeyNames,
    /// Image width and height (even).
    #[arg(long, default_value_t = 256)]
    size: usize,
    /// The frame rate written in meta/info.json. Frames are always the 20 Hz control steps:
    /// this relabels them, it never subsamples (that would break the pairing of actions and frames).
    #[arg(long, default_value_t = 20)]
    fps: u32,
    /// Keep only successful episodes.
    #[arg(long)]
    success_only: bool,
    /// Leave out no-op steps (no motion, gripper unchanged), as OpenVLA's regenerated LIBERO data does.
    #[arg(long)]
    drop_noops: bool,
    /// The size at which data files rotate, in MB (video files rotate at twice it; LeRobot's
    /// 100 and 200 MB by default). v3.0 only: v2.1 writes a file per episode.
    #[arg(long, default_value_t = 100.0)]
    max_file_mb: f64,
    /// Which task text the episodes carry: the BDDL's (what `eval` sends by default) or
    /// LIBERO's task.language (what `eval` sends with `openpi:...?prompt=libero`, as openpi's
    /// LIBERO client does). Choose what the policy will be evaluated with.
    #[arg(long, value_enum, default_value = "bddl")]
    prompt: PromptArg,
    /// Continue an interrupted collection in --out.
    #[arg(long)]
    resume: bool,
    /// Cap every task's steps at N (smoke tests).
    #[arg(long)]
    max_steps: Option<u32>,
}

#[cfg(not(feature = "datasets"))]
pub fn exec(_args: Args) -> crate::error::Result<()> {
    Err(crate::error::CliError::not_built("collect", "datasets"))
}

#[cfg(feature = "datasets")]
pub use built::exec;

#[cfg(feature = "datasets")]
mod built {
    use std::time::Instant;

    use libero_core::data::DataRoot;
    use libero_core::results::fingerprint::Fingerprint;
    use libero_core::run::preset::{Overrides, preset};
    use libero_core::scene::EmbodimentSpec;
    use libero_dataset::collect::{Collection, RecordSettings, collect};
    use libero_dataset::writer::{Card, DatasetWriter, Keys, Layout};

    use super::{Args, Format, KeyNames};
    use crate::common::{cap_steps, check_size, only_tasks, selected_tasks};
    use crate::error::{Class, CliError, Result};

    pub fn exec(args: Args) -> Result<()> {
        check_size(args.size)?;
        if args.size % 2 == 1 {
            return Err(CliError::usage(format!("--size {}: H.264 video (yuv420p) needs an even size", args.size)));
        }
        if args.episodes == 0
            || args.seeds.is_empty()
            || args.fps == 0
            || !(args.max_file_mb > 0.0)
            || args.jobs == Some(0)
        {
            return Err(CliError::usage(
                "--episodes, --fps, --max-file-mb and --jobs must be at least 1, and --seeds must name a seed",
            ));
        }
        let catalog = crate::catalog::catalog();
        let probe = catalog.policy(&args.policy, 0)?;
        let mut tasks = selected_tasks(&args.suite, &args.sample, None)?;
        only_tasks(&mut tasks, &args.tasks, &args.suite)?;
        cap_steps(&mut tasks, args.max_steps)?;
        let mut joints = 0;
        let mut robots: Vec<String> = Vec::new();
        for t in &tasks {
            joints = joints.max(EmbodimentSpec::builtin(&t.embodiment)?.arm.joints.len());
            if !robots.contains(&t.embodiment) {
                robots.push(t.embodiment.clone());
            }
        }
        let data = DataRoot::locate()?;
        let overrides =
            Overrides { episodes: Some(args.episodes), seeds: Some(args.seeds.clone()), ..Overrides::default() };
        let spec = preset("openpi").expect("the openpi preset").spec(&args.policy, &args.suite, &tasks, overrides);
        let fingerprint = Fingerprint::of(&data, &spec, &probe.needs(), probe.preprocessing());
        drop(probe);
        let layout = Layout {
            format: match args.format {
                Format::LerobotV3 => libero_dataset::writer::Format::V30,
                Format::LerobotV21 => libero_dataset::writer::Format::V21,
            },
            keys: match args.keys {
                KeyNames::Openpi => Keys::Openpi,
                KeyNames::Lerobot => Keys::Lerobot,
            },
            size: args.size,
            fps: args.fps,
            joints,
            robot_type: robots.join("+"),
            data_mb: args.max_file_mb,
            video_mb: 2.0 * args.max_file_mb,
        };
        let identity = serde_json::to_value(Collection {
            run: spec.clone(),
            success_only: args.success_only,
            drop_noops: args.drop_noops,
            prompt: args.prompt.into(),
        })
        .expect("a collection serializes");
        let card = Card {
            suite: args.suite.clone(),
            policy: args.policy.clone(),
            seeds: args.seeds.clone(),
            episodes_per_task: args.episodes,
            success_only: args.success_only,
            drop_noops: args.drop_noops,
            prompt: args.prompt.into(),
            fingerprint: fingerprint.markdown(),
            // Without --resume: a resumed collection is the same dataset, card included.
            command: std::env::args().skip(1).filter(|a| a != "--resume").collect::<Vec<_>>().join(" "),
        };
        let mut writer =
            DatasetWriter::open(&args.out, layout, identity, card, args.resume).map_err(CliError::usage)?;
        if args.fps != 20 {
            eprintln!("note: --fps {} only relabels meta/info.json; frames stay the 20 Hz control steps", args.fps);
        }
        let jobs = args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
        let settings =
            RecordSettings { size: args.size, joints, drop_noops: args.drop_noops, prompt: args.prompt.into() };
        let t0 = Instant::now();
        let bar = indicatif::ProgressBar::new(0).with_style(
            indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} episodes | {msg}")
                .expect("valid template")
                .progress_chars("=> "),
        );
        let make = |w| catalog.policy(&args.policy, w);
        let result =
            collect(&data, &tasks, &spec, settings, args.success_only, jobs, &mut writer, &make, |done, total, id| {
                bar.set_length(total as u64);
                bar.set_position(done as u64);
                bar.set_message(format!(
                    "{} s{} e{}: {}",
                    id.task.rsplit('/').next().unwrap_or(&id.task),
                    id.seed,
                    id.episode,
                    if id.success { "success" } else { "failure" }
                ));
            });
        bar.finish_and_clear();
        let c = result.map_err(|e| {
            CliError::new(
                Class::Infrastructure,
                format!("{e}; the episodes before it are in {}, continue with --resume", args.out.display()),
            )
        })?;
        let secs = t0.elapsed().as_secs_f64();
        eprintln!(
            "collected {} episodes ({} frames) into {}{}{}; {:.1} episodes/min, {:.0} frames/s encoded",
            c.kept,
            c.frames,
            args.out.display(),
            if c.left_out > 0 { format!(", {} unsuccessful left out", c.left_out) } else { String::new() },
            if c.already > 0 { format!(", {} already there", c.already) } else { String::new() },
            (c.kept + c.left_out) as f64 / (secs / 60.0).max(1e-9),
            2.0 * c.frames as f64 / secs.max(1e-9)
        );
        Ok(())
    }
}
