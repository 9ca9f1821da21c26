//! The tables of what the command line builds by name: policies, world models and critics. Each
//! entry is a name, its syntax, one line of help and a constructor; parsing, `--help`,
//! `libero-integral policies` and the README's list all come from them (ManiSkill's
//! `registration.py` does the same for environments), so adding one is adding an entry. The
//! crates that define stages list their entries; the command line puts them in one [`Catalog`].

use crate::{Critic, Policy, PolicyError, WorldModel};

/// Builds a `T` from the whole spec and the text after `NAME:` (if any), for worker `worker`
/// (which picks one of several servers). The catalog is there for stages made of stages
/// (`select:` builds its proposer, world model and critic by name).
pub type Constructor<T> =
    fn(catalog: &Catalog, spec: &str, arg: Option<&str>, worker: usize) -> Result<Box<T>, PolicyError>;

pub struct Entry<T: ?Sized> {
    pub name: &'static str,
    /// How it is written, e.g. `random[:SEED][:cameras]`.
    pub syntax: &'static str,
    pub help: &'static str,
    pub build: Constructor<T>,
}

/// One table: what it holds (`policy`, `world model`, `critic`, for messages) and its entries.
pub struct Registry<T: ?Sized> {
    kind: &'static str,
    entries: Vec<Entry<T>>,
}

impl<T: ?Sized> Registry<T> {
    pub fn new(kind: &'static str, entries: Vec<Entry<T>>) -> Self {
        Registry { kind, entries }
    }

    pub fn entries(&self) -> &[Entry<T>] {
        &self.entries
    }

    /// Every entry's syntax, comma-separated.
    pub fn syntaxes(&self) -> String {
        self.entries.iter().map(|e| e.syntax).collect::<Vec<_>>().join(", ")
    }

    /// One line per entry: syntax, then help; what `--policy`'s help shows.
    pub fn help(&self) -> String {
        self.entries.iter().map(|e| format!("{}: {}", e.syntax, e.help)).collect::<Vec<_>>().join("\n")
    }

    /// The entry named by `spec` (`NAME` or `NAME:ARGS`; `ws://HOST:PORT` is the entry `ws`).
    fn build(&self, catalog: &Catalog, spec: &str, worker: usize) -> Result<Box<T>, PolicyError> {
        let (name, arg) = spec.split_once(':').map_or((spec, None), |(n, a)| (n, Some(a)));
        match self.entries.iter().find(|e| e.name == name) {
            Some(e) => (e.build)(catalog, spec, arg, worker),
            None => Err(PolicyError::Spec(format!("unknown {} '{spec}' (built in: {})", self.kind, self.syntaxes()))),
        }
    }
}

/// The three tables the command line reads names from.
pub struct Catalog {
    pub policies: Registry<dyn Policy>,
    pub world_models: Registry<dyn WorldModel>,
    pub critics: Registry<dyn Critic>,
}

impl Catalog {
    pub fn new(
        policies: Vec<Entry<dyn Policy>>,
        world_models: Vec<Entry<dyn WorldModel>>,
        critics: Vec<Entry<dyn Critic>>,
    ) -> Self {
        Catalog {
            policies: Registry::new("policy", policies),
            world_models: Registry::new("world model", world_models),
            critics: Registry::new("critic", critics),
        }
    }

    pub fn policy(&self, spec: &str, worker: usize) -> Result<Box<dyn Policy>, PolicyError> {
        self.policies.build(self, spec, worker)
    }

    pub fn world_model(&self, spec: &str, worker: usize) -> Result<Box<dyn WorldModel>, PolicyError> {
        self.world_models.build(self, spec, worker)
    }

    pub fn critic(&self, spec: &str, worker: usize) -> Result<Box<dyn Critic>, PolicyError> {
        self.critics.build(self, spec, worker)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ActionChunk, Needs, Observation, TaskInfo};

    struct Still;
    impl Policy for Still {
        fn needs(&self) -> Needs {
            Needs::default()
        }
        fn reset(&mut self, _: &TaskInfo, _: u64) -> Result<(), PolicyError> {
            Ok(())
        }
        fn act(&mut self, _: &Observation) -> Result<ActionChunk, PolicyError> {
            Ok(ActionChunk::default())
        }
    }

    #[test]
    fn names_pick_entries_and_unknown_names_list_the_table() {
        let still = Entry::<dyn Policy> {
            name: "still",
            syntax: "still[:N]",
            help: "holds still",
            build: |_, _, arg, _| match arg {
                None | Some("1") => Ok(Box::new(Still)),
                Some(a) => Err(PolicyError::Spec(format!("bad {a}"))),
            },
        };
        let catalog = Catalog::new(vec![still], vec![], vec![]);
        assert!(catalog.policy("still", 0).is_ok() && catalog.policy("still:1", 3).is_ok());
        assert_eq!(
            catalog.policy("still:2", 0).err().unwrap().to_string(),
            PolicyError::Spec("bad 2".into()).to_string()
        );
        let unknown = catalog.policy("moving", 0).err().unwrap().to_string();
        assert!(unknown.contains("unknown policy 'moving' (built in: still[:N])"), "{unknown}");
        assert!(catalog.world_model("ws://h:1", 0).err().unwrap().to_string().contains("unknown world model"));
        assert_eq!(catalog.policies.help(), "still[:N]: holds still");
    }
}
