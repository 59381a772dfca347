//! The atlas's answers: `GET /v1/estimate` (one state point) and `POST /v1/estimates` (up to
//! 10 000 at once, for fits that call it many times).

use axum::extract::State;
use axum::response::{IntoResponse, Response};
use csm_atlas::{Atlas, AtlasError};
use csm_shared::service::{
    ApiErrorBody, AtlasEstimate, ErrorCode, EstimateList, EstimateRequest, MAX_ESTIMATE_POINTS,
};

use super::error::ApiError;
use super::extract::{ApiJson, Params, number, params};
use super::state::AppState;
use crate::job::request::{check_gamma, check_y, target_value};

/// The atlas this server answers from: the configured one, else the embedded atlas of record.
pub(crate) fn atlas_of(s: &AppState) -> Result<&Atlas, ApiError> {
    match &s.config.atlas {
        Some(a) => Ok(a),
        None => Atlas::embedded().map_err(|e| ApiError::Internal(e.to_string())),
    }
}

/// One point, checked like a job request's particle, then asked of the atlas; `at` prefixes
/// the field names (`points[3].`).
fn one(
    atlas: &Atlas,
    gamma: f64,
    y: f64,
    phi: f64,
    target: Option<f64>,
    at: &str,
) -> Result<AtlasEstimate, ApiError> {
    let named = |e: crate::job::Invalid| ApiError::invalid(format!("{at}{}", e.field), e.message);
    check_gamma(gamma).map_err(named)?;
    check_y(y).map_err(named)?;
    if !phi.is_finite() {
        return Err(ApiError::invalid(
            format!("{at}phi"),
            "phi must be a finite number",
        ));
    }
    atlas.estimate(gamma, y, phi, target).map_err(|e| match e {
        AtlasError::OutOfRange { name, .. } => {
            ApiError::invalid(format!("{at}{name}"), e.to_string())
        }
        AtlasError::Invalid(m) => ApiError::Internal(m),
    })
}

fn check_target(target: Option<f64>) -> Result<Option<f64>, ApiError> {
    Ok(target.map(|t| target_value("target", t)).transpose()?)
}

/// The atlas's estimate at one state point.
///
/// Interpolated from the atlas of precise values (docs/atlas.md): per coefficient the value,
/// its total error (the nodes' errors carried through the weights, and the interpolation
/// error measured by leaving nodes out), the nodes used; with `target`, whether a job is
/// needed. Beyond the densest nodes (`atlas.phi_max`, up to `atlas.extrapolates_to`) the
/// answer is an extrapolation in phi of Dt, Dr and eta_inf with its own error
/// (`extrapolated`), a preview that always calls for a job. Costs microseconds; nothing is stored.
#[utoipa::path(get, path = "/v1/estimate", operation_id = "estimate", tag = "jobs", security(("clientToken" = [])),
    params(
        ("gamma" = f64, Query, description = "gamma = a/b in [0, 1].", minimum = 0, maximum = 1),
        ("y" = String, Query, description = "y = kappa b: a number >= 0, or inf for an impermeable shell."),
        ("phi" = f64, Query, description = "Volume fraction at the outer radius b, in [0, atlas.extrapolates_to]: interpolated up to `atlas.phi_max`, extrapolated beyond.", minimum = 0),
        ("target" = Option<f64>, Query, description = "Relative total error a job would be run for: sets `job_needed` and each coefficient's `met`.")),
    responses(
        (status = 200, description = "The estimate.", body = AtlasEstimate),
        (status = 400, description = "A parameter is missing, repeated or unknown.", body = ApiErrorBody),
        (status = 401, description = "Missing or wrong client token.", body = ApiErrorBody),
        (status = 422, description = "A parameter is not a number or outside the atlas; `field` names it.", body = ApiErrorBody)))]
pub(crate) async fn estimate(State(s): State<AppState>, q: Params) -> Result<Response, ApiError> {
    let map = params(q, &["gamma", "y", "phi", "target"])?;
    let required = |name: &str| {
        number(&map, name)?.ok_or_else(|| ApiError::BadRequest {
            code: ErrorCode::MissingField,
            field: Some(name.into()),
            message: format!("{name} is required"),
        })
    };
    let (gamma, y, phi) = (required("gamma")?, required("y")?, required("phi")?);
    let target = check_target(number(&map, "target")?)?;
    let e = one(atlas_of(&s)?, gamma, y, phi, target, "")?;
    Ok(axum::Json(e).into_response())
}

/// The atlas's estimates at many state points.
///
/// The same answer as `GET /v1/estimate` for each of up to 10 000 points, in their order;
/// a point outside the atlas fails the request, naming it (`points[i].phi`).
#[utoipa::path(post, path = "/v1/estimates", operation_id = "estimates", tag = "jobs", security(("clientToken" = [])),
    request_body(content = EstimateRequest, description = "The state points and an optional target.",
        example = json!({"points": [{"gamma": 0.9, "y": 10, "phi": 0.1}, {"gamma": 0.9, "y": 10, "phi": 0.2}], "target": 0.02})),
    responses(
        (status = 200, description = "The estimates, in the order of the points.", body = EstimateList),
        (status = 400, description = "Malformed body, unknown field, or a value of the wrong type.", body = ApiErrorBody),
        (status = 401, description = "Missing or wrong client token.", body = ApiErrorBody),
        (status = 413, description = "Body larger than 1 MiB.", body = ApiErrorBody),
        (status = 422, description = "Too many points, or a point outside the atlas; `field` names it.", body = ApiErrorBody)))]
pub(crate) async fn estimates(
    State(s): State<AppState>,
    body: Result<ApiJson<EstimateRequest>, ApiError>,
) -> Result<Response, ApiError> {
    let ApiJson(req) = body?;
    if req.points.len() > MAX_ESTIMATE_POINTS {
        return Err(ApiError::invalid(
            "points",
            format!(
                "at most {MAX_ESTIMATE_POINTS} points per request, got {}",
                req.points.len()
            ),
        ));
    }
    let target = check_target(req.target)?;
    let atlas = atlas_of(&s)?;
    let estimates = req
        .points
        .iter()
        .enumerate()
        .map(|(i, p)| one(atlas, p.gamma, p.y, p.phi, target, &format!("points[{i}].")))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(axum::Json(EstimateList { estimates }).into_response())
}
