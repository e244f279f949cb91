//! `--set PATH=VALUES`: numeric world-file fields changed from the command line, by their
//! path in the schema (`controller.tau`, `team.max_acceleration`,
//! `simulation.control_period`, ...), and the values a parameter study gives them.
//!
//! A setting goes through the world file's own types and validation: the file is parsed,
//! the field is replaced in its typed form, and the result is validated as if the file had
//! said so. A path through an enum names the variant (`team.start.Grid.spacing`).

use std::path::Path;

use super::WorldError;
use super::schema::WorldFile;

/// Most values one `--set` may take.
pub const MAX_VALUES: usize = 1000;

/// One `--set PATH=VALUES`: a world-file field and the values it takes, in order.
#[derive(Clone, Debug, PartialEq)]
pub struct Setting {
    /// The field, in dot notation (`controller.tau`).
    pub path: String,
    /// A list (`0.6,0.65,0.7`) or an inclusive range `START:STOP:STEP` (`0.6:0.8:0.05`),
    /// each value rounded to the decimals the range is written with.
    pub values: Vec<f64>,
}

impl std::str::FromStr for Setting {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let (path, values) = s.split_once('=').ok_or_else(|| {
            format!(
                "{s:?}: expected PATH=VALUES, e.g. controller.tau=0.6,0.7 or controller.tau=0.6:0.8:0.05"
            )
        })?;
        let path = path.trim();
        let word =
            |p: &str| !p.is_empty() && p.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
        if !path.split('.').all(word) {
            return Err(format!(
                "{path:?}: a field path is names joined by dots, e.g. controller.tau"
            ));
        }
        let values = parse_values(values.trim()).map_err(|e| format!("--set {path}: {e}"))?;
        Ok(Setting {
            path: path.to_owned(),
            values,
        })
    }
}

/// Decimals a number is written with (`0.05` has 2; `1e-3` is read as written, 3).
fn decimals(text: &str) -> usize {
    let t = text.trim().to_ascii_lowercase();
    let (mantissa, exp) = match t.split_once('e') {
        Some((m, e)) => (m.to_owned(), e.parse::<i64>().unwrap_or(0)),
        None => (t.clone(), 0),
    };
    let frac = mantissa.split_once('.').map_or(0, |(_, f)| f.len()) as i64;
    (frac - exp).clamp(0, 15) as usize
}

fn number(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(x) if x.is_finite() => Ok(x),
        _ => Err(format!("{:?} is not a finite number", text.trim())),
    }
}

/// The values of `VALUES`: a comma-separated list or `START:STOP:STEP`.
fn parse_values(text: &str) -> Result<Vec<f64>, String> {
    let parts: Vec<&str> = text.split(':').collect();
    let values = match parts.as_slice() {
        [single] => single
            .split(',')
            .map(number)
            .collect::<Result<Vec<f64>, String>>()?,
        [start, stop, step] => {
            let (a, b, h) = (number(start)?, number(stop)?, number(step)?);
            if h <= 0.0 {
                return Err(format!("the range's step {h} must be positive"));
            }
            if b < a {
                return Err(format!("the range {a}:{b} ends below its start"));
            }
            let n = ((b - a) / h + 1e-9).floor() + 1.0;
            if n > MAX_VALUES as f64 {
                return Err(format!("the range has {n} values, more than {MAX_VALUES}"));
            }
            let d = decimals(start).max(decimals(stop)).max(decimals(step));
            let scale = 10f64.powi(d as i32);
            (0..n as usize)
                .map(|k| ((a + k as f64 * h) * scale).round() / scale)
                .collect()
        }
        _ => {
            return Err(format!(
                "{text:?}: expected a list (0.6,0.7) or a range START:STOP:STEP (0.6:0.8:0.05)"
            ));
        }
    };
    if values.len() > MAX_VALUES {
        return Err(format!("{} values, more than {MAX_VALUES}", values.len()));
    }
    for (k, v) in values.iter().enumerate() {
        if values[..k].contains(v) {
            return Err(format!("the value {v} appears twice"));
        }
    }
    Ok(values)
}

/// The world file `text` (named `path` in errors) with every `(field, value)` of `set`
/// applied, as world-file text that [`super::parse`] reads (and a recording carries, so that
/// `run --reproduce` re-runs the changed world). The changed world is validated here: an
/// unknown field, a field that is not a number ([`WorldError::Setting`]) or a value the
/// validation rejects ([`WorldError::Invalid`], saying which `--set` made it) is an error
/// naming the field and the value.
pub fn apply_to_text(text: &str, path: &Path, set: &[(String, f64)]) -> Result<String, WorldError> {
    let file = super::parse_file(text, path)?;
    if set.is_empty() {
        return Ok(text.to_owned());
    }
    // The file as written must be valid first: its own errors are reported as without
    // --set (and a non-finite value, which the round trip cannot carry, is one).
    super::validate_in(file.clone(), &super::stem(path), &super::dir_of(path)).map_err(
        |(field, message)| WorldError::Invalid {
            path: path.to_owned(),
            field,
            message,
        },
    )?;
    let file = apply(file, set).map_err(|(field, value, message)| WorldError::Setting {
        path: path.to_owned(),
        field,
        value,
        message,
    })?;
    let changed = ron::ser::to_string_pretty(&file, ron::ser::PrettyConfig::default())
        .expect("a world file serialises as RON");
    super::validate_in(file, &super::stem(path), &super::dir_of(path)).map_err(
        |(field, message)| WorldError::Invalid {
            path: path.to_owned(),
            field,
            message: format!("{message} (with {})", describe(set)),
        },
    )?;
    Ok(changed)
}

