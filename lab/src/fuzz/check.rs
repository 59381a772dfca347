//! Whether an answer matches its documented schema.

use serde_json::Value;

/// Whether `value` matches `schema` (types, required and closed properties, items, enums);
/// the first mismatch found.
pub(super) fn check(doc: &Value, schema: &Value, value: &Value, at: &str) -> Result<(), String> {
    let s = match schema["$ref"]
        .as_str()
        .and_then(|r| r.strip_prefix("#/components/schemas/"))
    {
        Some(name) => &doc["components"]["schemas"][name],
        None => schema,
    };
    if let Some(c) = s.get("const") {
        return if c == value {
            Ok(())
        } else {
            Err(format!("{at}: {value} is not {c}"))
        };
    }
    if let Some(alts) = s["oneOf"].as_array() {
        return if alts.iter().any(|a| check(doc, a, value, at).is_ok()) {
            Ok(())
        } else {
            Err(format!("{at}: {value} matches no alternative"))
        };
    }
    if let Some(e) = s["enum"].as_array()
        && !e.contains(value)
    {
        return Err(format!("{at}: {value} is not one of {e:?}"));
    }
    let ok = match s["type"].as_str() {
        None => true,
        Some("integer") => value.is_i64() || value.is_u64(),
        Some("number") => value.is_number(),
        Some("string") => value.is_string(),
        Some("boolean") => value.is_boolean(),
        Some("null") => value.is_null(),
        Some("array") => {
            for (i, v) in value.as_array().into_iter().flatten().enumerate() {
                check(doc, &s["items"], v, &format!("{at}[{i}]"))?;
            }
            value.is_array()
        }
        Some(_) => {
            let Some(obj) = value.as_object() else {
                return Err(format!("{at}: {value} is not an object"));
            };
            for r in s["required"]
                .as_array()
                .into_iter()
                .flatten()
                .filter_map(|r| r.as_str())
            {
                if !obj.contains_key(r) {
                    return Err(format!("{at}: required {r} missing"));
                }
            }
            for (k, v) in obj {
                match s["properties"].get(k) {
                    Some(sub) => check(doc, sub, v, &format!("{at}.{k}"))?,
                    None if s["additionalProperties"] == false => {
                        return Err(format!("{at}: undocumented property {k}"));
                    }
                    None => {}
                }
            }
            true
        }
    };
    if ok {
        Ok(())
    } else {
        Err(format!("{at}: {value} is not of type {}", s["type"]))
    }
}
