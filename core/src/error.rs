//! What went wrong in an episode, as a kind a user can act on. The kind travels with the error
//! until the episode's line is written (`error_kind` in `episodes.jsonl`) and `report` counts by
//! it; the kinds and which are the policy's fault are the command-line contract's.

use serde::{Deserialize, Serialize};

use libero_interface::PolicyError;

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorKind {
    /// The policy returned an action that is not 7 finite numbers.
    InvalidAction,
    /// The policy's reply could not be used (malformed, or the policy gave up).
    BadReply,
    /// The policy's actions blew the simulation up.
    Unstable,
    /// The policy server could not be reached or the connection was lost.
    Connection,
    /// The policy server did not answer in time.
    Timeout,
    /// The policy server raised an error (its traceback is the message).
    Server,
    /// A data file (init states, assets) is missing or unreadable.
    Data,
    /// The task's scene could not be built (BDDL, assets, compilation, goal).
    Scene,
    /// Anything else: rendering, writing outputs, a bug.
    Internal,
}

impl ErrorKind {
    /// Whether the episode counts as the policy's failure; every other kind means the episode
    /// was not run to a verdict (the infrastructure failed).
    pub fn is_policy_fault(self) -> bool {
        matches!(self, ErrorKind::InvalidAction | ErrorKind::BadReply | ErrorKind::Unstable)
    }

    pub const ALL: [ErrorKind; 9] = [
        ErrorKind::InvalidAction,
        ErrorKind::BadReply,
        ErrorKind::Unstable,
        ErrorKind::Connection,
        ErrorKind::Timeout,
        ErrorKind::Server,
        ErrorKind::Data,
        ErrorKind::Scene,
        ErrorKind::Internal,
    ];

    /// The kind of a policy's (or world model's, or critic's) error, by its variant.
    pub fn of_policy(e: &PolicyError) -> ErrorKind {
        match e {
            PolicyError::Spec(_) | PolicyError::Failed(_) | PolicyError::BadReply(_) => ErrorKind::BadReply,
            PolicyError::InvalidAction(_) => ErrorKind::InvalidAction,
            PolicyError::Connection(_) => ErrorKind::Connection,
            PolicyError::Timeout(_) => ErrorKind::Timeout,
            PolicyError::Server { .. } => ErrorKind::Server,
            PolicyError::Simulator(_) => ErrorKind::Internal,
        }
    }

    /// The kind of an `error_kind` name.
    pub fn from_name(name: &str) -> Option<ErrorKind> {
        ErrorKind::ALL.into_iter().find(|k| k.name() == name)
    }

    pub fn name(self) -> &'static str {
        match self {
            ErrorKind::InvalidAction => "invalid_action",
            ErrorKind::BadReply => "bad_reply",
            ErrorKind::Unstable => "unstable",
            ErrorKind::Connection => "connection",
            ErrorKind::Timeout => "timeout",
            ErrorKind::Server => "server",
            ErrorKind::Data => "data",
            ErrorKind::Scene => "scene",
            ErrorKind::Internal => "internal",
        }
    }
}

/// An episode's error: its kind and the message for the user.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeError {
    pub kind: ErrorKind,
    pub message: String,
}

impl EpisodeError {
    pub fn new(kind: ErrorKind, message: impl std::fmt::Display) -> Self {
        EpisodeError { kind, message: message.to_string() }
    }

    /// A policy's error, with the kind its variant says; `context` says where it happened.
    pub fn policy(context: &str, e: &PolicyError) -> Self {
        EpisodeError::new(ErrorKind::of_policy(e), format!("{context}: {e}"))
    }
}

impl std::fmt::Display for EpisodeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_serialize_as_the_contract_names_them() {
        for k in [
            ErrorKind::InvalidAction,
            ErrorKind::BadReply,
            ErrorKind::Connection,
            ErrorKind::Scene,
            ErrorKind::Internal,
        ] {
            assert_eq!(serde_json::to_value(k).unwrap(), serde_json::Value::String(k.name().into()));
        }
        assert!(ErrorKind::InvalidAction.is_policy_fault() && !ErrorKind::Connection.is_policy_fault());
        let e = EpisodeError::policy(
            "policy failed",
            &PolicyError::Server { url: "ws://h:1".into(), traceback: "Traceback".into() },
        );
        assert_eq!(e.kind, ErrorKind::Server);
        assert!(e.message.starts_with("policy failed: "));
    }
}
