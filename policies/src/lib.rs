//! Built-in policies, selected by name on the command line through their [`entries`] in the
//! catalog (`zero`, `random[:SEED]`, `replay:FILE`, `scripted[:TEMPERATURE]`), and the openpi
//! websocket client (`openpi:ws://...`).

use std::path::Path;

use libero_interface::{ActionChunk, Catalog, Entry, Needs, Observation, Policy, PolicyError, TaskInfo};

pub mod openpi;
mod scripted;
pub use scripted::Scripted;

/// LIBERO's dummy action: hold still, gripper open.
pub const DUMMY: [f64; 7] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0];

pub struct Zero;

impl Policy for Zero {
    fn needs(&self) -> Needs {
        Needs::default()
    }
    fn reset(&mut self, _: &TaskInfo, _: u64) -> Result<(), PolicyError> {
        Ok(())
    }
    fn act(&mut self, _: &Observation) -> Result<ActionChunk, PolicyError> {
        Ok(ActionChunk { actions: vec![DUMMY], ..Default::default() })
    }
}

/// SplitMix64: small, fast, and the same on every platform.
pub(crate) struct SplitMix(u64);

impl SplitMix {
    pub(crate) fn new(seed: u64) -> Self {
        SplitMix(seed)
    }

    /// Uniform in [0, 1).
    pub(crate) fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Standard normal (Box–Muller).
    pub(crate) fn gaussian(&mut self) -> f64 {
        let u = 1.0 - self.uniform();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * self.uniform()).cos()
    }
}

/// Uniform actions in [-1, 1]⁶ with a random open/close command, from a seeded stream
/// (`random:SEED` fixes the stream; the episode seed is mixed in), in chunks of
/// [`RANDOM_CHUNK`] like π0.5's on LIBERO. `random:SEED:cameras` also asks for both 256²
/// cameras, which it ignores: a stand-in for an image policy's rendering cost.
pub struct Random {
    base_seed: u64,
    rng: SplitMix,
    needs: Needs,
}

/// Actions per chunk of [`Random`]; the episode executes `--replan` of them before it asks again.
pub const RANDOM_CHUNK: usize = 10;

impl Random {
    pub fn new(base_seed: u64) -> Self {
        Random { base_seed, rng: SplitMix::new(base_seed), needs: Needs::default() }
    }

    pub fn with_cameras(mut self) -> Self {
        self.needs = Needs { cameras: libero_interface::View::all_names(), image_size: 256, ..Needs::default() };
        self
    }
}

impl Policy for Random {
    fn needs(&self) -> Needs {
        self.needs.clone()
    }
    fn reset(&mut self, _: &TaskInfo, seed: u64) -> Result<(), PolicyError> {
        self.rng = SplitMix::new(self.base_seed ^ seed.wrapping_mul(0xA24B_AED4_963E_E407));
        Ok(())
    }
    fn act(&mut self, _: &Observation) -> Result<ActionChunk, PolicyError> {
        let actions = (0..RANDOM_CHUNK)
            .map(|_| {
                let mut a = [0.0; 7];
                for v in a.iter_mut().take(6) {
                    *v = 2.0 * self.rng.uniform() - 1.0;
                }
                a[6] = if self.rng.uniform() < 0.5 { -1.0 } else { 1.0 };
                a
            })
            .collect();
        Ok(ActionChunk { actions, ..Default::default() })
    }
}

/// Plays a JSON array of 7-vectors in order, then ends the episode.
pub struct Replay {
    actions: Vec<[f64; 7]>,
    next: usize,
}

impl Replay {
    pub fn from_file(path: &Path) -> Result<Self, PolicyError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| PolicyError::Spec(format!("replay file {}: {e}", path.display())))?;
        let raw: Vec<Vec<f64>> = serde_json::from_str(&text).map_err(|e| {
            PolicyError::Spec(format!("replay file {}: expected a JSON array of 7-vectors: {e}", path.display()))
        })?;
        let mut actions = Vec::with_capacity(raw.len());
        for (i, a) in raw.iter().enumerate() {
            let a: [f64; 7] = a.as_slice().try_into().map_err(|_| {
                PolicyError::Spec(format!(
                    "replay file {}: action {i} has {} values, expected 7",
                    path.display(),
                    a.len()
                ))
            })?;
            actions.push(a);
        }
        Ok(Replay { actions, next: 0 })
    }
}

impl Policy for Replay {
    fn needs(&self) -> Needs {
        Needs::default()
    }
    fn reset(&mut self, _: &TaskInfo, _: u64) -> Result<(), PolicyError> {
        self.next = 0;
        Ok(())
    }
    fn act(&mut self, _: &Observation) -> Result<ActionChunk, PolicyError> {
        let chunk = self.actions.get(self.next).map(|a| vec![*a]).unwrap_or_default();
        self.next += 1;
        Ok(ActionChunk { actions: chunk, ..Default::default() })
    }
}

