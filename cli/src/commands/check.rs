use std::time::Instant;

use libero_core::audit::{self, Claim};
use libero_core::data::DataRoot;
use libero_core::run::Start;
use libero_core::run::premises::{self, Premises};
use libero_core::sim::{DUMMY_ACTION, Env};
use libero_core::task::Registry;
use libero_core::task::Task;

use crate::common::{Loaded, SampleArgs, find_task, load, selected_tasks};
use crate::error::{Class, CliError, Result};

#[derive(clap::Args)]
pub struct Args {
    /// A suite, filtered as for `tasks` (`pro`, `plus:camera`, ...).
    #[arg(long, default_value = "libero")]
    suite: String,
    #[command(flatten)]
    sample: SampleArgs,
    /// Only tasks whose id contains this text.
    #[arg(long)]
    filter: Option<String>,
    /// Only these task ids (comma-separated; any suite's).
    #[arg(long, value_delimiter = ',')]
    tasks: Vec<String>,
    #[arg(long)]
    embodiment: Option<String>,
    /// Tasks checked in parallel.
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// Instead of building and stepping: settle every stored init state (LIBERO's evaluation
    /// start: 10 dummy actions) and evaluate the BDDL's `:init` facts; fails naming each task,
    /// init and fact that does not hold.
    #[arg(long)]
    premises: bool,
    /// Instead of building and stepping: start each variant task and its base from init state 0
    /// and check that it changes what its family claims (the image, the arm's start, the
    /// objects, the prompt, the goal) and nothing it should not (the prompt above all); fails
    /// naming each no-op and leak. Tasks that vary nothing are skipped.
    #[arg(long, conflicts_with = "premises")]
    audit: bool,
    /// Only the first N init states of each task (with --premises).
    #[arg(long, value_name = "N", requires = "premises")]
    inits: Option<usize>,
    /// Also print one JSON object per task on stdout (the table's rows); progress goes to stderr.
    #[arg(long)]
    json: bool,
}

/// What one task's check found.
struct Checked {
    ok: bool,
    /// After `ok` or `FAIL` on the task's line.
    text: String,
    json: serde_json::Value,
}

pub fn exec(args: Args) -> Result<()> {
    if args.jobs == 0 {
        return Err(CliError::usage("--jobs must be at least 1"));
    }
    if args.inits == Some(0) {
        return Err(CliError::usage("--inits must be at least 1"));
    }
    let mut tasks: Vec<_> = if args.tasks.is_empty() {
        selected_tasks(&args.suite, &args.sample, args.embodiment.as_deref())?
            .into_iter()
            .filter(|t| args.filter.as_deref().is_none_or(|f| t.id.contains(f)))
            .collect()
    } else {
        args.tasks.iter().map(|id| find_task(id, None, args.embodiment.as_deref())).collect::<Result<_>>()?
    };
    if args.audit {
        let auditable = |t: &Task| Claim::of(t).is_some() && audit::base_id(t).is_some();
        if let Some(t) = tasks.iter().find(|t| !args.tasks.is_empty() && !auditable(t)) {
            return Err(CliError::usage(format!(
                "--tasks: '{}' varies nothing (a LIBERO task) or perturbs no LIBERO task: nothing to audit",
                t.id
            )));
        }
        let all = tasks.len();
        tasks.retain(auditable);
        if tasks.len() < all {
            eprintln!(
                "{} of {all} tasks vary nothing (LIBERO's own) or perturb no LIBERO task: not audited",
                all - tasks.len()
            );
        }
    }
    if tasks.is_empty() {
        return Err(CliError::usage(format!("no task of suite '{}' matches the filter", args.suite)));
    }
    DataRoot::locate()?;
    let total = tasks.len();
    let mut failures = Vec::new();
    let what = match (args.premises, args.audit) {
        (true, _) => "keep their premises",
        (_, true) => "change what they claim and nothing else",
        _ => "build and step",
    };
    let registry = crate::common::registry()?;
    libero_core::run::pool::run(
        args.jobs,
        tasks.into_iter().enumerate(),
        |_| (),
        |_, (i, task)| {
            let t0 = Instant::now();
            let outcome = if args.audit {
                check_audit(&registry, &task)
            } else {
                load(task.clone(), 64).and_then(|loaded| {
                    if args.premises { check_premises(&loaded, args.inits) } else { build_and_step(&loaded) }
                })
            };
            (i, task.id, t0.elapsed().as_secs_f64(), outcome)
        },
        |_| false,
        |(i, id, seconds, outcome)| -> Result<()> {
            let (ok, text, json) = match outcome {
                Ok(c) => (c.ok, c.text, c.json),
                Err(e) => (false, e.to_string(), serde_json::json!({"error": e.to_string()})),
            };
            let line =
                format!("[{:>3}/{total}] {} {id}: {text} ({seconds:.1} s)", i + 1, if ok { "ok  " } else { "FAIL" });
            if args.json {
                eprintln!("{line}");
                let mut row = serde_json::json!({"task": id, "ok": ok});
                row.as_object_mut().unwrap().extend(json.as_object().cloned().unwrap_or_default());
                println!("{row}");
            } else {
                println!("{line}");
            }
            if !ok {
                failures.push(id);
            }
            Ok(())
        },
    )?;
    if failures.is_empty() {
        eprintln!("all {total} tasks {what}");
        Ok(())
    } else {
        Err(CliError::new(
            Class::Failed,
            format!("{} of {total} tasks do not {what}: {}", failures.len(), failures.join(", ")),
        ))
    }
}

