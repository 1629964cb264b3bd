//! Setting one value of a TOML document by its dotted path, without knowing its schema.
//!
//! A sweep varies plant-file keys by name (`sheath.friction_coefficient`,
//! `tendons.slack_mm[2]`, `routing.segments[1].curvature_per_m`): the value is set in the
//! plant file's value tree, and the result is then parsed by the plant file's own validator.
//! The tree is the full file (every key written out from the parsed plant), so a path that
//! does not exist there is not a key of the plant file. Keys the plant file grows later need
//! no change here.

use toml::{Table, Value};

/// One step of a path: a key, optionally followed by list indices (`slack_mm[2]`).
#[derive(Debug, Clone, PartialEq, Eq)]
struct Step<'a> {
    key: &'a str,
    indices: Vec<usize>,
}

fn parse_path(path: &str) -> Result<Vec<Step<'_>>, String> {
    if path.trim().is_empty() {
        return Err("the key is empty".to_owned());
    }
    path.split('.')
        .map(|part| {
            let (key, mut rest) = match part.find('[') {
                Some(i) => (part.get(..i).unwrap_or(""), part.get(i..).unwrap_or("")),
                None => (part, ""),
            };
            if key.is_empty() {
                return Err(format!("'{path}': an empty key between dots"));
            }
            let mut indices = Vec::new();
            while !rest.is_empty() {
                let close = rest
                    .find(']')
                    .filter(|_| rest.starts_with('['))
                    .ok_or_else(|| format!("'{path}': an index must be written [N]"))?;
                let n = rest
                    .get(1..close)
                    .and_then(|s| s.parse::<usize>().ok())
                    .ok_or_else(|| format!("'{path}': an index must be a number from 0"))?;
                indices.push(n);
                rest = rest.get(close + 1..).unwrap_or("");
            }
            Ok(Step { key, indices })
        })
        .collect()
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::String(_) => "a string",
        Value::Integer(_) => "an integer",
        Value::Float(_) => "a number",
        Value::Boolean(_) => "a boolean",
        Value::Datetime(_) => "a date",
        Value::Array(_) => "a list",
        Value::Table(_) => "a table",
    }
}

/// `new` in the shape of `old`: an integer where a float was is a float; a scalar where a
/// list of scalars was sets every entry (a per-tendon key set to one value for all).
fn conform(old: &Value, new: Value) -> Value {
    match (old, new) {
        (Value::Float(_), Value::Integer(i)) => Value::Float(i as f64),
        (Value::Array(items), new) if !matches!(new, Value::Array(_) | Value::Table(_)) => {
            Value::Array(items.iter().map(|o| conform(o, new.clone())).collect())
        }
        (_, new) => new,
    }
}

/// Sets the value at `path` in `tree` to `value`. The path must exist in `tree` (the error
/// says which part does not, see [`slot`]) and the value must be of the kind that is there.
pub fn set(tree: &mut Table, path: &str, value: Value) -> Result<(), String> {
    let slot = slot(tree, path)?;
    let old = slot.clone();
    let new = conform(&old, value);
    if std::mem::discriminant(&old) != std::mem::discriminant(&new) {
        return Err(format!(
            "'{path}' is {}, the sweep gives {}",
            kind(&old),
            kind(&new)
        ));
    }
    *slot = new;
    Ok(())
}

/// The value at `path` in `tree`: a key, a list entry, never a section. The error says which
/// part of the path is not in the tree (and lists the keys that are).
pub fn slot<'t>(tree: &'t mut Table, path: &str) -> Result<&'t mut Value, String> {
    let steps = parse_path(path)?;
    let mut table = tree;
    let last = steps.len().saturating_sub(1);
    for (n, step) in steps.iter().enumerate() {
        let known = || table_keys(table);
        let keys = known();
        let Some(mut slot) = table.get_mut(step.key) else {
            return Err(format!(
                "'{path}': no key '{}' here (keys: {keys})",
                step.key
            ));
        };
        for &i in &step.indices {
            let Value::Array(items) = slot else {
                return Err(format!("'{path}': '{}' is not a list", step.key));
            };
            let len = items.len();
            slot = items.get_mut(i).ok_or_else(|| {
                format!(
                    "'{path}': index {i} is past the end of '{}' ({len} entries)",
                    step.key
                )
            })?;
        }
        if n == last {
            if matches!(slot, Value::Table(_)) {
                return Err(format!("'{path}' is a section, not a value"));
            }
            return Ok(slot);
        }
        let Value::Table(next) = slot else {
            return Err(format!(
                "'{path}': '{}' is a value, not a section",
                step.key
            ));
        };
        table = next;
    }
    Err(format!("'{path}': the key is empty"))
}

