//! `GET /openapi.json`: the OpenAPI 3.1 document of the REST API, derived
//! from the handlers' `#[utoipa::path]` attributes and the wire types'
//! `ToSchema`, so it cannot drift from what the server decodes and sends.
//! The few rules a derive cannot state (a sample needs slip or power, a
//! batch sample is never an anchor, the limits declared as constants) are
//! set here from the same constants the parsers use.

use std::collections::BTreeMap;

use utoipa::openapi::path::{Operation, Parameter, ParameterBuilder, ParameterIn, PathItem};
use utoipa::openapi::schema::{
    AdditionalProperties, AllOf, AnyOf, ArrayBuilder, ObjectBuilder, Schema, SchemaType, Type,
};
use utoipa::openapi::security::{Http, HttpAuthScheme, SecurityScheme};
use utoipa::openapi::{
    ContentBuilder, HeaderBuilder, OpenApi, Ref, RefOr, Required, ResponseBuilder,
};
use utoipa::{OpenApi as _, PartialSchema, ToSchema};

use super::body::IDEMPOTENCY_KEY;
use super::error::{PROBLEM_JSON, Problem};
use crate::domain::mission::SUPPORTED_FEATURES;
use crate::domain::names::KEY_PATTERN;
use crate::domain::query::MAX_POINT_COORDINATES;
use crate::domain::{MAX_BATCH, MAX_ROVER_LEN};
use crate::samples::{FIELD_RANGES, PITCH_RANGE, Sample};
use crate::service::MAX_QUERY_POINTS;

/// A problem answer, with the headers the server adds to that status
/// (`ApiError` on 401, 503 and 507, load shedding on 503).
fn problem_response(status: &str, description: &str) -> RefOr<utoipa::openapi::Response> {
    let mut response = ResponseBuilder::new().description(description).content(
        PROBLEM_JSON,
        ContentBuilder::new()
            .schema(Some(Ref::from_schema_name("Problem")))
            .build(),
    );
    let header = |what: &str| {
        HeaderBuilder::new()
            .schema(Some(String::schema()))
            .description(Some(what))
            .build()
    };
    match status {
        "401" => response = response.header("WWW-Authenticate", header("`Bearer`")),
        "503" | "507" => {
            response = response.header("Retry-After", header("Seconds to wait before a retry"));
        }
        _ => {}
    }
    response.build().into()
}

