//! The table of policies by command-line name: each entry's syntax, one-line help and
//! constructor. Parsing, `--help`, `libero-integral policies` and the README's list all come from
//! it (ManiSkill's `registration.py` does the same for environments), so adding a policy is
//! adding an entry.

use libero_interface::{Policy, PolicyError};

/// Builds a policy from the whole spec and the text after `NAME:` (if any), for evaluation
/// worker `worker` (which picks one of several servers).
pub type Constructor = fn(spec: &str, arg: Option<&str>, worker: usize) -> Result<Box<dyn Policy>, PolicyError>;

#[derive(Clone, Copy)]
pub struct Entry {
    pub name: &'static str,
    /// How it is written, e.g. `random[:SEED][:cameras]`.
    pub syntax: &'static str,
    pub help: &'static str,
    pub build: Constructor,
}

#[derive(Clone)]
pub struct Registry {
    entries: Vec<Entry>,
}

impl Registry {
    pub fn new(entries: Vec<Entry>) -> Self {
        Registry { entries }
    }

    /// This registry with `entry` added (another crate's policies, such as `select`).
    pub fn with(mut self, entry: Entry) -> Self {
        self.entries.push(entry);
        self
    }

    pub fn entries(&self) -> &[Entry] {
        &self.entries
    }

    /// The policy named by `spec` (`NAME` or `NAME:ARGS`).
    pub fn build(&self, spec: &str, worker: usize) -> Result<Box<dyn Policy>, PolicyError> {
        let (name, arg) = spec.split_once(':').map_or((spec, None), |(n, a)| (n, Some(a)));
        match self.entries.iter().find(|e| e.name == name) {
            Some(e) => (e.build)(spec, arg, worker),
            None => Err(PolicyError::Spec(format!("unknown policy '{spec}' (built in: {})", self.syntaxes()))),
        }
    }

    /// Every entry's syntax, comma-separated.
    pub fn syntaxes(&self) -> String {
        self.entries.iter().map(|e| e.syntax).collect::<Vec<_>>().join(", ")
    }

    /// One line per entry: syntax, then help; what `--policy`'s help shows.
    pub fn help(&self) -> String {
        self.entries.iter().map(|e| format!("{}: {}", e.syntax, e.help)).collect::<Vec<_>>().join("\n")
    }
}
