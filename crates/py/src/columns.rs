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

/// Calls `f(name, value)` for each field of `record`, nested objects flattened (`a.b`), in
/// the record's order. `name` is one buffer reused for every field.
fn visit<'a>(record: &'a Value, name: &mut String, f: &mut impl FnMut(&str, &'a Value)) {
    fn walk<'a>(name: &mut String, value: &'a Value, f: &mut impl FnMut(&str, &'a Value)) {
        match value {
            Value::Object(map) if !map.is_empty() => {
                let len = name.len();
                for (key, item) in map {
                    name.truncate(len);
                    name.push('.');
                    name.push_str(key);
                    walk(name, item, f);
                }
                name.truncate(len);
            }
            _ => f(name, value),
        }
    }
    match record {
        Value::Object(map) => {
            for (key, item) in map {
                name.clear();
                name.push_str(key);
                walk(name, item, f);
            }
        }
        _ => f(VALUE, record),
    }
}

/// [`visit`] with the values mutable, so that they can be moved out.
fn visit_mut(record: &mut Value, name: &mut String, f: &mut impl FnMut(&str, &mut Value)) {
    fn walk(name: &mut String, value: &mut Value, f: &mut impl FnMut(&str, &mut Value)) {
        match value {
            Value::Object(map) if !map.is_empty() => {
                let len = name.len();
                for (key, item) in map.iter_mut() {
                    name.truncate(len);
                    name.push('.');
                    name.push_str(key);
                    walk(name, item, f);
                }
                name.truncate(len);
            }
            _ => f(name, value),
        }
    }
    match record {
        Value::Object(map) => {
            for (key, item) in map.iter_mut() {
                name.clear();
                name.push_str(key);
                walk(name, item, f);
            }
        }
        _ => f(VALUE, record),
    }
}

/// What the values of one field seen so far allow.
#[derive(Debug, Clone, Copy)]
struct Seen {
    /// Records that have the field.
    rows: usize,
    /// The last record that had it (a field counts once per record).
    last: usize,
    /// Every value is a number or null.
    float: bool,
    /// Every value is a boolean.
    boolean: bool,
    /// Every value is a string.
    string: bool,
    /// Every value is an array of this many (>= 1) numbers.
    width: Option<usize>,
}

fn number_array_len(value: &Value) -> Option<usize> {
    let items = value.as_array()?;
    (!items.is_empty() && items.iter().all(Value::is_number)).then_some(items.len())
}

impl Seen {
    fn new(row: usize, value: &Value) -> Self {
        Self {
            rows: 1,
            last: row,
            float: value.is_number() || value.is_null(),
            boolean: value.is_boolean(),
            string: value.is_string(),
            width: number_array_len(value),
        }
    }

    fn update(&mut self, row: usize, value: &Value) {
        if row != self.last {
            self.rows += 1;
            self.last = row;
        }
        self.float &= value.is_number() || value.is_null();
        self.boolean &= value.is_boolean();
        self.string &= value.is_string();
        if self.width.is_some() && number_array_len(value) != self.width {
            self.width = None;
        }
    }

    /// The column for `count` records, with its entries at their defaults.
    fn column(&self, count: usize) -> Column {
        let all = self.rows == count;
        match (self.float, self.width) {
            (true, _) => Column::Float(vec![f64::NAN; count]),
            _ if all && self.boolean => Column::Bool(vec![false; count]),
            _ if all && self.string => Column::Str(vec![String::new(); count]),
            (_, Some(width)) if all => Column::Rows {
                width,
                data: vec![0.0; count * width],
            },
            _ => Column::Object(vec![Value::Null; count]),
        }
    }
}

impl Column {
    /// Stores `value` (moved out, `null` left behind) as entry `row`. `value` is of the kind
    /// the column was chosen for.
    fn set(&mut self, row: usize, value: &mut Value) {
        match self {
            Self::Float(v) => {
                if let (Some(slot), Some(x)) = (v.get_mut(row), value.as_f64()) {
                    *slot = x;
                }
            }
            Self::Bool(v) => {
                if let (Some(slot), Some(b)) = (v.get_mut(row), value.as_bool()) {
                    *slot = b;
                }
            }
            Self::Str(v) => {
                if let (Some(slot), Value::String(s)) = (v.get_mut(row), value) {
                    *slot = std::mem::take(s);
                }
            }
            Self::Rows { width, data } => {
                let slots = data.get_mut(row * *width..(row + 1) * *width);
                if let (Some(slots), Some(items)) = (slots, value.as_array()) {
                    for (slot, item) in slots.iter_mut().zip(items) {
                        *slot = item.as_f64().unwrap_or(f64::NAN);
                    }
                }
            }
            Self::Object(v) => {
                if let Some(slot) = v.get_mut(row) {
                    *slot = value.take();
                }
            }
        }
    }
}

/// The columns of `records`, named by field, in the order the fields first appear. The
/// records are consumed: strings and JSON values move into the columns.
pub fn columns(mut records: Vec<Value>) -> Vec<(String, Column)> {
    let count = records.len();
    let mut names: Vec<String> = Vec::new();
    let mut index: HashMap<String, usize> = HashMap::new();
    let mut seen: Vec<Seen> = Vec::new();
    let mut name = String::new();
    for (row, record) in records.iter().enumerate() {
        visit(
            record,
            &mut name,
            &mut |field, value| match index.get(field) {
                Some(&j) => {
                    if let Some(s) = seen.get_mut(j) {
                        s.update(row, value);
                    }
                }
                None => {
                    index.insert(field.to_owned(), names.len());
                    names.push(field.to_owned());
                    seen.push(Seen::new(row, value));
                }
            },
        );
    }
    let mut columns: Vec<Column> = seen.iter().map(|s| s.column(count)).collect();
    for (row, record) in records.iter_mut().enumerate() {
        visit_mut(record, &mut name, &mut |field, value| {
            if let Some(c) = index.get(field).and_then(|&j| columns.get_mut(j)) {
                c.set(row, value);
            }
        });
    }
    names.into_iter().zip(columns).collect()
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
        let cols = columns(records.to_vec());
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
        let cols = columns(records.to_vec());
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
        let cols = columns(vec![json!(1), json!(2)]);
        assert_eq!(
            cols,
            vec![(VALUE.to_owned(), Column::Float(vec![1.0, 2.0]))]
        );
        assert!(columns(Vec::new()).is_empty());
    }
}
