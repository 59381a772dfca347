//! The OpenAPI document as the fuzzer reads it: its operations, and its nullable types
//! rewritten into the one form of alternatives the generator and checker read.

use serde_json::{Map, Value, json};

/// One operation of the document.
pub(super) struct Op {
    pub(super) id: String,
    pub(super) method: String,
    pub(super) path: String,
    pub(super) params: Vec<Value>,
    pub(super) body: Option<Value>,
    pub(super) responses: Map<String, Value>,
    /// `clientToken`, `workerToken`, or none.
    pub(super) security: Option<String>,
}

pub(super) fn operations(doc: &Value) -> Vec<Op> {
    let mut ops = Vec::new();
    for (path, item) in doc["paths"].as_object().into_iter().flatten() {
        for (method, op) in item.as_object().into_iter().flatten() {
            let security = op["security"]
                .as_array()
                .and_then(|s| s.first())
                .and_then(|s| s.as_object())
                .and_then(|s| s.keys().next().cloned());
            ops.push(Op {
                id: op["operationId"].as_str().unwrap_or(path).to_string(),
                method: method.to_uppercase(),
                path: path.clone(),
                params: op["parameters"].as_array().cloned().unwrap_or_default(),
                body: op["requestBody"]["content"]["application/json"]["schema"]
                    .as_object()
                    .map(|_| op["requestBody"]["content"]["application/json"]["schema"].clone()),
                responses: op["responses"].as_object().cloned().unwrap_or_default(),
                security,
            });
        }
    }
    ops
}

/// Rewrites OpenAPI 3.1's nullable form `"type": [T, "null"]` as `oneOf: [{type: T, ...},
/// {type: null}]`, the one form of alternatives the generator and checker read.
pub(super) fn nullable_as_one_of(v: &mut Value) {
    match v {
        Value::Object(map) => {
            if let Some(Value::Array(types)) = map.get("type").cloned() {
                let mut single = map.clone();
                single.remove("description");
                let mut alts: Vec<Value> = Vec::new();
                for t in types {
                    if t == "null" {
                        alts.push(json!({ "type": "null" }));
                    } else {
                        single.insert("type".into(), t);
                        alts.push(Value::Object(single.clone()));
                    }
                }
                map.retain(|k, _| k == "description");
                map.insert("oneOf".into(), Value::Array(alts));
            }
            map.values_mut().for_each(nullable_as_one_of);
        }
        Value::Array(items) => items.iter_mut().for_each(nullable_as_one_of),
        _ => {}
    }
}
