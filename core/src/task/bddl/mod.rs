//! LIBERO's BDDL dialect: a problem class, regions, fixtures, objects and a conjunctive goal.
//!
//! Mirrors `libero/envs/bddl_utils.py::robosuite_parse_problem`. Identifiers are lower-cased the
//! way `bddl.parsing.scan_tokens` does; the `:language` text keeps its case because it is what a
//! policy receives.

use std::path::{Path, PathBuf};

use serde::Serialize;

mod perturbation;

pub use perturbation::PerturbationConfig;
use perturbation::perturbation_config;

#[derive(Debug, thiserror::Error)]
pub enum BddlError {
    #[error("{file}:{line}: {message}")]
    Syntax { file: PathBuf, line: usize, message: String },
    #[error("cannot read BDDL file {file}: {source}")]
    Io { file: PathBuf, source: std::io::Error },
}

/// One region of `(:regions ...)`, keyed in [`Problem::regions`] as `"{target}_{name}"`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Region {
    pub name: String,
    pub target: String,
    /// Rectangles `(x_min, y_min, x_max, y_max)` relative to the workspace offset.
    pub ranges: Vec<[f64; 4]>,
    pub yaw_rotation: [f64; 2],
    pub rgba: [f64; 4],
}

/// A predicate atom such as `(On moka_pot_1 flat_stove_1_cook_region)`, lower-cased.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Atom {
    pub predicate: String,
    pub args: Vec<String>,
}

impl std::fmt::Display for Atom {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "({} {})", self.predicate, self.args.join(" "))
    }
}

/// A named instance of a LIBERO object category (`moka_pot_1 - moka_pot`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Instance {
    pub name: String,
    pub category: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct Problem {
    /// Lower-cased problem class, e.g. `libero_kitchen_tabletop_manipulation`.
    pub problem_class: String,
    pub language: String,
    /// Keyed `"{target}_{name}"`, in file order.
    pub regions: Vec<(String, Region)>,
    /// In LIBERO's order: grouped by category in order of first appearance.
    pub fixtures: Vec<Instance>,
    pub objects: Vec<Instance>,
    pub obj_of_interest: Vec<String>,
    pub init: Vec<Atom>,
    pub goal: Vec<Atom>,
    /// LIBERO-PRO 2.0's `:perturbation_config`, where the file has one.
    pub perturbation: Option<PerturbationConfig>,
}

impl Problem {
    pub fn region(&self, key: &str) -> Option<&Region> {
        self.regions.iter().find(|(k, _)| k == key).map(|(_, r)| r)
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Sexp {
    Atom(String, usize),
    List(Vec<Sexp>, usize),
}

impl Sexp {
    fn line(&self) -> usize {
        match self {
            Sexp::Atom(_, l) | Sexp::List(_, l) => *l,
        }
    }
    fn atom(&self) -> Option<&str> {
        match self {
            Sexp::Atom(s, _) => Some(s),
            Sexp::List(..) => None,
        }
    }
    fn list(&self) -> Option<&[Sexp]> {
        match self {
            Sexp::List(v, _) => Some(v),
            Sexp::Atom(..) => None,
        }
    }
}

struct Parser<'a> {
    file: &'a Path,
}

impl Parser<'_> {
    fn err<T>(&self, line: usize, message: impl Into<String>) -> Result<T, BddlError> {
        Err(BddlError::Syntax { file: self.file.to_path_buf(), line, message: message.into() })
    }

    /// Tokenizes like `bddl.parsing.scan_tokens`: `;` starts a comment, parentheses nest.
    fn read(&self, text: &str) -> Result<Sexp, BddlError> {
        let mut stack: Vec<(Vec<Sexp>, usize)> = vec![(Vec::new(), 1)];
        for (lineno, raw) in text.lines().enumerate() {
            let line = lineno + 1;
            let code = raw.split(';').next().unwrap_or("");
            let mut token = String::new();
            let flush = |token: &mut String, stack: &mut Vec<(Vec<Sexp>, usize)>| {
                if !token.is_empty() {
                    stack.last_mut().unwrap().0.push(Sexp::Atom(std::mem::take(token), line));
                }
            };
            for c in code.chars() {
                match c {
                    '(' => {
                        flush(&mut token, &mut stack);
                        stack.push((Vec::new(), line));
                    }
                    ')' => {
                        flush(&mut token, &mut stack);
                        if stack.len() == 1 {
                            return self.err(line, "unbalanced ')': no list is open here");
                        }
                        let (items, start) = stack.pop().unwrap();
                        stack.last_mut().unwrap().0.push(Sexp::List(items, start));
                    }
                    c if c.is_whitespace() => flush(&mut token, &mut stack),
                    c => token.push(c),
                }
            }
            flush(&mut token, &mut stack);
        }
        if stack.len() > 1 {
            let (_, start) = stack.last().unwrap();
            return self.err(*start, "unclosed '(': expected a matching ')' before the end of the file");
        }
        let (mut top, _) = stack.pop().unwrap();
        match top.len() {
            1 => Ok(top.remove(0)),
            0 => self.err(1, "empty file: expected '(define (problem ...) ...)'"),
            _ => self.err(top[1].line(), "expected a single '(define ...)' form"),
        }
    }