/// Builds the task, starts it from init state 0 with its variations and each entry of its
/// variant pool in turn, and takes one step.
fn build_and_step(loaded: &Loaded) -> Result<Checked> {
    let task = &loaded.task;
    let mut env = Env::new(loaded.scene.clone());
    for variant in 0..task.pool.len().max(1) {
        libero_core::run::start(&mut env, &loaded.states, task, &Start { variant, ..Start::default() })
            .map_err(|e| CliError::new(Class::Failed, format!("variant {variant}: {e}")))?;
    }
    env.step(&DUMMY_ACTION, |_| {})?;
    let f = loaded.scene.model.ffi();
    Ok(Checked {
        ok: true,
        text: format!("nq {}, {} bodies", f.nq, f.nbody),
        json: serde_json::json!({"nq": f.nq, "bodies": f.nbody}),
    })
}

fn check_premises(loaded: &Loaded, inits: Option<usize>) -> Result<Checked> {
    let task: &Task = &loaded.task;
    let n = inits.unwrap_or(usize::MAX).min(loaded.states.rows);
    let mut env = Env::new(loaded.scene.clone());
    let p: Premises = premises::check(&mut env, &loaded.states, task, &(0..n).collect::<Vec<_>>())
        .map_err(|e| CliError::new(Class::Failed, e))?;
    let mut text = format!("{} facts on {} init states", p.facts, n);
    if !p.moved.is_empty() {
        text += &format!(", {} left out (moved by the variation)", p.moved.len());
    }
    if !p.holds() {
        let broken: std::collections::BTreeSet<usize> = p.failed.iter().map(|f| f.init).collect();
        let list: Vec<String> = p.failed.iter().map(|f| format!("init {} {} ({})", f.init, f.fact, f.detail)).collect();
        text = format!("{} of {n} init states break a premise: {}", broken.len(), list.join(", "));
    }
    let failed: Vec<_> =
        p.failed.iter().map(|f| serde_json::json!({"init": f.init, "fact": f.fact, "detail": f.detail})).collect();
    Ok(Checked {
        ok: p.holds(),
        text,
        json: serde_json::json!({"inits": n, "facts": p.facts, "moved": p.moved, "failed": failed}),
    })
}

fn check_audit(registry: &Registry, task: &Task) -> Result<Checked> {
    let claim = Claim::of(task).expect("filtered");
    let base = audit::base_of(registry, task).map_err(|e| CliError::new(Class::Failed, e))?;
    let base_id = base.id.clone();
    let data = DataRoot::locate()?;
    let a = audit::audit(&data, task, &base, claim).map_err(|e| CliError::new(Class::Failed, e))?;
    let c = &a.changes;
    let text = if a.problems.is_empty() {
        format!(
            "changes {} against {base_id} (image {:.1} dB, joints {:.3} rad, objects {:.3} m)",
            claim.describe(),
            c.image_db,
            c.joints_rad,
            c.objects_m
        )
    } else {
        a.problems.join("; ")
    };
    Ok(Checked {
        ok: a.problems.is_empty(),
        text,
        json: serde_json::json!({
            "base": base_id, "claim": claim.describe(), "image_db": c.image_db, "joints_rad": c.joints_rad,
            "objects_m": c.objects_m, "objects_differ": c.objects_differ, "prompt": c.prompt,
            "libero_prompt": c.libero_prompt, "case_only": c.case_only, "goal_changed": c.goal.is_some(), "problems": a.problems,
        }),
    })
}