/// A set of problem answers an operation can give, for `responses(...)`.
macro_rules! problems {
    ($(#[$doc:meta])* $name:ident { $($status:literal => $description:literal),+ $(,)? }) => {
        $(#[$doc])*
        pub struct $name;

        impl utoipa::IntoResponses for $name {
            fn responses() -> BTreeMap<String, RefOr<utoipa::openapi::Response>> {
                [$(($status, $description)),+]
                    .into_iter()
                    .map(|(status, description)| (status.to_string(), problem_response(status, description)))
                    .collect()
            }
        }
    };
}

problems!(
    /// What any API operation can answer: it is behind tokens and the
    /// admission limits.
    Refusals {
        "400" => "Invalid input (a path segment, a query parameter or the body); nothing was stored",
        "401" => "No or unknown bearer token",
        "403" => "The token lacks the scope the operation needs",
        "404" => "No such domain, mission, index or path",
        "503" => "Overloaded (every request slot taken), the store cannot be reached, or the request took longer than the call timeout; nothing was written, retry after Retry-After",
    }
);
problems!(
    /// What an operation with a request body can answer besides.
    BodyRefusals {
        "413" => "The body, batch or query is over its limit",
        "415" => "The body is not one of the media types the operation takes",
        "507" => "Of an operation that writes: the store's disk is full; nothing was written, retry once space is freed",
    }
);
problems!(
    /// What a curve can answer besides: its grid is bounded.
    GridRefusals {
        "413" => "More curve points than a query takes",
    }
);
problems!(
    /// A state that does not allow the request.
    Conflicts {
        "409" => "Conflict: the name is taken, the model is not ready, or the idempotency key names another batch",
    }
);

problems!(
    /// A query that asked to be refused at a point no data surrounds.
    ExtrapolationRefusal {
        "422" => "With on_extrapolation = refuse: a point lies outside the target's samples and every source's data (field names it)",
    }
);

/// The `Idempotency-Key` header of the sample uploads.
pub struct IdempotencyKeyHeader;

impl utoipa::IntoParams for IdempotencyKeyHeader {
    fn into_params(_: impl Fn() -> Option<ParameterIn>) -> Vec<Parameter> {
        vec![
            ParameterBuilder::new()
                .name(IDEMPOTENCY_KEY)
                .parameter_in(ParameterIn::Header)
                .required(Required::False)
                .description(Some(format!(
                    "The client's name for this batch: a retry under it is acknowledged again, not stored twice, while the batch is among its owner's most recent {} keyed ones; another batch under a kept key is 409",
                    crate::domain::RECEIPTS_KEPT
                )))
                .schema(Some(Ref::from_schema_name("BatchKey")))
                .build(),
        ]
    }
}

/// Rules of a [`Sample`] the derive cannot state, per where it is sent.
#[derive(Clone, Copy)]
enum SampleUse {
    /// In a mission's batch: a measurement, labelled or not.
    Mission,
    /// In a domain's batch: a measurement of the domain the path names.
    Domain,
    /// A domain's anchor: `domain` and `anchor` are set by the server.
    Anchor,
}

fn sample_schema(kind: SampleUse) -> Schema {
    let RefOr::T(Schema::Object(mut object)) = Sample::schema() else {
        unreachable!("Sample derives an object schema");
    };
    let nullable = |t: Type| SchemaType::from_iter([t, Type::Null]);
    let rover = ObjectBuilder::new()
        .schema_type(nullable(Type::String))
        .max_length(Some(MAX_ROVER_LEN))
        .pattern(Some("^[^\\x00-\\x1f\\x7f-\\x9f]*$"))
        .description(Some("Rover that drove it; no control characters"));
    object.properties.insert("rover".into(), rover.into());
    let pitch = ObjectBuilder::new()
        .schema_type(Type::Number)
        .description(Some("Terrain pitch, degrees"));
    object.properties.insert("pitch_deg".into(), pitch.into());
    // Every number's plausible range, as intake checks it.
    for (name, range) in FIELD_RANGES {
        if let Some(RefOr::T(Schema::Object(field))) = object.properties.get_mut(name) {
            field.minimum = Some((*range.start()).into());
            field.maximum = Some((*range.end()).into());
        }
    }
    let domain = match kind {
        SampleUse::Mission => Some(
            ObjectBuilder::new()
                .schema_type(Type::String)
                .pattern(Some(format!("^$|{KEY_PATTERN}")))
                .description(Some(
                    "Surface label (a domain name); left out or empty: the mission id",
                )),
        ),
        // It would have to equal the path's name: the URL names it.
        SampleUse::Domain => None,
        SampleUse::Anchor => Some(ObjectBuilder::new().schema_type(Type::String).description(
            Some("Ignored: an anchor belongs to the domain it is put on"),
        )),
    };
    match domain {
        Some(domain) => object.properties.insert("domain".into(), domain.into()),
        None => object.properties.shift_remove("domain"),
    };
    if matches!(kind, SampleUse::Anchor) {
        object.description = Some(
            "An artificial anchor sample (method.md §1); at least one of slip and power_w.".into(),
        );
    } else {
        let never = ObjectBuilder::new()
            .schema_type(Type::Boolean)
            .enum_values(Some([false]))
            .description(Some("Always false here: anchors are put with the domain"));
        object.properties.insert("anchor".into(), never.into());
    }
    // At least one measurement, not null (Sample::value_error).
    let needs = |field: &str| {
        ObjectBuilder::new()
            .property(field, ObjectBuilder::new().schema_type(Type::Number))
            .required(field)
            .build()
    };
    let mut measured = AnyOf::new();
    measured.items = vec![needs("slip").into(), needs("power_w").into()];
    let mut all = AllOf::new();
    all.items = vec![
        Schema::Object(object).into(),
        Schema::AnyOf(measured).into(),
    ];
    Schema::AllOf(all)
}

/// A mission's batch: `{"samples": [...]}`.
pub struct MissionBatch;
/// A domain's batch: `{"samples": [...]}` without per-sample labels.
pub struct DomainBatch;
/// A domain's anchors.
pub struct Anchors;

fn batch_schema(kind: SampleUse) -> RefOr<Schema> {
    let samples = ArrayBuilder::new()
        .items(RefOr::T(sample_schema(kind)))
        .min_items(Some(1))
        .max_items(Some(MAX_BATCH));
    ObjectBuilder::new()
        .property("samples", samples)
        .required("samples")
        .additional_properties(Some(AdditionalProperties::FreeForm(false)))
        .description(Some(
            "All or nothing: one bad sample refuses the batch, naming it (samples[i].field).",
        ))
        .into()
}

impl PartialSchema for MissionBatch {
    fn schema() -> RefOr<Schema> {
        batch_schema(SampleUse::Mission)
    }
}
impl ToSchema for MissionBatch {}

impl PartialSchema for DomainBatch {
    fn schema() -> RefOr<Schema> {
        batch_schema(SampleUse::Domain)
    }
}
impl ToSchema for DomainBatch {}

impl PartialSchema for Anchors {
    fn schema() -> RefOr<Schema> {
        ArrayBuilder::new()
            .items(RefOr::T(sample_schema(SampleUse::Anchor)))
            .into()
    }
}
impl ToSchema for Anchors {}

/// Query points: `[[pitch_deg], ...]`, one value per mission feature.
pub struct QueryPointsSchema;

impl PartialSchema for QueryPointsSchema {
    fn schema() -> RefOr<Schema> {
        let pitch = ObjectBuilder::new()
            .schema_type(Type::Number)
            .minimum(Some(*PITCH_RANGE.start()))
            .maximum(Some(*PITCH_RANGE.end()));
        let point = ArrayBuilder::new()
            .items(pitch)
            .min_items(Some(1))
            .max_items(Some(SUPPORTED_FEATURES.len().min(MAX_POINT_COORDINATES)))
            .description(Some(
                "One value per mission feature, in its order: [pitch_deg, roll_deg?, roughness_m?]",
            ));
        ArrayBuilder::new()
            .items(point)
            .min_items(Some(1))
            .max_items(Some(MAX_QUERY_POINTS))
            .into()
    }
}
impl ToSchema for QueryPointsSchema {}

/// The parts no derive gives: the description, the bearer scheme.
#[derive(utoipa::OpenApi)]
#[openapi(
    info(
        title = "travd",
        description = "Traversability prediction by multi-source transfer GPR. gRPC package travd.v1 mirrors these resources one to one. Liveness (/healthz), readiness (/readyz) and Prometheus metrics (/metrics) are served on the separate operations port, without tokens. When tokens are configured every path here needs `Authorization: Bearer <token>` with the scope its `security` names: `read` (every GET, predict, risk, route, routes:compare, plan), `ingest:<mission>` (that mission's samples and telemetry; `admin` also may) or `admin` (everything). The dashboard (/ and /dashboard/*) and this page (/api) are open: they hold no data. Every answer carries `x-request-id` (the client's, 1-128 visible ASCII characters, or a generated one)."
    ),
    components(schemas(
        Problem,
        crate::domain::DomainName,
        crate::domain::MissionId,
        crate::domain::MapName,
        crate::domain::BatchKey,
        crate::samples::Index
    )),
    modifiers(&BearerScheme)
)]
struct Base;