    fn ident(&self, s: &Sexp, what: &str) -> Result<String, BddlError> {
        match s.atom() {
            Some(a) => Ok(a.to_lowercase()),
            None => self.err(s.line(), format!("expected {what}, found a list")),
        }
    }

    fn number(&self, s: &Sexp) -> Result<f64, BddlError> {
        let text = self.ident(s, "a number")?;
        // LIBERO evaluates yaw bounds with Python's eval, so "pi"-expressions appear there.
        let expr = text.replace("np.pi", "pi");
        if let Some(v) = eval_pi_expr(&expr) {
            return Ok(v);
        }
        self.err(s.line(), format!("expected a number, found '{text}'"))
    }

    fn typed_list(&self, items: &[Sexp], what: &str) -> Result<Vec<Instance>, BddlError> {
        let mut out: Vec<Instance> = Vec::new();
        let mut pending: Vec<String> = Vec::new();
        let mut i = 0;
        while i < items.len() {
            let tok = self.ident(&items[i], what)?;
            if tok == "-" {
                let Some(cat) = items.get(i + 1) else {
                    return self.err(items[i].line(), format!("expected a category after '-' in {what}"));
                };
                let category = self.ident(cat, "a category name")?;
                // LIBERO keeps a dict per category: a repeated category replaces the earlier group.
                out.retain(|inst| inst.category != category);
                out.extend(pending.drain(..).map(|name| Instance { name, category: category.clone() }));
                i += 2;
            } else {
                pending.push(tok);
                i += 1;
            }
        }
        if let Some(name) = pending.first() {
            return self.err(items.last().map_or(1, Sexp::line), format!("'{name}' in {what} has no '- category'"));
        }
        Ok(out)
    }

    fn atom_of(&self, s: &Sexp) -> Result<Atom, BddlError> {
        let Some(items) = s.list().filter(|l| !l.is_empty()) else {
            return self.err(s.line(), "expected a predicate such as '(On a b)'");
        };
        let predicate = self.ident(&items[0], "a predicate name")?;
        let args = items[1..].iter().map(|a| self.ident(a, "a predicate argument")).collect::<Result<_, _>>()?;
        Ok(Atom { predicate, args })
    }

    fn region(&self, s: &Sexp) -> Result<Region, BddlError> {
        let Some(items) = s.list().filter(|l| !l.is_empty()) else {
            return self.err(s.line(), "expected a region '(name (:target ...) ...)'");
        };
        let name = self.ident(&items[0], "a region name")?;
        let mut region = Region {
            name,
            target: String::new(),
            ranges: vec![],
            yaw_rotation: [0.0, 0.0],
            rgba: [0.0, 0.0, 1.0, 0.0],
        };
        for attr in &items[1..] {
            let Some(parts) = attr.list().filter(|p| !p.is_empty()) else {
                return self.err(attr.line(), "expected a region attribute such as '(:target ...)'");
            };
            let key = self.ident(&parts[0], "a region attribute")?;
            let values = || parts.get(1).and_then(Sexp::list).ok_or(());
            match key.as_str() {
                ":target" => match parts.get(1) {
                    Some(t) if parts.len() == 2 => region.target = self.ident(t, "a target name")?,
                    _ => return self.err(attr.line(), "expected '(:target NAME)'"),
                },
                ":ranges" => {
                    let Ok(rects) = values() else {
                        return self.err(attr.line(), "expected '(:ranges ((x0 y0 x1 y1) ...))'");
                    };
                    for rect in rects {
                        let nums = rect.list().map(|r| r.iter().map(|n| self.number(n)).collect::<Result<Vec<_>, _>>());
                        match nums {
                            Some(Ok(v)) if v.len() == 4 => region.ranges.push([v[0], v[1], v[2], v[3]]),
                            Some(Err(e)) => return Err(e),
                            _ => return self.err(rect.line(), "a range needs 4 numbers (x_min y_min x_max y_max)"),
                        }
                    }
                }
                ":yaw_rotation" => {
                    let Ok(pairs) = values() else {
                        return self.err(attr.line(), "expected '(:yaw_rotation ((lo hi)))'");
                    };
                    for pair in pairs {
                        match pair.list() {
                            Some([a, b]) => region.yaw_rotation = [self.number(a)?, self.number(b)?],
                            _ => return self.err(pair.line(), "a yaw rotation needs 2 numbers (lo hi)"),
                        }
                    }
                }
                ":rgba" => {
                    let nums = parts
                        .get(1)
                        .and_then(Sexp::list)
                        .map(|r| r.iter().map(|n| self.number(n)).collect::<Result<Vec<_>, _>>());
                    match nums {
                        Some(Ok(v)) if v.len() == 4 => region.rgba = [v[0], v[1], v[2], v[3]],
                        Some(Err(e)) => return Err(e),
                        _ => return self.err(attr.line(), "expected '(:rgba (r g b a))'"),
                    }
                }
                other => {
                    return self.err(
                        attr.line(),
                        format!(
                            "unknown region attribute '{other}' (expected :target, :ranges, :yaw_rotation or :rgba)"
                        ),
                    );
                }
            }
        }
        if region.target.is_empty() {
            return self.err(s.line(), format!("region '{}' has no (:target ...)", region.name));
        }
        Ok(region)
    }

