//! Values generated from (a subset of) JSON Schema: valid ones, boundaries included, and the
//! mistyped or out-of-range ones of the mutations.

use rand::Rng;
use rand::rngs::StdRng;
use serde_json::{Map, Value, json};

/// Generates values from (a subset of) JSON Schema, as the document uses it.
pub(super) struct Gen<'a> {
    pub(super) doc: &'a Value,
    pub(super) rng: StdRng,
}

impl Gen<'_> {
    pub(super) fn resolve<'s>(&'s self, schema: &'s Value) -> &'s Value {
        match schema["$ref"]
            .as_str()
            .and_then(|r| r.strip_prefix("#/components/schemas/"))
        {
            Some(name) => &self.doc["components"]["schemas"][name],
            None => schema,
        }
    }

    fn string(&mut self, min: usize, max: usize) -> String {
        let len = if self.rng.random_bool(0.5) {
            self.rng.random_range(min..=min.max(max.min(12)))
        } else {
            self.rng.random_range(min..=max.min(300))
        };
        const ODD: [char; 8] = ['\'', '"', '\\', '%', '\u{0}', 'é', '😀', ';'];
        (0..len)
            .map(|_| {
                if self.rng.random_bool(0.1) {
                    ODD[self.rng.random_range(0..ODD.len())]
                } else {
                    self.rng.random_range('a'..='z')
                }
            })
            .collect()
    }

    fn integer(&mut self, s: &Value) -> Value {
        let min = s["minimum"].as_i64().unwrap_or(-1000);
        let max_u = s["maximum"].as_u64();
        let max = s["maximum"]
            .as_i64()
            .unwrap_or(if max_u.is_some() { i64::MAX } else { 1000 });
        match self.rng.random_range(0..6) {
            0 => json!(min),
            1 => max_u.map_or(json!(max), |m| json!(m)),
            // Small values are the ones the cross-field checks accept.
            2 | 3 => json!(min.saturating_add(self.rng.random_range(0..8)).min(max)),
            _ => json!(self.rng.random_range(min..=max)),
        }
    }

    fn number(&mut self, s: &Value) -> Value {
        let exclusive = s["exclusiveMinimum"].as_f64();
        let min = s["minimum"].as_f64().or(exclusive).unwrap_or(-1e6);
        let max = s["maximum"].as_f64().unwrap_or(1e6);
        let v = match self.rng.random_range(0..5) {
            0 if exclusive.is_none() => min,
            1 => max,
            _ => self.rng.random_range(min..=max),
        };
        let v = if exclusive == Some(v) {
            (v + max) / 2.0
        } else {
            v
        };
        json!(v)
    }

    /// A value valid against `schema`.
    pub(super) fn valid(&mut self, schema: &Value, depth: usize) -> Value {
        let s = self.resolve(schema).clone();
        if let Some(c) = s.get("const") {
            return c.clone();
        }
        if let Some(e) = s["enum"].as_array() {
            return e[self.rng.random_range(0..e.len())].clone();
        }
        if let Some(alts) = s["oneOf"].as_array() {
            let pick = alts[self.rng.random_range(0..alts.len())].clone();
            return self.valid(&pick, depth);
        }
        match s["type"].as_str().unwrap_or("object") {
            "integer" => self.integer(&s),
            "number" => self.number(&s),
            "boolean" => json!(self.rng.random_bool(0.5)),
            "null" => Value::Null,
            "string" => {
                let min = s["minLength"].as_u64().unwrap_or(0) as usize;
                let max = s["maxLength"].as_u64().unwrap_or(40) as usize;
                json!(self.string(min, max))
            }
            "array" => {
                let min = s["minItems"].as_u64().unwrap_or(0) as usize;
                let max = (s["maxItems"].as_u64().unwrap_or(4) as usize).min(if depth > 2 {
                    min.max(1)
                } else {
                    6
                });
                let n = if self.rng.random_bool(0.6) {
                    min.max(1).min(max)
                } else {
                    self.rng.random_range(min..=max.max(min))
                };
                Value::Array((0..n).map(|_| self.valid(&s["items"], depth + 1)).collect())
            }
            _ => {
                let required: Vec<&str> = s["required"]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .filter_map(|v| v.as_str())
                    .collect();
                let mut out = Map::new();
                for (k, sub) in s["properties"].as_object().into_iter().flatten() {
                    if required.contains(&k.as_str()) || self.rng.random_bool(0.5) {
                        out.insert(k.clone(), self.valid(sub, depth + 1));
                    }
                }
                Value::Object(out)
            }
        }
    }

    /// A value of the wrong type for `schema`.
    pub(super) fn wrong_type(&mut self, schema: &Value) -> Value {
        let s = self.resolve(schema);
        let t = s["type"]
            .as_str()
            .unwrap_or(if s.get("oneOf").is_some() {
                "number"
            } else {
                "object"
            })
            .to_string();
        let choices: Vec<Value> = [
            json!("text"),
            json!(1.5),
            json!(true),
            json!([1, 2]),
            json!({ "a": 1 }),
            json!(-7),
        ]
        .into_iter()
        .filter(|v| match t.as_str() {
            "integer" => !v.is_i64(),
            "number" => !v.is_number(),
            "string" => !v.is_string(),
            "boolean" => !v.is_boolean(),
            "array" => !v.is_array(),
            _ => !v.is_object(),
        })
        .collect();
        choices[self.rng.random_range(0..choices.len())].clone()
    }

    /// A number just outside `schema`'s range, if it has one.
    pub(super) fn out_of_range(&mut self, schema: &Value) -> Option<Value> {
        let s = self.resolve(schema);
        let mut options = Vec::new();
        if let Some(m) = s["minimum"].as_f64() {
            options.push(if s["type"] == "integer" {
                json!(m as i64 - 1)
            } else {
                json!(m - 1e-9 - m.abs() * 1e-9)
            });
        }
        if let Some(m) = s["exclusiveMinimum"].as_f64() {
            options.push(json!(m));
        }
        if let Some(m) = s["maximum"].as_f64() {
            options.push(
                if s["maximum"].is_u64() && s["maximum"].as_u64() == Some(u64::MAX) {
                    Value::from(u64::MAX)
                } else if s["type"] == "integer" {
                    json!(m as i64 + 1)
                } else {
                    json!(m * (1.0 + 1e-9) + 1e-9)
                },
            );
        }
        if let Some(m) = s["maxLength"].as_u64() {
            options.push(json!("x".repeat(m as usize + 1)));
        }
        if let Some(m) = s["minLength"].as_u64().filter(|m| *m > 0) {
            options.push(json!("x".repeat(m as usize - 1)));
        }
        // u64::MAX is in range for an integer with that maximum: not a mutation.
        options.retain(|v| v.as_u64() != Some(u64::MAX));
        (!options.is_empty()).then(|| options[self.rng.random_range(0..options.len())].clone())
    }
}
