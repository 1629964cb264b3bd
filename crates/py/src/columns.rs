//! JSON records as typed columns, one column per field, one entry per record.
//!
//! Nested objects are flattened with dotted names (`translation.x`). Each column's type is
//! the narrowest that holds every record's value:
//!
//! - [`Column::Float`]: numbers (integers included); `NaN` where a record lacks the field or
//!   has `null`;
//! - [`Column::Bool`] and [`Column::Str`]: booleans or strings in every record;
//! - [`Column::Rows`]: arrays of the same length `k >= 1` of numbers in every record;
//! - [`Column::Object`]: anything else (arrays of objects, ragged arrays, mixed types, a bool
//!   or string some records lack), as each record's JSON value, `null` where missing.

use std::collections::HashMap;

use serde_json::Value;

/// One field of every record.
#[derive(Debug, Clone, PartialEq)]
pub enum Column {
    /// Numbers, `NaN` where missing or `null`: a float64 column of shape (M,).
    Float(Vec<f64>),
    /// `width` numbers per record, row-major: a float64 column of shape (M, width).
    Rows {
        /// Numbers per record (at least 1).
        width: usize,
        /// `M * width` values.
        data: Vec<f64>,
    },
    /// Booleans.
    Bool(Vec<bool>),
    /// Strings.
    Str(Vec<String>),
    /// Any JSON value, `null` where missing.
    Object(Vec<Value>),
}

/// Name of the column of a record that is not a JSON object.
pub const VALUE: &str = "value";

fn flatten<'a>(name: String, value: &'a Value, out: &mut Vec<(String, &'a Value)>) {
    match value {
        Value::Object(map) if !map.is_empty() => {
            for (key, item) in map {
                flatten(format!("{name}.{key}"), item, out);
            }
        }
        _ => out.push((name, value)),
    }
}

/// The fields of one record, flattened, in the record's order.
fn fields<'a>(record: &'a Value, out: &mut Vec<(String, &'a Value)>) {
    match record {
        Value::Object(map) => {
            for (key, item) in map {
                flatten(key.clone(), item, out);
            }
        }
        _ => out.push((VALUE.to_owned(), record)),
    }
}

fn number_rows(cells: &[Option<&Value>]) -> Option<Column> {
    let width = cells.first().copied().flatten()?.as_array()?.len();
    if width == 0 {
        return None;
    }
    let mut data = Vec::with_capacity(cells.len() * width);
    for cell in cells {
        let items = cell.and_then(Value::as_array)?;
        if items.len() != width {
            return None;
        }
        for item in items {
            data.push(item.as_f64()?);
        }
    }
    Some(Column::Rows { width, data })
}

/// The column of `cells` (one per record, `None` where the record lacks the field).
fn classify(cells: &[Option<&Value>]) -> Column {
    let numbers = cells.iter().flatten().all(|v| v.is_number() || v.is_null());
    if numbers {
        return Column::Float(
            cells
                .iter()
                .map(|c| c.and_then(Value::as_f64).unwrap_or(f64::NAN))
                .collect(),
        );
    }
    if let Some(flags) = cells
        .iter()
        .map(|c| c.and_then(Value::as_bool))
        .collect::<Option<Vec<bool>>>()
    {
        return Column::Bool(flags);
    }
    if let Some(texts) = cells
        .iter()
        .map(|c| c.and_then(Value::as_str).map(str::to_owned))
        .collect::<Option<Vec<String>>>()
    {
        return Column::Str(texts);
    }
    if let Some(rows) = number_rows(cells) {
        return rows;
    }
    Column::Object(
        cells
            .iter()
            .map(|c| c.cloned().unwrap_or(Value::Null))
            .collect(),
    )
}