    fn problem(&self, root: &Sexp, text: &str) -> Result<Problem, BddlError> {
        let Some(forms) = root.list() else { return self.err(root.line(), "expected '(define ...)'") };
        if forms.first().and_then(Sexp::atom).map(str::to_lowercase).as_deref() != Some("define") {
            return self.err(root.line(), "expected the file to start with '(define'");
        }
        let mut p = Problem {
            problem_class: String::new(),
            language: String::new(),
            regions: Vec::new(),
            fixtures: vec![],
            objects: vec![],
            obj_of_interest: vec![],
            init: vec![],
            goal: vec![],
            perturbation: None,
        };
        let mut seen_goal = false;
        for form in &forms[1..] {
            let Some(items) = form.list().filter(|l| !l.is_empty()) else {
                return self.err(form.line(), "expected a section such as '(:objects ...)'");
            };
            let head = self.ident(&items[0], "a section name")?;
            let rest = &items[1..];
            match head.as_str() {
                "problem" => p.problem_class = self.ident(rest.last().unwrap_or(&items[0]), "a problem name")?,
                ":domain" | ":requirements" => {}
                // LIBERO-PRO 2.0's perturbation spec: turned into perturbations by `task::pro2`.
                ":perturbation_config" => p.perturbation = Some(perturbation_config(rest)),
                ":language" => p.language = language_text(text, form).unwrap_or_default(),
                ":regions" => {
                    for r in rest {
                        let region = self.region(r)?;
                        let key = format!("{}_{}", region.target, region.name);
                        match p.regions.iter_mut().find(|(k, _)| *k == key) {
                            Some(slot) => slot.1 = region,
                            None => p.regions.push((key, region)),
                        }
                    }
                }
                ":fixtures" => p.fixtures = self.typed_list(rest, ":fixtures")?,
                ":objects" => p.objects = self.typed_list(rest, ":objects")?,
                ":obj_of_interest" => {
                    p.obj_of_interest =
                        rest.iter().map(|a| self.ident(a, "an object name")).collect::<Result<_, _>>()?
                }
                ":init" => p.init = rest.iter().map(|a| self.atom_of(a)).collect::<Result<_, _>>()?,
                ":goal" => {
                    seen_goal = true;
                    let Some(goal) = rest.first() else { return self.err(form.line(), "empty (:goal)") };
                    p.goal = self.conjunction(goal)?;
                }
                other => return self.err(form.line(), format!("unknown section '{other}'")),
            }
        }
        if p.problem_class.is_empty() {
            return self.err(root.line(), "missing '(problem NAME)'");
        }
        if !seen_goal {
            return self.err(root.line(), "missing '(:goal ...)'");
        }
        Ok(p)
    }

    /// `bddl.parsing.package_predicates` strips a top-level `And`; LIBERO has no `Or`/`Not`.
    fn conjunction(&self, goal: &Sexp) -> Result<Vec<Atom>, BddlError> {
        let items = goal.list().unwrap_or_default();
        let head = items.first().and_then(Sexp::atom).map(str::to_lowercase);
        if head.as_deref() == Some("and") {
            return items[1..].iter().map(|a| self.atom_of(a)).collect();
        }
        Ok(vec![self.atom_of(goal)?])
    }
}

/// The `:language` text exactly as written (case kept, whitespace collapsed).
fn language_text(text: &str, form: &Sexp) -> Option<String> {
    let start_line = form.line();
    let tail: String = text.lines().skip(start_line - 1).collect::<Vec<_>>().join("\n");
    let at = tail.to_lowercase().find("(:language")?;
    let body = &tail[at + "(:language".len()..];
    let mut depth = 0usize;
    let mut out = String::new();
    for c in body.chars() {
        match c {
            '(' => depth += 1,
            ')' if depth == 0 => break,
            ')' => depth -= 1,
            _ => {}
        }
        out.push(c);
    }
    Some(out.split_whitespace().collect::<Vec<_>>().join(" "))
}

