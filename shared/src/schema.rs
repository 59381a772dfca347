//! OpenAPI schemas of the fields whose JSON form differs from their Rust type (see
//! `extended_f64`), for the `ToSchema` derives of `service`.

use utoipa::openapi::schema::{ObjectBuilder, OneOfBuilder, Schema, SchemaType, Type};

/// `y = kappa b`: a non-negative number, or the string `"inf"` (an impermeable shell).
pub fn y() -> Schema {
    OneOfBuilder::new()
        .item(
            ObjectBuilder::new()
                .schema_type(SchemaType::new(Type::Number))
                .minimum(Some(0.0)),
        )
        .item(
            ObjectBuilder::new()
                .schema_type(SchemaType::new(Type::String))
                .enum_values(Some(["inf"])),
        )
        .description(Some(
            "y = kappa b: the outer radius over the shell's penetration depth 1/kappa \
             (Brinkman), a number >= 0 or \"inf\" for an impermeable shell",
        ))
        .into()
}

/// The status of a batch.
pub fn batch_status() -> Schema {
    ObjectBuilder::new()
        .schema_type(SchemaType::new(Type::String))
        .enum_values(Some(["pending", "leased", "done", "failed", "canceled"]))
        .description(Some("`pending`, `leased`, `done`, `failed` or `canceled`"))
        .into()
}

/// How a lease ended (`null` while it holds).
pub fn lease_outcome() -> Schema {
    ObjectBuilder::new()
        .schema_type(SchemaType::from_iter([Type::String, Type::Null]))
        .enum_values(Some([
            Some("merged"),
            Some("released"),
            Some("failed"),
            Some("expired"),
            Some("canceled"),
            None,
        ]))
        .description(Some(
            "`merged`, `released`, `failed`, `expired` or `canceled`; `null` while the lease holds",
        ))
        .into()
}