/// The value the world file `text` gives the numeric field `field` (a setting's path),
/// `None` where it has no such numeric field (or does not parse).
pub fn value_in(text: &str, path: &Path, field: &str) -> Option<f64> {
    let file = super::parse_file(text, path).ok()?;
    let tree = serde_json::to_value(&file).ok()?;
    field
        .split('.')
        .try_fold(&tree, |at, key| at.get(key))?
        .as_f64()
}

/// `--set a=1 --set b=2`, for messages.
pub fn describe(set: &[(String, f64)]) -> String {
    set.iter()
        .map(|(p, v)| format!("--set {p}={}", crate::text::fmt_num(*v)))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The world file with every setting applied, or (field, value, why not).
fn apply(file: WorldFile, set: &[(String, f64)]) -> Result<WorldFile, (String, f64, String)> {
    let mut tree = serde_json::to_value(&file).expect("a world file serialises");
    for (path, value) in set {
        let fail = |why: String| (path.clone(), *value, why);
        let mut at = &mut tree;
        let mut walked = Vec::new();
        for key in path.split('.') {
            let fields: Vec<String> = match &*at {
                serde_json::Value::Object(m) => m.keys().cloned().collect(),
                _ => Vec::new(),
            };
            let here = if walked.is_empty() {
                "the world file".to_owned()
            } else {
                format!("`{}`", walked.join("."))
            };
            at = match at {
                serde_json::Value::Object(m) if m.contains_key(key) => {
                    m.get_mut(key).expect("the key is there")
                }
                serde_json::Value::Object(_) => {
                    return Err(fail(format!(
                        "no such field: {here} has {}",
                        fields.join(", ")
                    )));
                }
                _ => return Err(fail(format!("{here} has no fields"))),
            };
            walked.push(key);
        }
        *at = match &*at {
            serde_json::Value::Number(n) if n.is_f64() => serde_json::Value::from(*value),
            serde_json::Value::Number(_) => {
                if value.fract() != 0.0 || *value < 0.0 || *value > 9.0e15 {
                    return Err(fail("takes a whole number, at least 0".into()));
                }
                serde_json::Value::from(*value as u64)
            }
            serde_json::Value::Bool(_) => {
                return Err(fail("not a numeric field (true or false)".into()));
            }
            serde_json::Value::String(_) => return Err(fail("not a numeric field (text)".into())),
            serde_json::Value::Array(_) => {
                return Err(fail(
                    "not a numeric field (a list or a point: not swept)".into(),
                ));
            }
            serde_json::Value::Object(_) => {
                return Err(fail(
                    "not a numeric field (it holds fields: name one of them)".into(),
                ));
            }
            serde_json::Value::Null => return Err(fail("not a numeric field".into())),
        };
    }
    serde_json::from_value(tree).map_err(|e| {
        let (path, value) = set.last().cloned().unwrap_or_default();
        (path, value, e.to_string())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn values(s: &str) -> Result<Vec<f64>, String> {
        s.parse::<Setting>().map(|s| s.values)
    }

    #[test]
    fn lists_and_ranges_give_the_values_as_written() {
        assert_eq!(
            values("controller.tau=0.6,0.65,0.7").unwrap(),
            [0.6, 0.65, 0.7]
        );
        // A range ends at its stop within rounding, each value rounded to the decimals
        // it is written with (0.6 + 2 x 0.05 is 0.7, not 0.7000000000000001).
        assert_eq!(
            values("controller.tau=0.6:0.8:0.05").unwrap(),
            [0.6, 0.65, 0.7, 0.75, 0.8]
        );
        assert_eq!(
            values("team.max_acceleration=1:3:1").unwrap(),
            [1.0, 2.0, 3.0]
        );
        assert_eq!(
            values("controller.tolerance=1e-3:3e-3:1e-3").unwrap(),
            [1e-3, 2e-3, 3e-3]
        );
        assert_eq!(values("controller.alpha=0.1").unwrap(), [0.1]);
        let s: Setting = " controller.tau = 0.6 ".parse().unwrap();
        assert_eq!(s.path, "controller.tau");
    }

    #[test]
    fn bad_settings_say_what_is_wrong() {
        let err = |s: &str| values(s).unwrap_err();
        assert!(err("controller.tau").contains("expected PATH=VALUES"));
        assert!(err("controller..tau=1").contains("names joined by dots"));
        assert!(err("=1").contains("names joined by dots"));
        assert!(err("controller.tau=x").contains("\"x\" is not a finite number"));
        assert!(err("controller.tau=inf").contains("not a finite number"));
        assert!(err("controller.tau=0.6:0.8:0").contains("step 0 must be positive"));
        assert!(err("controller.tau=0.8:0.6:0.1").contains("ends below its start"));
        assert!(err("controller.tau=0:1:0.0001").contains("more than 1000"));
        assert!(err("controller.tau=0.6,0.6").contains("appears twice"));
        assert!(err("controller.tau=1:2").contains("expected a list"));
    }

    const WORLD: &str = r#"World(
        simulation: (physics_dt: 0.02, control_period: 0.1, max_steps: 50),
        team: (
            start: Grid(count: 4, columns: 2, spacing: 1.5, center: (0.0, 0.0)),
            radius: 0.25, mass: 5.0, max_speed: 1.0, max_acceleration: 3.0,
        ),
        goal: Fixed((9.0, 0.0)),
        reach_threshold: 1.0,
        controller: (
            alpha: 0.1, beta1: 1.0, beta2: 2.0, beta3: 0.1, ideal_distance: 1.5, tau: 0.6,
            sensing_distance: 3.5,
        ),
    )"#;

    fn set(pairs: &[(&str, f64)]) -> Result<String, WorldError> {
        let pairs: Vec<(String, f64)> = pairs.iter().map(|(p, v)| (p.to_string(), *v)).collect();
        apply_to_text(WORLD, Path::new("w.ron"), &pairs)
    }

    fn gamenav_method_params(tau: f64) -> crate::controller::MethodParams {
        crate::controller::MethodParams::for_tau(tau)
    }

    #[test]
    fn a_setting_changes_that_field_alone() {
        let path = Path::new("w.ron");
        let before = super::super::parse(WORLD, path).unwrap();
        // The field's own value: the same world, through the round trip.
        let same = super::super::parse(&set(&[("controller.tau", 0.6)]).unwrap(), path).unwrap();
        assert_eq!(format!("{before:?}"), format!("{same:?}"));
        let text = set(&[("controller.tau", 0.7), ("team.start.Grid.spacing", 2.0)]).unwrap();
        let after = super::super::parse(&text, path).unwrap();
        assert_eq!(after.game.tau, 0.7);
        assert_eq!(after.robot_count(), 4);
        let mut expected = before.clone();
        expected.game.tau = 0.7;
        expected.team.start = after.team.start.clone();
        // The other methods' defaults follow tau (agent radius tau / 2, the CBF filter's
        // safe distances tau and tau / 2), as they would had the file said 0.7.
        expected.method_params = gamenav_method_params(0.7);
        assert_eq!(after.method_params.cbf.robot_distance, 0.7);
        assert_eq!(format!("{expected:?}"), format!("{after:?}"));
        assert_ne!(
            format!("{:?}", before.team.start),
            format!("{:?}", after.team.start)
        );
        assert_eq!(value_in(WORLD, path, "controller.tau"), Some(0.6));
        assert_eq!(value_in(&text, path, "team.start.Grid.spacing"), Some(2.0));
        assert_eq!(value_in(WORLD, path, "controller.taux"), None);
        // A whole-number field takes whole numbers.
        let text = set(&[("simulation.max_steps", 80.0)]).unwrap();
        assert_eq!(super::super::parse(&text, path).unwrap().max_steps, 80);
    }

    #[test]
    fn bad_fields_and_values_are_named() {
        let msg = |pairs: &[(&str, f64)]| set(pairs).unwrap_err().to_string();
        let m = msg(&[("controller.taux", 1.0)]);
        assert!(
            m.starts_with("w.ron: --set controller.taux=1: no such field: `controller` has "),
            "{m}"
        );
        assert!(m.contains("tau,"), "{m}");
        assert!(msg(&[("nothing", 1.0)]).contains("the world file has "));
        assert!(msg(&[("controller.method", 1.0)]).contains("not a numeric field (text)"));
        assert!(msg(&[("controller.predictive_constraints", 1.0)]).contains("true or false"));
        assert!(msg(&[("goal", 1.0)]).contains("not a numeric field"));
        assert!(msg(&[("simulation.max_steps", 2.5)]).contains("takes a whole number"));
        // The file's own error first, as without --set (NaN cannot cross the round trip).
        let nan = WORLD.replace("beta1: 1.0", "beta1: NaN");
        let e = apply_to_text(&nan, Path::new("w.ron"), &[("controller.tau".into(), 0.7)])
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("w.ron: field `controller.beta1`"), "{e}");
        let m = msg(&[("team.radius", -0.25)]);
        assert!(
            m.contains("field `team.radius`") && m.ends_with("(with --set team.radius=-0.25)"),
            "{m}"
        );
    }
}