/// Numbers, optionally products/quotients with `pi` (`pi/2`, `-0.5*pi`), as LIBERO's BDDLs use.
fn eval_pi_expr(s: &str) -> Option<f64> {
    let (sign, body) = match s.strip_prefix('-') {
        Some(rest) => (-1.0, rest),
        None => (1.0, s),
    };
    let mut value = 1.0;
    let mut op = '*';
    let mut rest = body;
    loop {
        let end = rest.find(['*', '/']).unwrap_or(rest.len());
        let term = &rest[..end];
        let v = if term == "pi" { std::f64::consts::PI } else { term.parse::<f64>().ok()? };
        if op == '*' {
            value *= v
        } else {
            value /= v
        }
        if end == rest.len() {
            break;
        }
        op = rest.as_bytes()[end] as char;
        rest = &rest[end + 1..];
    }
    Some(sign * value)
}

pub fn parse_str(text: &str, file: &Path) -> Result<Problem, BddlError> {
    let parser = Parser { file };
    let root = parser.read(text)?;
    parser.problem(&root, text)
}

pub fn parse_file(file: &Path) -> Result<Problem, BddlError> {
    let text = std::fs::read_to_string(file).map_err(|source| BddlError::Io { file: file.to_path_buf(), source })?;
    parse_str(&text, file)
}

#[cfg(test)]
mod tests {
    use super::*;

    const SAMPLE: &str = "(define (problem LIBERO_Kitchen_Tabletop_Manipulation)
  (:domain robosuite)
  (:language Turn on the stove and put the moka pot on it)
  (:regions
    (moka_pot_init_region (:target kitchen_table)
        (:ranges ((0.025 -0.025 0.075 0.025)))
        (:yaw_rotation ((0.0 pi/2))))
    (cook_region (:target flat_stove_1)))
  (:fixtures kitchen_table - kitchen_table flat_stove_1 - flat_stove)
  (:objects bowl_1 bowl_2 - akita_black_bowl moka_pot_1 - moka_pot)
  (:obj_of_interest moka_pot_1)
  (:init (On moka_pot_1 kitchen_table_moka_pot_init_region))
  (:goal (And (Turnon flat_stove_1) (On moka_pot_1 flat_stove_1_cook_region))))";

    #[test]
    fn parses_all_sections() {
        let p = parse_str(SAMPLE, Path::new("sample.bddl")).unwrap();
        assert_eq!(p.problem_class, "libero_kitchen_tabletop_manipulation");
        assert_eq!(p.language, "Turn on the stove and put the moka pot on it");
        let r = p.region("kitchen_table_moka_pot_init_region").unwrap();
        assert_eq!(r.ranges, vec![[0.025, -0.025, 0.075, 0.025]]);
        assert!((r.yaw_rotation[1] - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert_eq!(p.region("flat_stove_1_cook_region").unwrap().target, "flat_stove_1");
        assert_eq!(p.objects.iter().map(|o| o.name.as_str()).collect::<Vec<_>>(), ["bowl_1", "bowl_2", "moka_pot_1"]);
        assert_eq!(p.objects[1].category, "akita_black_bowl");
        assert_eq!(p.goal.len(), 2);
        assert_eq!(p.goal[0], Atom { predicate: "turnon".into(), args: vec!["flat_stove_1".into()] });
    }

    #[test]
    fn malformed_files_name_file_and_line() {
        let unclosed = SAMPLE.replace("(:obj_of_interest moka_pot_1)", "(:obj_of_interest moka_pot_1");
        let e = parse_str(&unclosed, Path::new("bad.bddl")).unwrap_err().to_string();
        assert!(e.starts_with("bad.bddl:"), "{e}");
        assert!(e.contains("unclosed"), "{e}");

        let bad_range = SAMPLE.replace("(0.025 -0.025 0.075 0.025)", "(0.025 -0.025 0.075)");
        let e = parse_str(&bad_range, Path::new("bad.bddl")).unwrap_err().to_string();
        assert_eq!(e, "bad.bddl:6: a range needs 4 numbers (x_min y_min x_max y_max)");

        let no_cat = SAMPLE.replace("moka_pot_1 - moka_pot)", "moka_pot_1)");
        let e = parse_str(&no_cat, Path::new("bad.bddl")).unwrap_err().to_string();
        assert!(e.contains("has no '- category'"), "{e}");
    }
}
