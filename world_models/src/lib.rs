//! World models and critics for world-model-guided selection, and the selection loop that
//! composes them with a proposer: the oracle world model (the episode's own simulator),
//! copy-last-frame (the floor), the privileged critic (progress toward the BDDL goal), and
//! remote ones over openpi's framing; and how a world model's predicted frames are scored
//! (`metrics`, `scoring`), online in a selection run and offline on a dataset (the
//! `libero-wm-eval` crate).
//!
//! Their table entries ([`world_models`], [`critics`], and [`select`] for the policies) go into
//! the command line's catalog, so `select:` names its stages as `--policy` names a policy.

pub mod copy_last;
pub mod metrics;
pub mod oracle;
pub mod privileged;
pub mod remote;
pub mod scoring;
pub mod selection;

use libero_interface::{Catalog, Conditioning, Critic, Entry, Policy, PolicyError, SampleRequest, WorldModel};
use libero_policies::openpi::Remote;

pub use selection::Selection;

/// The defaults of `select:`: the paper's K = 20, openpi's replanning interval as the horizon.
pub const DEFAULT_K: usize = 20;
pub const DEFAULT_HORIZON: usize = 5;

const SELECT_SYNTAX: &str = "select:proposer=POLICY,world_model=oracle|copy-last-frame|ws://HOST:PORT,critic=privileged|ws://HOST:PORT[,k=20][,horizon=5][,noise=1][,condition=tracks|actions][,score=executed|all]";

/// World-model-guided selection, a policy whose stages are built from the catalog by name.
pub fn select() -> Entry<dyn Policy> {
    Entry {
        name: "select",
        syntax: SELECT_SYNTAX,
        help: "world-model-guided selection: K candidates from the proposer, imagined by the world model, scored by the critic",
        build: |catalog, spec, arg, worker| match arg {
            Some(args) => Ok(Box::new(selection(catalog, args, worker)?)),
            None => Err(PolicyError::Spec(format!("policy '{spec}': expected {SELECT_SYNTAX}"))),
        },
    }
}

/// The built-in world models.
pub fn world_models() -> Vec<Entry<dyn WorldModel>> {
    vec![
        Entry {
            name: "oracle",
            syntax: "oracle",
            help: "the episode's own simulator, rewound after each candidate: the ceiling",
            build: |_, spec, arg, _| no_arg::<dyn WorldModel>(spec, arg, || Box::new(oracle::Oracle)),
        },
        Entry {
            name: "copy-last-frame",
            syntax: "copy-last-frame",
            help: "every future frame is the current one: the floor",
            build: |_, spec, arg, _| no_arg::<dyn WorldModel>(spec, arg, || Box::new(copy_last::CopyLastFrame)),
        },
        Entry {
            name: "ws",
            syntax: "ws://HOST:PORT",
            help: "a remote world model over openpi's framing (PROTOCOLS.md)",
            build: |_, spec, _, worker| Ok(Box::new(remote::RemoteWorldModel::new(Remote::parse(spec)?, worker)?)),
        },
    ]
}

/// The built-in critics.
pub fn critics() -> Vec<Entry<dyn Critic>> {
    vec![
        Entry {
            name: "privileged",
            syntax: "privileged",
            help: "progress toward the BDDL goal in the predicted world state",
            build: |_, spec, arg, _| no_arg::<dyn Critic>(spec, arg, || Box::new(privileged::Privileged)),
        },
        Entry {
            name: "ws",
            syntax: "ws://HOST:PORT",
            help: "a remote critic over openpi's framing (PROTOCOLS.md)",
            build: |_, spec, _, worker| Ok(Box::new(remote::RemoteCritic::new(Remote::parse(spec)?, worker)?)),
        },
    ]
}

fn no_arg<T: ?Sized>(spec: &str, arg: Option<&str>, build: impl FnOnce() -> Box<T>) -> Result<Box<T>, PolicyError> {
    match arg {
        None => Ok(build()),
        Some(_) => Err(PolicyError::Spec(format!("'{spec}' takes no arguments"))),
    }
}

