//! Cluster runs: `eval --shard K/N` (and `--shard auto` from Slurm's and Kubernetes' variables),
//! `merge`, the protocol fingerprint in `run.json`, and a merged run equal to the same run on
//! one machine; and a real Slurm (Debian's slurm-wlm 22.05 and munge, started by the test)
//! running `examples/slurm/` as a user would.

mod common;

use std::path::{Path, PathBuf};

use common::{bin, stderr, tmp};
use serde_json::Value;

const TASKS: &str = "libero_goal/put_the_bowl_on_the_plate,libero_goal/open_the_middle_drawer_of_the_cabinet";

/// The small eval every test shards: 2 tasks × 2 seeds × 3 episodes of the scripted expert, its
/// step cap cut so that some episodes fail.
fn eval(out: &Path, extra: &[&str], env: &[(&str, &str)]) -> std::process::Output {
    let mut c = bin();
    c.args([
        "eval",
        "--suite",
        "libero_goal",
        "--tasks",
        TASKS,
        "--policy",
        "scripted",
        "--episodes",
        "3",
        "--seeds",
        "0,1",
        "--max-steps",
        "100",
        "--jobs",
        "2",
        "--out",
    ])
    .arg(out)
    .args(extra);
    for var in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_MIN",
        "SLURM_ARRAY_TASK_COUNT",
        "SLURM_ARRAY_TASK_STEP",
        "JOB_COMPLETION_INDEX",
    ] {
        c.env_remove(var);
    }
    c.envs(env.iter().copied());
    c.output().unwrap()
}