/// The built-in policies' table entries (the command line's catalog adds `select`).
pub fn entries() -> Vec<Entry<dyn Policy>> {
    vec![
        Entry {
            name: "scripted",
            syntax: "scripted[:TEMPERATURE]",
            help: "the privileged scripted expert; TEMPERATURE scales seeded action noise",
            build: scripted,
        },
        Entry {
            name: "zero",
            syntax: "zero",
            help: "holds still with the gripper open (LIBERO's dummy action)",
            build: |_, spec, arg, _| no_arg(spec, arg, || Box::new(Zero)),
        },
        Entry {
            name: "random",
            syntax: "random[:SEED][:cameras]",
            help: "uniform random actions in chunks of 10; `cameras` also asks for both 256² images",
            build: random,
        },
        Entry {
            name: "replay",
            syntax: "replay:FILE",
            help: "plays a JSON array of 7-D actions, then ends the episode",
            build: replay,
        },
        Entry {
            name: "openpi",
            syntax: "openpi:ws://HOST:PORT[+ws://...][?prompt=libero&timeout=S&connect_timeout=S]",
            help: "an openpi policy server (π0, π0.5), as openpi's LIBERO client talks to it",
            build: |_, spec, arg, worker| match arg {
                Some(remote) => Ok(Box::new(openpi::OpenPi::new(openpi::Remote::parse(remote)?, worker)?)),
                None => Err(PolicyError::Spec(format!("policy '{spec}' needs a server: openpi:ws://HOST:PORT"))),
            },
        },
    ]
}

fn no_arg(
    spec: &str,
    arg: Option<&str>,
    build: impl FnOnce() -> Box<dyn Policy>,
) -> Result<Box<dyn Policy>, PolicyError> {
    match arg {
        None => Ok(build()),
        Some(_) => Err(PolicyError::Spec(format!("policy '{spec}' takes no arguments"))),
    }
}

fn scripted(_: &Catalog, spec: &str, arg: Option<&str>, _: usize) -> Result<Box<dyn Policy>, PolicyError> {
    let t = match arg {
        None => 0.0,
        Some(a) => a.parse().ok().filter(|t: &f64| t.is_finite() && *t >= 0.0).ok_or_else(|| {
            PolicyError::Spec(format!("policy '{spec}': expected scripted[:TEMPERATURE], a non-negative noise scale"))
        })?,
    };
    Ok(Box::new(Scripted::new(t, 0)))
}

fn random(_: &Catalog, spec: &str, arg: Option<&str>, _: usize) -> Result<Box<dyn Policy>, PolicyError> {
    let Some(arg) = arg else { return Ok(Box::new(Random::new(0))) };
    let (seed, cameras) = match arg.split_once(':') {
        Some((seed, "cameras")) => (seed, true),
        Some(_) => return Err(PolicyError::Spec(format!("policy '{spec}': expected random[:SEED][:cameras]"))),
        None => (arg, false),
    };
    let seed = seed
        .parse()
        .map_err(|_| PolicyError::Spec(format!("policy '{spec}': the seed must be a non-negative integer")))?;
    let policy = Random::new(seed);
    Ok(Box::new(if cameras { policy.with_cameras() } else { policy }))
}

fn replay(_: &Catalog, _: &str, arg: Option<&str>, _: usize) -> Result<Box<dyn Policy>, PolicyError> {
    match arg {
        Some(file) => Ok(Box::new(Replay::from_file(Path::new(file))?)),
        None => Err(PolicyError::Spec("policy 'replay' needs a file: replay:FILE".into())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn catalog() -> Catalog {
        Catalog::new(entries(), vec![], vec![])
    }

    fn obs() -> Observation {
        Observation::default()
    }

    fn task() -> TaskInfo {
        TaskInfo {
            id: "t".into(),
            instruction: String::new(),
            embodiment: "panda".into(),
            max_steps: 10,
            ..Default::default()
        }
    }

    #[test]
    fn random_is_reproducible_per_episode_seed() {
        let mut a = catalog().policy("random:3", 0).unwrap();
        let mut b = catalog().policy("random:3", 0).unwrap();
        a.reset(&task(), 7).unwrap();
        b.reset(&task(), 7).unwrap();
        let (x, y) = (a.act(&obs()).unwrap(), b.act(&obs()).unwrap());
        assert_eq!(x, y);
        assert!(x.actions[0].iter().all(|v| (-1.0..=1.0).contains(v)));
        b.reset(&task(), 8).unwrap();
        assert_ne!(a.act(&obs()).unwrap(), b.act(&obs()).unwrap());
    }

    #[test]
    fn bad_specs_say_what_is_wrong() {
        let err = |s: &str| catalog().policy(s, 0).err().unwrap().to_string();
        assert!(err("nope").contains("unknown policy 'nope'"));
        assert!(err("random:x").contains("non-negative integer"));
        assert!(err("random:1:fast").contains("random[:SEED][:cameras]"));
        assert_eq!(catalog().policy("random:1:cameras", 0).unwrap().needs().cameras, ["agentview", "wrist"]);
        assert!(err("replay").contains("replay:FILE"));
        assert!(err("scripted:-1").contains("scripted[:TEMPERATURE]"));
        assert!(catalog().policy("scripted:0.2", 0).unwrap().needs().privileged);
        let dir = std::env::temp_dir().join(format!("replay-test-{}", std::process::id()));
        std::fs::write(&dir, "[[0,0,0,0,0,0]]").unwrap();
        assert!(err(&format!("replay:{}", dir.display())).contains("action 0 has 6 values"));
        std::fs::remove_file(dir).unwrap();
    }
}