fn selection(catalog: &Catalog, args: &str, worker: usize) -> Result<Selection, PolicyError> {
    let bad = |why: String| PolicyError::Spec(format!("policy 'select:{args}': {why} (expected {SELECT_SYNTAX})"));
    let (mut proposer, mut world_model, mut critic) = (None, None, None);
    let mut request = SampleRequest { k: DEFAULT_K, noise_scale: 1.0, horizon: DEFAULT_HORIZON };
    let mut conditioning = Conditioning::Tracks;
    let mut score = None;
    let mut seen = std::collections::HashSet::new();
    for field in args.split(',') {
        let (key, value) = field.split_once('=').ok_or_else(|| bad(format!("'{field}' is not KEY=VALUE")))?;
        if !seen.insert(key) {
            return Err(bad(format!("'{key}' is given twice")));
        }
        let count = || {
            value
                .parse::<usize>()
                .ok()
                .filter(|n| *n > 0)
                .ok_or_else(|| bad(format!("{key} must be a positive integer")))
        };
        match key {
            "proposer" => proposer = Some(catalog.policy(value, worker)?),
            "world_model" => world_model = Some(catalog.world_model(value, worker)?),
            "critic" => critic = Some(catalog.critic(value, worker)?),
            "k" => request.k = count()?,
            "horizon" => request.horizon = count()?,
            "noise" => {
                request.noise_scale = value
                    .parse()
                    .ok()
                    .filter(|n: &f64| n.is_finite() && *n >= 0.0)
                    .ok_or_else(|| bad("noise must be a non-negative number".into()))?
            }
            "condition" => {
                conditioning = Conditioning::parse(value).ok_or_else(|| bad("condition is tracks or actions".into()))?
            }
            "score" => {
                score = Some(scoring::Score::parse(value).ok_or_else(|| bad("score is executed or all".into()))?)
            }
            _ => return Err(bad(format!("unknown key '{key}'"))),
        }
    }
    Ok(Selection {
        proposer: proposer.ok_or_else(|| bad("no proposer".into()))?,
        world_model: world_model.ok_or_else(|| bad("no world_model".into()))?,
        critic: critic.ok_or_else(|| bad("no critic".into()))?,
        request,
        conditioning,
        score,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn catalog() -> Catalog {
        let mut policies = libero_policies::entries();
        policies.push(select());
        Catalog::new(policies, world_models(), critics())
    }

    #[test]
    fn select_specs_compose_the_three_stages() {
        let p = catalog().policy("select:proposer=scripted:0.3,world_model=oracle,critic=privileged,k=5", 0).unwrap();
        let needs = p.needs();
        assert!(needs.simulator && needs.privileged);
        let err = |s: &str| catalog().policy(s, 0).err().unwrap().to_string();
        assert!(err("select:proposer=scripted,world_model=oracle").contains("no critic"));
        assert!(
            err("select:proposer=scripted,world_model=dream,critic=privileged").contains("unknown world model 'dream'")
        );
        assert!(
            err("select:proposer=scripted,world_model=oracle,critic=privileged,k=0")
                .contains("k must be a positive integer")
        );
        assert!(
            err("select:proposer=scripted,world_model=oracle,critic=privileged,condition=vibes")
                .contains("tracks or actions")
        );
        assert!(
            err("select:proposer=scripted,world_model=oracle,critic=privileged,k=3,k=5").contains("'k' is given twice")
        );
        assert!(
            err("select:proposer=scripted,world_model=oracle,critic=privileged,score=some").contains("executed or all")
        );
        assert!(catalog().policy("select:proposer=scripted,world_model=oracle,critic=privileged,score=all", 0).is_ok());
        assert!(catalog().policy("zero", 0).is_ok());
        assert!(catalog().policies.help().lines().any(|l| l.starts_with("select:proposer=")));
    }
}