/// Each episode's identity and outcome, sorted: what must not depend on how a run was split.
fn outcomes(dir: &Path) -> Vec<(String, u64, u64, u64, bool, u64)> {
    let mut v: Vec<_> = std::fs::read_to_string(dir.join("episodes.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
        .map(|r| {
            (
                r["task"].as_str().unwrap().to_string(),
                r["seed"].as_u64().unwrap(),
                r["episode"].as_u64().unwrap(),
                r["init_index"].as_u64().unwrap(),
                r["success"].as_bool().unwrap(),
                r["steps"].as_u64().unwrap(),
            )
        })
        .collect();
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v
}

fn merge(out: &Path, dirs: &[PathBuf]) -> std::process::Output {
    bin().arg("merge").arg(out).args(dirs).output().unwrap()
}

fn single(root: &Path) -> PathBuf {
    let dir = root.join("single");
    let o = eval(&dir, &[], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    dir
}

#[test]
fn sharded_runs_merge_into_the_single_machine_run() {
    let root = tmp("cluster-shards");
    let whole = single(&root);
    let expected = outcomes(&whole);
    assert_eq!(expected.len(), 12);
    assert!(
        expected.iter().any(|o| o.4) && expected.iter().any(|o| !o.4),
        "some episodes succeed, some fail: {expected:?}"
    );
    let fingerprint: Value = serde_json::from_str(&std::fs::read_to_string(whole.join("run.json")).unwrap()).unwrap();
    let f = &fingerprint["fingerprint"];
    assert_eq!(f["simulator"]["mujoco"], "3.3.7");
    assert_eq!(f["simulator"]["library_sha256"].as_str().unwrap().len(), 64);
    assert_eq!(f["premises_sha256"].as_str().unwrap().len(), 64, "the run's premises are in its fingerprint");
    assert_eq!(f["protocol"]["replan"], 5);
    assert!(std::fs::read_to_string(whole.join("report.md")).unwrap().contains("## Protocol fingerprint"));

    // The three ways to name a shard: explicitly, from Slurm's array variables, from a
    // Kubernetes Indexed Job's completion index.
    // Per shard: its arguments and its environment.
    type Form = Box<dyn Fn(usize) -> (Vec<String>, Vec<(String, String)>)>;
    let forms: [(&str, Form); 3] = [
        ("explicit", Box::new(|k| (vec!["--shard".into(), format!("{k}/3")], vec![]))),
        (
            "slurm",
            Box::new(|k| {
                (
                    vec!["--shard".into(), "auto".into()],
                    vec![
                        ("SLURM_ARRAY_TASK_ID".into(), (k + 9).to_string()),
                        ("SLURM_ARRAY_TASK_MIN".into(), "10".into()),
                        ("SLURM_ARRAY_TASK_COUNT".into(), "3".into()),
                        ("SLURM_ARRAY_TASK_STEP".into(), "1".into()),
                    ],
                )
            }),
        ),
        (
            "k8s",
            Box::new(|k| {
                (
                    vec!["--shard".into(), "auto".into(), "--shards".into(), "3".into()],
                    vec![("JOB_COMPLETION_INDEX".into(), (k - 1).to_string())],
                )
            }),
        ),
    ];
    for (name, form) in &forms {
        let mut dirs = Vec::new();
        let mut sizes = Vec::new();
        for k in 1..=3 {
            let (args, env) = form(k);
            let dir = root.join(format!("{name}-{k}"));
            let args: Vec<&str> = args.iter().map(String::as_str).collect();
            let env: Vec<(&str, &str)> = env.iter().map(|(a, b)| (a.as_str(), b.as_str())).collect();
            let o = eval(&dir, &args, &env);
            assert!(o.status.success(), "{name} shard {k}: {}", stderr(&o));
            if *name != "explicit" {
                assert!(
                    stderr(&o).contains(&format!("shard {k}/3 from")),
                    "{name} says where its shard came from: {}",
                    stderr(&o)
                );
            }
            sizes.push(outcomes(&dir).len());
            dirs.push(dir);
        }
        assert_eq!(sizes.iter().sum::<usize>(), 12, "{name}: disjoint shards covering the grid: {sizes:?}");
        assert!(sizes.iter().all(|&n| n >= 3), "{name}: balanced: {sizes:?}");
        let merged = root.join(format!("{name}-merged"));
        let o = merge(&merged, &dirs);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        assert_eq!(outcomes(&merged), expected, "{name}: merged = single machine");
        let summary: Value =
            serde_json::from_str(&std::fs::read_to_string(merged.join("summary.json")).unwrap()).unwrap();
        assert_eq!(summary["complete"], true);
    }
    // Without `auto` no variable is read: an unrelated array job does not shard itself.
    let o = eval(
        &root.join("unrelated"),
        &[],
        &[("SLURM_ARRAY_TASK_ID", "2"), ("SLURM_ARRAY_TASK_MIN", "0"), ("SLURM_ARRAY_TASK_COUNT", "4")],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(outcomes(&root.join("unrelated")).len(), 12);
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn merge_refuses_another_protocol_and_lists_a_lost_shard_which_resume_runs() {
    let root = tmp("cluster-refuse");
    let shard = |k: usize, extra: &[&str]| {
        let dir = root.join(format!("shard-{k}{}", extra.join("")));
        let mut args = vec!["--shard".to_string(), format!("{k}/3")];
        args.extend(extra.iter().map(|s| s.to_string()));
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = eval(&dir, &args, &[]);
        assert!(o.status.success(), "{}", stderr(&o));
        dir
    };
    let (a, b, c) = (shard(1, &[]), shard(2, &[]), shard(3, &[]));
    // A shard run with another replan interval is another protocol.
    let other = shard(2, &["--replan", "4"]);
    let o = merge(&root.join("m1"), &[a.clone(), other, c.clone()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("not a shard of the same run") && stderr(&o).contains("replan 5 there, 4 now"),
        "{}",
        stderr(&o)
    );
    // A shard recorded with another libmujoco (its fingerprint edited as another machine would
    // have written it) is refused, naming the field.
    let drifted = root.join("drifted");
    std::fs::create_dir_all(&drifted).unwrap();
    let mut run: Value = serde_json::from_str(&std::fs::read_to_string(b.join("run.json")).unwrap()).unwrap();
    run["fingerprint"]["simulator"]["library_sha256"] = Value::from("0".repeat(64));
    std::fs::write(drifted.join("run.json"), run.to_string()).unwrap();
    std::fs::copy(b.join("episodes.jsonl"), drifted.join("episodes.jsonl")).unwrap();
    let o = merge(&root.join("m2"), &[a.clone(), drifted.clone(), c.clone()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("simulator.library_sha256"), "{}", stderr(&o));
    // So is one whose init states settled into other premises (as under MuJoCo 3.4).
    let broken = root.join("broken-premises");
    std::fs::create_dir_all(&broken).unwrap();
    let mut run: Value = serde_json::from_str(&std::fs::read_to_string(b.join("run.json")).unwrap()).unwrap();
    run["fingerprint"]["premises_sha256"] = Value::from("1".repeat(64));
    std::fs::write(broken.join("run.json"), run.to_string()).unwrap();
    std::fs::copy(b.join("episodes.jsonl"), broken.join("episodes.jsonl")).unwrap();
    let o = merge(&root.join("m3"), &[a.clone(), broken, c.clone()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("premises_sha256"), "{}", stderr(&o));
    // compare puts such runs side by side, with a warning naming the field.
    let o = bin().arg("compare").arg(&b).arg(&drifted).output().unwrap();
    assert!(
        o.status.success() && stderr(&o).contains("warning: ") && stderr(&o).contains("simulator.library_sha256"),
        "{}",
        stderr(&o)
    );
    // Another build of the project only warns.
    let rebuilt = root.join("rebuilt");
    std::fs::create_dir_all(&rebuilt).unwrap();
    let mut run: Value = serde_json::from_str(&std::fs::read_to_string(b.join("run.json")).unwrap()).unwrap();
    run["fingerprint"]["project"]["git"] = Value::from("another-revision");
    std::fs::write(rebuilt.join("run.json"), run.to_string()).unwrap();
    std::fs::copy(b.join("episodes.jsonl"), rebuilt.join("episodes.jsonl")).unwrap();
    let o = merge(&root.join("m3"), &[a.clone(), rebuilt, c.clone()]);
    assert!(
        o.status.success() && stderr(&o).contains("warning: ") && stderr(&o).contains("project.git"),
        "{}",
        stderr(&o)
    );
    // Resuming it here is refused too.
    let o = eval(&drifted, &["--shard", "2/3", "--resume"], &[]);
    assert!(!o.status.success() && stderr(&o).contains("simulator.library_sha256"), "{}", stderr(&o));
    // Shard 2 lost: merge lists its episodes and exits non-zero; eval --resume on the merged
    // directory runs exactly those.
    let merged = root.join("merged");
    let o = merge(&merged, &[a, c]);
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    let lost = outcomes(&b);
    let listed = stderr(&o).lines().filter(|l| l.starts_with("missing: ") && l.ends_with("no record")).count();
    assert_eq!(listed, lost.len(), "{}", stderr(&o));
    let before = outcomes(&merged).len();
    let o = eval(&merged, &["--resume"], &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let after = outcomes(&merged);
    assert_eq!(after.len() - before, lost.len(), "resume ran exactly the missing episodes");
    assert_eq!(after, outcomes(&single(&root)));
    std::fs::remove_dir_all(&root).unwrap();
}

/// A single-node Slurm cluster on this machine, for one test: `munged` as the munge user and
/// `slurmctld -D` and `slurmd -D` as root on localhost, with their own key, socket, ports,
/// configuration and state under `dir` (nothing of the machine's own Slurm or munge is used).
/// Dropping it cancels its jobs and stops the daemons.
struct Slurm {
    dir: PathBuf,
    conf: PathBuf,
    daemons: Vec<std::process::Child>,
}

/// Debian 12's packages the Slurm test needs; `.ci/run` installs them.
const SLURM_PACKAGES: &str = "slurmctld slurmd slurm-client munge";

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

fn run_ok(c: &mut std::process::Command) -> String {
    let o = c.output().unwrap_or_else(|e| panic!("{c:?}: {e}"));
    assert!(o.status.success(), "{c:?}: {}", stderr(&o));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

impl Slurm {
    fn start(dir: &Path) -> Slurm {
        for tool in ["munged", "slurmctld", "slurmd", "sbatch"] {
            let found = std::process::Command::new("sh")
                .arg("-c")
                .arg(format!("command -v {tool}"))
                .output()
                .unwrap()
                .status
                .success();
            assert!(
                found,
                "the Slurm test needs {tool}: apt-get install {SLURM_PACKAGES} (Debian 12), or set LIBERO_INTEGRAL_SKIP_SLURM=1 to skip it"
            );
        }
        let root = run_ok(std::process::Command::new("id").arg("-u")).trim() == "0";
        assert!(
            root,
            "the Slurm test starts slurmd, which runs jobs and must be root; run it as root or set LIBERO_INTEGRAL_SKIP_SLURM=1"
        );
        let munge = dir.join("munge");
        for d in [&munge, &dir.join("state"), &dir.join("spool")] {
            std::fs::create_dir_all(d).unwrap();
        }
        let mut key = vec![0u8; 1024];
        std::io::Read::read_exact(&mut std::fs::File::open("/dev/urandom").unwrap(), &mut key).unwrap();
        std::fs::write(munge.join("munge.key"), key).unwrap();
        run_ok(std::process::Command::new("chown").args(["-R", "munge:munge"]).arg(&munge));
        run_ok(std::process::Command::new("chmod").arg("400").arg(munge.join("munge.key")));
        let mut daemons = Vec::new();
        let log = |name: &str| std::fs::File::create(dir.join(name)).unwrap();
        daemons.push(
            std::process::Command::new("runuser")
                .args(["-u", "munge", "--", "munged", "-F"])
                .arg(format!("--socket={}", munge.join("munge.sock").display()))
                .arg(format!("--key-file={}", munge.join("munge.key").display()))
                .arg(format!("--pid-file={}", munge.join("munged.pid").display()))
                .arg(format!("--log-file={}", munge.join("munged.log").display()))
                .arg(format!("--seed-file={}", munge.join("munged.seed").display()))
                .stdout(log("munged.out"))
                .stderr(log("munged.err"))
                .spawn()
                .unwrap(),
        );
        let host = run_ok(std::process::Command::new("hostname").arg("-s")).trim().to_string();
        // The node as slurmd sees it, with less memory than it has so it is never drained for it.
        let node = run_ok(std::process::Command::new("slurmd").arg("-C")).lines().next().unwrap().to_string();
        let node = node
            .split_whitespace()
            .map(|w| if w.starts_with("RealMemory=") { "RealMemory=1000" } else { w })
            .collect::<Vec<_>>()
            .join(" ");
        let conf = dir.join("slurm.conf");
        let p = |name: &str| dir.join(name).display().to_string();
        std::fs::write(
            &conf,
            format!(
                "ClusterName=liberotest\nSlurmctldHost={host}(127.0.0.1)\nSlurmUser=root\nSlurmdUser=root\nSlurmctldPort={}\nSlurmdPort={}\n\
                 AuthType=auth/munge\nAuthInfo=socket={}\nCredType=cred/munge\nStateSaveLocation={}\nSlurmdSpoolDir={}\n\
                 SlurmctldPidFile={}\nSlurmdPidFile={}\nSlurmctldLogFile={}\nSlurmdLogFile={}\n\
                 ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\nSwitchType=switch/none\nMpiDefault=none\nReturnToService=2\n\
                 SchedulerType=sched/backfill\nSelectType=select/cons_tres\nSelectTypeParameters=CR_Core\n\
                 JobAcctGatherType=jobacct_gather/none\nAccountingStorageType=accounting_storage/none\n\
                 {node} NodeAddr=127.0.0.1 State=UNKNOWN\nPartitionName=test Nodes={host} Default=YES MaxTime=INFINITE State=UP\n",
                free_port(),
                free_port(),
                munge.join("munge.sock").display(),
                p("state"),
                p("spool"),
                p("slurmctld.pid"),
                p("slurmd.pid"),
                p("slurmctld.log"),
                p("slurmd.log"),
            ),
        )
        .unwrap();
        let mut slurm = Slurm { dir: dir.to_path_buf(), conf, daemons };
        slurm.wait_for(|| dir.join("munge/munge.sock").exists(), "munged's socket");
        for (daemon, out) in [("slurmctld", "slurmctld.out"), ("slurmd", "slurmd.out")] {
            let child = std::process::Command::new(daemon)
                .arg("-D")
                .arg("-f")
                .arg(&slurm.conf)
                .stdout(log(out))
                .stderr(log(out))
                .spawn()
                .unwrap();
            slurm.daemons.push(child);
        }
        slurm.wait_for(
            || {
                slurm
                    .command("sinfo")
                    .args(["-h", "-o", "%T"])
                    .output()
                    .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "idle")
            },
            "the node to be idle",
        );
        slurm
    }

    /// A Slurm client command for this cluster.
    fn command(&self, program: &str) -> std::process::Command {
        let mut c = std::process::Command::new(program);
        c.env("SLURM_CONF", &self.conf);
        c
    }

    fn wait_for(&self, ready: impl Fn() -> bool, what: &str) {
        for _ in 0..600 {
            if ready() {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
        let logs: Vec<String> = ["munged.err", "slurmctld.out", "slurmd.out", "slurmctld.log", "slurmd.log"]
            .iter()
            .map(|f| format!("{f}: {}", std::fs::read_to_string(self.dir.join(f)).unwrap_or_default()))
            .collect();
        panic!("timed out waiting for {what}\n{}", logs.join("\n"));
    }
}

impl Drop for Slurm {
    fn drop(&mut self) {
        let _ = self.command("scancel").args(["--user", "root"]).output();
        for d in self.daemons.iter_mut().rev() {
            let _ = d.kill();
            let _ = d.wait();
        }
    }
}

#[test]
fn a_slurm_array_of_4_shards_and_its_afterany_merge_equal_the_single_machine_run() {
    if std::env::var_os("LIBERO_INTEGRAL_SKIP_SLURM").is_some() {
        eprintln!("skipped: LIBERO_INTEGRAL_SKIP_SLURM is set");
        return;
    }
    let root = tmp("cluster-slurm");
    let slurm = Slurm::start(&root.join("slurm"));
    let expected = outcomes(&single(&root));
    // examples/slurm/submit.sh as a user runs it: the array, then the merge with afterany.
    let work = root.join("work");
    std::fs::create_dir_all(&work).unwrap();
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/slurm");
    let o = slurm
        .command("bash")
        .arg(examples.join("submit.sh"))
        .current_dir(&work)
        .env("LIBERO", env!("CARGO_BIN_EXE_libero-integral"))
        .env("RUN", work.join("run"))
        .env("POLICY", "scripted")
        .env("EVAL_ARGS", format!("--suite libero_goal --tasks {TASKS} --episodes 3 --seeds 0,1 --max-steps 100"))
        .env("SHARDS", "4")
        .env("WAIT", "1")
        .output()
        .unwrap();
    let logs: String = std::fs::read_dir(&work)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "out"))
        .map(|p| format!("{}:\n{}", p.display(), std::fs::read_to_string(&p).unwrap()))
        .collect();
    assert!(o.status.success(), "{}\n{}\n{logs}", String::from_utf8_lossy(&o.stdout), stderr(&o));
    for k in 1..=4 {
        assert!(logs.contains(&format!("shard {k}/4 from a Slurm array task")), "{logs}");
    }
    assert_eq!(outcomes(&work.join("run/merged")), expected, "Slurm's merged run = single machine");
    drop(slurm);
    std::fs::remove_dir_all(&root).unwrap();
}

/// No Kubernetes cluster runs here: the example is checked to be an Indexed Job whose pods shard
/// themselves consistently (`--shard auto --shards N` with N its completions); the
/// `JOB_COMPLETION_INDEX` path itself runs in `sharded_runs_merge_into_the_single_machine_run`.
#[test]
fn the_kubernetes_example_is_an_indexed_job_that_shards_by_its_completion_index() {
    use yaml_rust2::{Yaml, YamlLoader};
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/k8s");
    let load = |name: &str| {
        YamlLoader::load_from_str(&std::fs::read_to_string(dir.join(name)).unwrap())
            .unwrap_or_else(|e| panic!("{name}: {e}"))
    };
    let docs = load("eval-indexed-job.yaml");
    assert_eq!(docs.len(), 1);
    let job = &docs[0];
    assert_eq!((job["apiVersion"].as_str(), job["kind"].as_str()), (Some("batch/v1"), Some("Job")));
    let spec = &job["spec"];
    assert_eq!(spec["completionMode"].as_str(), Some("Indexed"));
    let completions = spec["completions"].as_i64().unwrap();
    assert_eq!(spec["parallelism"].as_i64(), Some(completions));
    // backoffLimitPerIndex requires restartPolicy Never.
    assert_eq!(spec["template"]["spec"]["restartPolicy"].as_str(), Some("Never"));
    let container = &spec["template"]["spec"]["containers"][0];
    let args: Vec<&str> = container["args"].as_vec().unwrap().iter().map(|a| a.as_str().unwrap()).collect();
    let after = |flag: &str| args.iter().position(|a| *a == flag).map(|i| args[i + 1]);
    assert_eq!(args[0], "eval");
    assert_eq!(after("--shard"), Some("auto"));
    assert_eq!(after("--shards"), Some(completions.to_string().as_str()), "--shards equals completions");
    assert!(args.contains(&"--resume") && after("--out").unwrap().contains("$(JOB_COMPLETION_INDEX)"), "{args:?}");
    let merge = load("merge-job.yaml");
    assert_eq!(merge[0]["kind"].as_str(), Some("Job"));
    let command = match &merge[0]["spec"]["template"]["spec"]["containers"][0]["args"][0] {
        Yaml::String(s) => s.clone(),
        other => panic!("merge args: {other:?}"),
    };
    assert!(command.starts_with("libero-integral merge ") && command.ends_with("/shard-*"), "{command}");
}
