//! The command line's error: a message on one line of stderr and an exit code by class
//! (documented in the README): 1 a run finished with failed episodes or checks, 2 bad input
//! (arguments, files, names), 3 missing or corrupt data, 4 an infrastructure failure (a policy
//! server, rendering, writing results).

use libero_interface::PolicyError;

#[derive(Debug)]
pub struct CliError {
    pub class: Class,
    pub message: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Class {
    Failed,
    Usage,
    Data,
    Infrastructure,
}

pub type Result<T> = std::result::Result<T, CliError>;

impl CliError {
    pub fn new(class: Class, message: impl std::fmt::Display) -> Self {
        CliError { class, message: message.to_string() }
    }

    pub fn usage(message: impl std::fmt::Display) -> Self {
        CliError::new(Class::Usage, message)
    }

    /// A command left out of this build (its cargo feature is off): what to run instead.
    #[cfg_attr(all(feature = "datasets", feature = "wm-eval"), allow(dead_code))]
    pub fn not_built(command: &str, feature: &str) -> Self {
        CliError::usage(format!(
            "`{command}` is not in this build of libero-integral: run it through ./libero-integral, which builds it on its first use (a few minutes, once), or build with `cargo build --release -p libero-integral --features {feature}`"
        ))
    }

    pub fn exit_code(&self) -> u8 {
        match self.class {
            Class::Failed => 1,
            Class::Usage => 2,
            Class::Data => 3,
            Class::Infrastructure => 4,
        }
    }
}

impl std::fmt::Display for CliError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

/// Errors of the core, each in the class its kind says.
macro_rules! classify {
    ($($ty:ty => $class:expr),* $(,)?) => {
        $(impl From<$ty> for CliError {
            fn from(e: $ty) -> Self {
                #[allow(clippy::redundant_closure_call)]
                CliError::new(($class)(&e), e)
            }
        })*
    };
}

use libero_core::error::ErrorKind;

fn of_kind(kind: ErrorKind) -> Class {
    match kind {
        ErrorKind::Data => Class::Data,
        ErrorKind::Scene | ErrorKind::InvalidAction | ErrorKind::BadReply | ErrorKind::Unstable => Class::Usage,
        ErrorKind::Connection | ErrorKind::Timeout | ErrorKind::Server | ErrorKind::Internal => Class::Infrastructure,
    }
}

fn policy_class(e: &PolicyError) -> Class {
    match e {
        PolicyError::Spec(_) => Class::Usage,
        e => of_kind(libero_core::error::EpisodeError::policy("", e).kind),
    }
}

classify! {
    PolicyError => policy_class,
    libero_core::data::AssetError => |_: &_| Class::Data,
    libero_core::task::suite::SuiteError => |e: &libero_core::task::suite::SuiteError| match e {
        libero_core::task::suite::SuiteError::PlusData(_) => Class::Data,
        _ => Class::Usage,
    },
    libero_core::task::select::SelectError => |e: &libero_core::task::select::SelectError| match e {
        libero_core::task::select::SelectError::Suite(libero_core::task::suite::SuiteError::PlusData(_)) => Class::Data,
        _ => Class::Usage,
    },
    libero_core::scene::embodiment::EmbodimentError => |_: &_| Class::Usage,
    libero_core::task::bddl::BddlError => |_: &_| Class::Usage,
    libero_core::run::start::LoadError => |e: &libero_core::run::start::LoadError| of_kind(e.kind()),
    libero_core::run::start::StartError => |e: &libero_core::run::start::StartError| match e {
        libero_core::run::start::StartError::NoVariant { .. } => Class::Usage,
        e => of_kind(e.kind()),
    },
    libero_core::sim::EnvError => |_: &_| Class::Usage,
    libero_core::observe::camera::CameraError => |_: &_| Class::Infrastructure,
    libero_core::observe::tracks::TrackError => |_: &_| Class::Usage,
    libero_core::observe::video::VideoError => |_: &_| Class::Infrastructure,
    libero_core::observe::video::RecordError => |_: &_| Class::Infrastructure,
    libero_core::results::run_dir::RunDirError => |e: &libero_core::results::run_dir::RunDirError| match e {
        libero_core::results::run_dir::RunDirError::Io { .. } => Class::Infrastructure,
        _ => Class::Usage,
    },
    libero_core::run::eval::EvalError => |e: &libero_core::run::eval::EvalError| match e {
        libero_core::run::eval::EvalError::Stopped { .. } => Class::Failed,
        libero_core::run::eval::EvalError::Policy(p) => policy_class(p),
        libero_core::run::eval::EvalError::RunDir(libero_core::results::run_dir::RunDirError::Io { .. }) => Class::Infrastructure,
        libero_core::run::eval::EvalError::RunDir(_) => Class::Usage,
    },
    std::io::Error => |_: &_| Class::Infrastructure,
    serde_json::Error => |_: &_| Class::Infrastructure,
}