struct BearerScheme;

impl utoipa::Modify for BearerScheme {
    fn modify(&self, api: &mut OpenApi) {
        let components = api.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(Http::new(HttpAuthScheme::Bearer)),
        );
    }
}

/// The request id every answer carries.
fn with_request_id(operation: &mut Operation) {
    for response in operation.responses.responses.values_mut() {
        if let RefOr::T(response) = response {
            response.headers.insert(
                crate::api::request_id::HEADER.into(),
                HeaderBuilder::new()
                    .schema(Some(String::schema()))
                    .description(Some("The request's id, as sent or generated"))
                    .build()
                    .into(),
            );
        }
    }
}

/// The document: the base merged with the routers' paths, every answer
/// carrying the request id header.
pub fn finish(paths: OpenApi) -> OpenApi {
    let mut api = Base::openapi();
    api.merge(paths);
    for item in api.paths.paths.values_mut() {
        for_each_operation(item, with_request_id);
    }
    api
}

fn for_each_operation(item: &mut PathItem, f: impl Fn(&mut Operation)) {
    for operation in [
        &mut item.get,
        &mut item.put,
        &mut item.post,
        &mut item.delete,
        &mut item.patch,
    ]
    .into_iter()
    .flatten()
    {
        f(operation);
    }
}

/// `/openapi.json` and the browsable page `/api` (Swagger UI, its assets
/// compiled in), both open: the contract holds no data, and the page sends
/// the token its user enters with the calls it tries.
pub fn routes<S: Clone + Send + Sync + 'static>(document: OpenApi) -> axum::Router<S> {
    let json = match document.to_json() {
        Ok(json) => json,
        Err(e) => {
            // The document is built from types, not input: this is a bug.
            tracing::error!(error = %e, "the OpenAPI document does not serialise");
            String::from("{}")
        }
    };
    let json = axum::body::Bytes::from(json);
    let router = axum::Router::new().route(
        "/openapi.json",
        axum::routing::get(move || {
            let json = json.clone();
            async move {
                (
                    [(axum::http::header::CONTENT_TYPE, "application/json")],
                    json,
                )
            }
        }),
    );
    #[cfg(feature = "api-page")]
    let router = router.merge(
        utoipa_swagger_ui::SwaggerUi::new("/api")
            .config(utoipa_swagger_ui::Config::from("/openapi.json")),
    );
    router
}