fn table_keys(t: &Table) -> String {
    t.keys().map(String::as_str).collect::<Vec<_>>().join(", ")
}

/// Dotted paths of every integer leaf whose key is `seed` or ends in `_seed` (the plant's
/// noise generators), in the tree's order.
pub fn seed_keys(tree: &Table) -> Vec<String> {
    fn walk(prefix: &str, t: &Table, out: &mut Vec<String>) {
        for (k, v) in t {
            let path = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                Value::Table(sub) => walk(&path, sub, out),
                Value::Array(items) => {
                    for (i, item) in items.iter().enumerate() {
                        if let Value::Table(sub) = item {
                            walk(&format!("{path}[{i}]"), sub, out);
                        }
                    }
                }
                Value::Integer(_) if k == "seed" || k.ends_with("_seed") => out.push(path),
                _ => {}
            }
        }
    }
    let mut out = Vec::new();
    walk("", tree, &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tree() -> Table {
        "[a]\nx = 1.5\nn = 3\nlist = [1.0, 2.0, 3.0]\nseed = 4\n[[a.parts]]\ny = 2.0\nnoise_seed = 1\n"
            .parse()
            .unwrap()
    }

    #[test]
    fn sets_scalars_list_entries_and_whole_lists() {
        let mut t = tree();
        set(&mut t, "a.x", Value::Integer(2)).unwrap();
        assert_eq!(t["a"]["x"], Value::Float(2.0));
        set(&mut t, "a.list[1]", Value::Float(9.0)).unwrap();
        assert_eq!(t["a"]["list"][1], Value::Float(9.0));
        set(&mut t, "a.list", Value::Float(0.5)).unwrap();
        assert_eq!(t["a"]["list"], Value::Array(vec![Value::Float(0.5); 3]));
        set(&mut t, "a.parts[0].y", Value::Float(7.0)).unwrap();
        assert_eq!(t["a"]["parts"][0]["y"], Value::Float(7.0));
    }

    #[test]
    fn unknown_paths_and_wrong_kinds_are_refused_by_name() {
        let mut t = tree();
        let e = set(&mut t, "a.z", Value::Float(1.0)).unwrap_err();
        assert!(
            e.contains("no key 'z'") && e.contains("keys: list, n, parts, seed, x"),
            "{e}"
        );
        let e = set(&mut t, "b.x", Value::Float(1.0)).unwrap_err();
        assert!(e.contains("no key 'b'"), "{e}");
        let e = set(&mut t, "a.list[3]", Value::Float(1.0)).unwrap_err();
        assert!(
            e.contains("index 3 is past the end of 'list' (3 entries)"),
            "{e}"
        );
        let e = set(&mut t, "a.x", Value::String("fast".into())).unwrap_err();
        assert!(
            e.contains("'a.x' is a number, the sweep gives a string"),
            "{e}"
        );
        let e = set(&mut t, "a", Value::Float(1.0)).unwrap_err();
        assert!(e.contains("is a section"), "{e}");
        for bad in ["", "a..x", "a.list[x]", "a.list[1"] {
            assert!(set(&mut t, bad, Value::Float(1.0)).is_err(), "{bad}");
        }
        assert_eq!(t, tree(), "a refused change changes nothing");
    }

    #[test]
    fn seed_keys_are_found_in_sections_and_lists_of_tables() {
        assert_eq!(seed_keys(&tree()), vec!["a.parts[0].noise_seed", "a.seed"]);
    }
}
