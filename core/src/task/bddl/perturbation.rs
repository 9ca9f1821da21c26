//! LIBERO-PRO 2.0's `:perturbation_config` section, as far as its runtime reads it
//! (`build_execution_plan`): the active case and its entry in `:perturbations`.

use serde::Serialize;

use super::Sexp;

/// What LIBERO-PRO 2.0's runtime reads of a BDDL's `:perturbation_config`
/// (`build_execution_plan`): the active case and its entry in `:perturbations`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PerturbationConfig {
    /// `:active_cases` (else `:case_id`), upper-case; `BASE` for none.
    pub case_id: String,
    pub source_suite: String,
    /// The entry's `:targets` and `:references`, as written.
    pub targets: Vec<String>,
    pub references: Vec<String>,
    pub trigger: Option<String>,
    /// `:params`, each key (without its colon) with its values as written.
    pub params: Vec<(String, Vec<String>)>,
}

impl PerturbationConfig {
    /// A parameter's values.
    pub fn param(&self, key: &str) -> Option<&[String]> {
        self.params.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_slice())
    }
}

/// `(:key values...)` lists as (key without its colon, values as written).
fn fields(items: &[Sexp]) -> Vec<(String, &[Sexp])> {
    items
        .iter()
        .filter_map(|i| {
            let l = i.list()?;
            Some((l.first()?.atom()?.trim_start_matches(':').to_lowercase(), &l[1..]))
        })
        .collect()
}

fn atoms(values: &[Sexp]) -> Vec<String> {
    values.iter().filter_map(|v| v.atom().map(str::to_string)).collect()
}

/// The parts of a `:perturbation_config` the runtime reads; what it does not know is left.
pub(super) fn perturbation_config(items: &[Sexp]) -> PerturbationConfig {
    let top = fields(items);
    let get = |key: &str| top.iter().find(|(k, _)| k == key).map(|(_, v)| atoms(v)).unwrap_or_default();
    let case_id =
        get("active_cases").into_iter().chain(get("case_id")).next().unwrap_or_else(|| "BASE".into()).to_uppercase();
    let mut config = PerturbationConfig {
        source_suite: get("source_suite").into_iter().next().unwrap_or_default(),
        case_id,
        targets: vec![],
        references: vec![],
        trigger: None,
        params: vec![],
    };
    let entries = top.iter().find(|(k, _)| k == "perturbations").map(|(_, v)| *v).unwrap_or_default();
    let entry = entries
        .iter()
        .filter_map(Sexp::list)
        .find(|e| e.first().and_then(Sexp::atom).is_some_and(|id| id.eq_ignore_ascii_case(&config.case_id)));
    if let Some(entry) = entry {
        for (key, values) in fields(&entry[1..]) {
            match key.as_str() {
                "targets" => config.targets = atoms(values),
                "references" => config.references = atoms(values),
                "trigger" => config.trigger = atoms(values).into_iter().next(),
                "params" => config.params = fields(values).into_iter().map(|(k, v)| (k, atoms(v))).collect(),
                _ => {}
            }
        }
    }
    config
}