/// `sources` of a new mission: domain names, each once.
pub struct SourceList;

impl PartialSchema for SourceList {
    fn schema() -> RefOr<Schema> {
        ArrayBuilder::new()
            .items(Ref::from_schema_name("DomainName"))
            .min_items(Some(1))
            .unique_items(true)
            .into()
    }
}
// DomainName, which it refers to, is among the base document's components.
impl ToSchema for SourceList {}

/// `features` of a new mission: pitch first, then any of the others in
/// their order.
pub struct SupportedFeatures;

impl PartialSchema for SupportedFeatures {
    fn schema() -> RefOr<Schema> {
        // Exactly the lists the parser takes: pitch_deg, then any subset of
        // the others in their order.
        let (pitch, others) = SUPPORTED_FEATURES.split_first().expect("pitch is first");
        let lists: Vec<serde_json::Value> = (0..1usize << others.len())
            .map(|mask| {
                let mut list = vec![pitch.name()];
                list.extend(
                    others
                        .iter()
                        .enumerate()
                        .filter(|(i, _)| mask & (1 << i) != 0)
                        .map(|(_, f)| f.name()),
                );
                serde_json::json!(list)
            })
            .collect();
        // utoipa's array schema has no enum: the lists are the enum.
        ObjectBuilder::new()
            .schema_type(Type::Array)
            .enum_values(Some(lists))
            .description(Some(
                "pitch_deg first, then any of roll_deg and roughness_m in that order",
            ))
            .into()
    }
}
impl ToSchema for SupportedFeatures {}

/// One server-sent event of a mission's stream, as its `event` and `data`
/// fields: `ready` on connect (`{"mission"}`), `samples` (`{"kind",
/// "mission", "total"}`) when a batch is stored, `model` (`{"kind",
/// "mission", "index"}`) when a model is replaced, `deleted` (`{"kind",
/// "mission"}`, the last) when the mission is deleted, `resync` (`{}`) after
/// the client fell behind (it refetches everything).
pub struct MissionEventFrame;

impl PartialSchema for MissionEventFrame {
    fn schema() -> RefOr<Schema> {
        let event = ObjectBuilder::new()
            .schema_type(Type::String)
            .enum_values(Some(["ready", "samples", "model", "deleted", "resync"]));
        let data = ObjectBuilder::new()
            .schema_type(Type::String)
            .description(Some("A JSON object: see the event's description"));
        ObjectBuilder::new()
            .property("event", event)
            .property("data", data)
            .required("event")
            .required("data")
            .into()
    }
}
impl ToSchema for MissionEventFrame {}
