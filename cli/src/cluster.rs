//! `eval --shard auto`: the shard of a cluster job, read from the scheduler's variables (the
//! core takes a [`Shard`]; which scheduler set it is the command line's business).

use libero_core::results::records::Shard;

/// Where `--shard auto` found its shard.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ShardSource {
    Slurm,
    Kubernetes,
}

/// `--shard auto`: from a Slurm array task (`SLURM_ARRAY_TASK_ID − SLURM_ARRAY_TASK_MIN + 1`
/// of `SLURM_ARRAY_TASK_COUNT`, array steps other than 1 refused) or a Kubernetes Indexed
/// Job (`JOB_COMPLETION_INDEX + 1` of `shards`). `var` reads the environment.
pub fn auto_shard(shards: Option<usize>, var: impl Fn(&str) -> Option<String>) -> Result<(Shard, ShardSource), String> {
    let number = |name: &str| -> Result<usize, String> {
        let v = var(name).ok_or_else(|| format!("--shard auto: {name} is not set"))?;
        v.trim().parse().map_err(|_| format!("--shard auto: {name}={v} is not a number"))
    };
    if var("SLURM_ARRAY_TASK_ID").is_some() {
        if let Some(step) = var("SLURM_ARRAY_TASK_STEP").filter(|s| s.trim() != "1") {
            return Err(format!(
                "--shard auto: the Slurm array has step {step}; shards need consecutive task ids (--array=1-N, no :STEP)"
            ));
        }
        let (id, min, count) =
            (number("SLURM_ARRAY_TASK_ID")?, number("SLURM_ARRAY_TASK_MIN")?, number("SLURM_ARRAY_TASK_COUNT")?);
        if id < min || id - min >= count {
            return Err(format!(
                "--shard auto: SLURM_ARRAY_TASK_ID {id} is outside the array ({count} tasks from {min})"
            ));
        }
        if let Some(n) = shards.filter(|&n| n != count) {
            return Err(format!("--shards {n} but the Slurm array has {count} tasks"));
        }
        return Ok((Shard { index: id - min + 1, count }, ShardSource::Slurm));
    }
    if var("JOB_COMPLETION_INDEX").is_some() {
        let index = number("JOB_COMPLETION_INDEX")?;
        let count =
            shards.ok_or("--shard auto in a Kubernetes Indexed Job needs --shards N (the job's completions)")?;
        if index >= count {
            return Err(format!("--shard auto: JOB_COMPLETION_INDEX {index} is not below --shards {count}"));
        }
        return Ok((Shard { index: index + 1, count }, ShardSource::Kubernetes));
    }
    Err("--shard auto: neither a Slurm array task (SLURM_ARRAY_TASK_ID) nor a Kubernetes Indexed Job (JOB_COMPLETION_INDEX); give --shard K/N".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_reads_slurm_and_kubernetes_and_refuses_what_would_mis_shard() {
        let env = |pairs: &'static [(&'static str, &'static str)]| {
            move |k: &str| pairs.iter().find(|(n, _)| *n == k).map(|(_, v)| v.to_string())
        };
        const SLURM: &[(&str, &str)] = &[
            ("SLURM_ARRAY_TASK_ID", "7"),
            ("SLURM_ARRAY_TASK_MIN", "5"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_ARRAY_TASK_STEP", "1"),
        ];
        assert_eq!(auto_shard(None, env(SLURM)), Ok((Shard { index: 3, count: 4 }, ShardSource::Slurm)));
        assert!(auto_shard(Some(8), env(SLURM)).unwrap_err().contains("--shards 8 but the Slurm array has 4"));
        const STEPPED: &[(&str, &str)] = &[
            ("SLURM_ARRAY_TASK_ID", "2"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
        ];
        assert!(auto_shard(None, env(STEPPED)).unwrap_err().contains("step 2"));
        const K8S: &[(&str, &str)] = &[("JOB_COMPLETION_INDEX", "0")];
        assert_eq!(auto_shard(Some(3), env(K8S)), Ok((Shard { index: 1, count: 3 }, ShardSource::Kubernetes)));
        assert!(auto_shard(None, env(K8S)).unwrap_err().contains("needs --shards N"));
        assert!(
            auto_shard(Some(3), env(&[("JOB_COMPLETION_INDEX", "3")])).unwrap_err().contains("not below --shards 3")
        );
        assert!(auto_shard(None, env(&[])).unwrap_err().contains("give --shard K/N"));
    }
}
