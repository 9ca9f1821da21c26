//! Suite files: TOML lists of tasks built on LIBERO or LIBERO-PRO base tasks, with variations
//! (`assets/suites/integral.toml` is one; `--suite FILE.toml` reads a user's).

use std::path::Path;

use serde::Deserialize;

use crate::task::suite::{Registry, SuiteError, Task};
use crate::task::variation::{EpisodeVariation, Variation};

/// A suite file (`assets/suites/integral.toml` is one): tasks built on LIBERO or LIBERO-PRO base
/// tasks, with variations.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SuiteSpec {
    name: String,
    episodes: Option<usize>,
    task: Vec<TaskSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TaskSpec {
    id: String,
    category: Option<String>,
    base: String,
    embodiment: Option<String>,
    episodes: Option<usize>,
    max_steps: Option<u32>,
    /// The instruction policies receive, when it differs from the base BDDL's `:language`.
    instruction: Option<String>,
    #[serde(default)]
    variations: Vec<Variation>,
    #[serde(default)]
    pool: Vec<Variation>,
}

/// The tasks of a suite file `file` (its text `text`), each on a base task of `registry`.
pub(crate) fn tasks(registry: &Registry, text: &str, file: &Path) -> Result<Vec<Task>, SuiteError> {
    let err = |message: String| SuiteError::File { file: file.to_path_buf(), message };
    let spec: SuiteSpec = toml::from_str(text).map_err(|e| err(one_line(text, &e)))?;
    let mut seen = std::collections::HashSet::new();
    spec.task
        .into_iter()
        .map(|t| {
            if let Some(why) = bad_id(&t.id) {
                return Err(err(format!("task id {:?}: {why}", t.id)));
            }
            if !seen.insert(t.id.clone()) {
                return Err(err(format!("task id '{}' appears twice", t.id)));
            }
            let base =
                registry.task(&t.base).map_err(|_| err(format!("task '{}': unknown base task '{}'", t.id, t.base)))?;
            if t.max_steps == Some(0) || t.episodes == Some(0) {
                return Err(err(format!("task '{}': max_steps and episodes must be at least 1", t.id)));
            }
            let pool = t
                .pool
                .into_iter()
                .map(Variation::into_episode)
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| err(format!("task '{}': {e}", t.id)))?;
            let (mut scene_variations, mut variations) = (vec![], vec![]);
            for v in t.variations {
                match v {
                    Variation::Scene(v) => scene_variations.push(v),
                    Variation::Episode(v) => variations.push(v),
                }
            }
            variations.extend(t.instruction.map(|instruction| EpisodeVariation::Language { instruction }));
            Ok(Task {
                id: t.id,
                suite: spec.name.clone(),
                category: t.category,
                embodiment: t.embodiment.unwrap_or(base.embodiment),
                max_steps: t.max_steps.unwrap_or(base.max_steps),
                episodes: t.episodes.or(spec.episodes),
                scene_variations,
                variations,
                pool,
                ..base
            })
        })
        .collect()
}

/// A TOML error as one line: where, then what (toml's own text adds the line and a caret
/// diagram on lines of their own).
fn one_line(text: &str, e: &toml::de::Error) -> String {
    match e.span() {
        Some(span) => format!("line {}: {}", text[..span.start].matches('\n').count() + 1, e.message().trim()),
        None => e.message().trim().to_string(),
    }
}

/// Why a suite file's task id cannot be one: ids name run files' records and table rows and
/// may become file names, so they are one line of plain path-like words.
fn bad_id(id: &str) -> Option<&'static str> {
    if id.is_empty() {
        Some("is empty")
    } else if !id.chars().all(|c| c.is_ascii_alphanumeric() || "_-./+=".contains(c)) {
        Some("may hold only letters, digits and _ - . / + =")
    } else if id.starts_with('/') || id.split('/').any(|part| part.is_empty() || part == "." || part == "..") {
        Some("must be relative words joined by '/' (no empty, '.' or '..' part)")
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_suite_file_with_a_zero_step_cap_is_refused() {
        let text =
            "name = \"x\"\n[[task]]\nid = \"x/a\"\nbase = \"libero_goal/put_the_bowl_on_the_plate\"\nmax_steps = 0\n";
        let err = tasks(&Registry::builtin(), text, Path::new("x.toml")).unwrap_err().to_string();
        assert!(err.contains("task 'x/a': max_steps and episodes must be at least 1"), "{err}");
        let bad_pool = "name = \"x\"\n[[task]]\nid = \"x/a\"\nbase = \"libero_goal/put_the_bowl_on_the_plate\"\npool = [{ object = { from = \"plate\", to = \"bowl\" } }]\n";
        let err = tasks(&Registry::builtin(), bad_pool, Path::new("x.toml")).unwrap_err().to_string();
        assert!(err.contains("cannot be drawn per episode"), "{err}");
    }

    #[test]
    fn suite_file_ids_are_plain_relative_words_and_errors_one_line() {
        let file = |id: &str| {
            let text =
                format!("name = \"x\"\n[[task]]\nid = {id:?}\nbase = \"libero_goal/put_the_bowl_on_the_plate\"\n");
            tasks(&Registry::builtin(), &text, Path::new("x.toml")).map(|_| ()).map_err(|e| e.to_string())
        };
        assert!(file("x/ok_task-1").is_ok());
        for (id, why) in [
            ("", "is empty"),
            ("x/a\nb", "may hold only"),
            ("../../etc/passwd", "no empty, '.' or '..' part"),
            ("/abs", "no empty, '.' or '..' part"),
        ] {
            let err = file(id).unwrap_err();
            assert!(err.contains(why), "{id:?}: {err}");
        }
        let err = tasks(&Registry::builtin(), "name = \"x\"\n[[task]]\nid = 3\n", Path::new("x.toml")).unwrap_err();
        let err = err.to_string();
        assert!(err.starts_with("suite file x.toml: line 3: ") && !err.contains('\n'), "{err}");
    }
}