/// The columns of `records`, named by field, in the order the fields first appear.
pub fn columns(records: &[Value]) -> Vec<(String, Column)> {
    let count = records.len();
    let mut names: Vec<String> = Vec::new();
    let mut index: HashMap<String, usize> = HashMap::new();
    let mut cells: Vec<Vec<Option<&Value>>> = Vec::new();
    let mut scratch = Vec::new();
    for (row, record) in records.iter().enumerate() {
        scratch.clear();
        fields(record, &mut scratch);
        for (name, value) in scratch.drain(..) {
            let column = match index.get(&name) {
                Some(&j) => j,
                None => {
                    index.insert(name.clone(), names.len());
                    names.push(name);
                    cells.push(vec![None; count]);
                    names.len() - 1
                }
            };
            if let Some(cell) = cells.get_mut(column).and_then(|c| c.get_mut(row)) {
                *cell = Some(value);
            }
        }
    }
    names
        .into_iter()
        .zip(cells.iter().map(|c| classify(c)))
        .collect()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing, clippy::panic)]

    use serde_json::json;

    use super::*;

    fn get<'a>(cols: &'a [(String, Column)], name: &str) -> &'a Column {
        &cols.iter().find(|(n, _)| n == name).unwrap().1
    }

    #[test]
    fn each_field_gets_the_narrowest_column() {
        let records = [
            json!({"a": 1.5, "n": 3, "ok": true, "s": "x", "v": [1, 2.5], "t": {"sec": 1, "nsec": 5}, "wall_s": 0.25}),
            json!({"a": -2.0, "n": 4, "ok": false, "s": "yz", "v": [3, 4], "t": {"sec": 2, "nsec": 0}}),
        ];
        let cols = columns(&records);
        let names: Vec<&str> = cols.iter().map(|(n, _)| n.as_str()).collect();
        for name in ["a", "n", "ok", "s", "v", "t.sec", "t.nsec", "wall_s"] {
            assert!(names.contains(&name), "{name} in {names:?}");
        }
        assert_eq!(get(&cols, "a"), &Column::Float(vec![1.5, -2.0]));
        assert_eq!(get(&cols, "n"), &Column::Float(vec![3.0, 4.0]));
        assert_eq!(get(&cols, "ok"), &Column::Bool(vec![true, false]));
        assert_eq!(get(&cols, "s"), &Column::Str(vec!["x".into(), "yz".into()]));
        assert_eq!(
            get(&cols, "v"),
            &Column::Rows {
                width: 2,
                data: vec![1.0, 2.5, 3.0, 4.0]
            }
        );
        assert_eq!(get(&cols, "t.sec"), &Column::Float(vec![1.0, 2.0]));
        // A number some records lack is NaN there.
        let Column::Float(w) = get(&cols, "wall_s") else {
            panic!("wall_s is not a float column")
        };
        assert_eq!(w[0], 0.25);
        assert!(w[1].is_nan());
    }

    #[test]
    fn irregular_fields_fall_back_to_json_values() {
        let records = [
            json!({"v": [1, 2], "e": [{"id": "a"}], "m": "x", "b": true, "z": []}),
            json!({"v": [1, 2, 3], "e": [], "m": 2, "z": []}),
        ];
        let cols = columns(&records);
        assert_eq!(
            get(&cols, "v"),
            &Column::Object(vec![json!([1, 2]), json!([1, 2, 3])])
        );
        assert_eq!(
            get(&cols, "e"),
            &Column::Object(vec![json!([{"id": "a"}]), json!([])])
        );
        assert_eq!(get(&cols, "m"), &Column::Object(vec![json!("x"), json!(2)]));
        // A boolean one record lacks, and arrays that are always empty.
        assert_eq!(
            get(&cols, "b"),
            &Column::Object(vec![json!(true), Value::Null])
        );
        assert_eq!(get(&cols, "z"), &Column::Object(vec![json!([]), json!([])]));
    }

    #[test]
    fn records_that_are_not_objects_are_one_column() {
        let cols = columns(&[json!(1), json!(2)]);
        assert_eq!(
            cols,
            vec![(VALUE.to_owned(), Column::Float(vec![1.0, 2.0]))]
        );
        assert!(columns(&[]).is_empty());
    }
}
