//! Access control shared by both transports: API tokens with scopes, kept
//! as SHA-256 hashes. `admin` may do anything; `read` may query (every GET,
//! predict, risk, route, curve, and their gRPC twins); `ingest:<mission>` may add
//! samples to that mission only. With no token configured, every request is
//! allowed, and the service binds loopback only (see `app`).

use std::collections::HashMap;

use serde::Deserialize;
use sha2::{Digest, Sha256};

/// A token as the config file lists it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TokenConfig {
    /// Who holds it (for the log).
    pub name: String,
    /// Hex SHA-256 of the token (`travd hash-token`).
    pub sha256: String,
    /// `admin`, `read`, `ingest:<mission id>`.
    pub scopes: Vec<String>,
}

/// What a request needs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Need {
    /// Change the library or missions.
    Admin,
    /// Read and query.
    Read,
    /// Add samples to this mission.
    Ingest(String),
}

#[derive(Debug, Clone, PartialEq, Eq)]
enum Scope {
    Admin,
    Read,
    Ingest(String),
}

/// Who is asking.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Principal {
    /// Token holder's name (`anonymous` with access control off).
    pub name: String,
    scopes: Vec<Scope>,
}

impl Principal {
    /// Everyone, when access control is off.
    pub fn anonymous() -> Self {
        Self {
            name: "anonymous".into(),
            scopes: vec![Scope::Admin],
        }
    }

    /// No scope at all: what a request the guard never saw gets.
    pub fn nobody() -> Self {
        Self {
            name: "nobody".into(),
            scopes: vec![],
        }
    }

    /// Whether the principal's scopes cover `need`.
    pub fn allows(&self, need: &Need) -> bool {
        self.scopes.iter().any(|s| match (s, need) {
            (Scope::Admin, _) => true,
            (Scope::Read, Need::Read) => true,
            (Scope::Ingest(m), Need::Ingest(n)) => m == n,
            _ => false,
        })
    }

    /// `Ok` if allowed, else what is missing.
    pub fn require(&self, need: &Need) -> Result<(), AuthError> {
        if self.allows(need) {
            Ok(())
        } else {
            Err(AuthError::Forbidden {
                who: self.name.clone(),
                need: need.clone(),
            })
        }
    }
}

/// Why a request was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AuthError {
    /// No bearer token.
    #[error("this request needs a bearer token (Authorization: Bearer <token>)")]
    Missing,
    /// A token that is not configured.
    #[error("the bearer token is not valid")]
    Unknown,
    /// A valid token without the scope.
    #[error(
        "token {who:?} lacks the scope for this request (needs {})",
        need_name(need)
    )]
    Forbidden {
        /// Holder.
        who: String,
        /// What was needed.
        need: Need,
    },
}

fn need_name(need: &Need) -> String {
    match need {
        Need::Admin => "admin".into(),
        Need::Read => "read".into(),
        Need::Ingest(m) => format!("ingest:{m}"),
    }
}

/// The configured tokens.
#[derive(Debug, Clone, Default)]
pub struct Auth {
    by_hash: HashMap<String, Principal>,
}

/// Hex SHA-256 of a token.
pub fn hash_token(token: &str) -> String {
    Sha256::digest(token.as_bytes())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

impl Auth {
    /// From the config's tokens; refuses a malformed hash or scope.
    pub fn new(tokens: &[TokenConfig]) -> Result<Self, String> {
        let mut by_hash = HashMap::new();
        for t in tokens {
            let hash = t.sha256.to_ascii_lowercase();
            if hash.len() != 64 || !hash.chars().all(|c| c.is_ascii_hexdigit()) {
                return Err(format!(
                    "token {:?}: sha256 must be 64 hex digits (travd hash-token TOKEN)",
                    t.name
                ));
            }
            let scopes = t
                .scopes
                .iter()
                .map(|s| match s.as_str() {
                    "admin" => Ok(Scope::Admin),
                    "read" => Ok(Scope::Read),
                    other => match other.strip_prefix("ingest:") {
                        Some(m) if !m.is_empty() => Ok(Scope::Ingest(m.to_string())),
                        _ => Err(format!(
                            "token {:?}: unknown scope {other:?} (admin, read, ingest:<mission>)",
                            t.name
                        )),
                    },
                })
                .collect::<Result<Vec<_>, _>>()?;
            if by_hash
                .insert(
                    hash,
                    Principal {
                        name: t.name.clone(),
                        scopes,
                    },
                )
                .is_some()
            {
                return Err(format!("token {:?}: the same hash is listed twice", t.name));
            }
        }
        Ok(Self { by_hash })
    }

    /// Whether any token is configured.
    pub fn enabled(&self) -> bool {
        !self.by_hash.is_empty()
    }

    /// The principal of an `Authorization` header value.
    pub fn authenticate(&self, header: Option<&str>) -> Result<Principal, AuthError> {
        if !self.enabled() {
            return Ok(Principal::anonymous());
        }
        let token = header
            .and_then(|h| {
                h.strip_prefix("Bearer ")
                    .or_else(|| h.strip_prefix("bearer "))
            })
            .map(str::trim)
            .filter(|t| !t.is_empty())
            .ok_or(AuthError::Missing)?;
        self.by_hash
            .get(&hash_token(token))
            .cloned()
            .ok_or(AuthError::Unknown)
    }
}

/// What a REST request needs, from its method and path.
pub fn rest_need(method: &axum::http::Method, path: &str) -> Need {
    let parts: Vec<&str> = path.trim_matches('/').split('/').collect();
    match (method.as_str(), parts.as_slice()) {
        ("GET", _) => Need::Read,
        (
            "POST",
            [
                "v1",
                "missions",
                _,
                "predict" | "risk" | "route" | "routes:compare" | "plan" | "next-samples",
            ],
        ) => Need::Read,
        ("POST", ["v1", "missions", id, "samples" | "telemetry"]) => {
            Need::Ingest((*id).to_string())
        }
        _ => Need::Admin,
    }
}

/// What a gRPC method's caller must hold before its message is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GrpcAccess {
    /// The `read` scope: lists, gets, watches and queries.
    Read,
    /// Any valid token; the handler checks `ingest:<mission>` (or `admin`)
    /// against the mission the message names.
    IngestNamedInMessage,
    /// The `admin` scope: changes to the library and missions.
    Admin,
}

/// Every gRPC method of `travd.v1` and what it needs: the one table the
/// gRPC guard reads (a test holds it to the protos, so a new method must
/// be entered here; one that is not is taken as `admin`).
pub const GRPC_ACCESS: &[(&str, GrpcAccess)] = &[
    ("ListDomains", GrpcAccess::Read),
    ("ListDomainSamples", GrpcAccess::Read),
    ("GetReferenceModel", GrpcAccess::Read),
    ("ReferenceCurve", GrpcAccess::Read),
    ("ListMissions", GrpcAccess::Read),
    ("GetMission", GrpcAccess::Read),
    ("ListSamples", GrpcAccess::Read),
    ("GetModel", GrpcAccess::Read),
    ("WatchModel", GrpcAccess::Read),
    ("Predict", GrpcAccess::Read),
    ("Risk", GrpcAccess::Read),
    ("Curve", GrpcAccess::Read),
    ("EvaluateRoute", GrpcAccess::Read),
    ("CompareRoutes", GrpcAccess::Read),
    ("Plan", GrpcAccess::Read),
    ("GetMapLayer", GrpcAccess::Read),
    ("SuggestSamples", GrpcAccess::Read),
    ("ListMaps", GrpcAccess::Read),
    ("GetMap", GrpcAccess::Read),
    ("AppendSamples", GrpcAccess::IngestNamedInMessage),
    ("StreamSamples", GrpcAccess::IngestNamedInMessage),
    ("StreamTelemetry", GrpcAccess::IngestNamedInMessage),
    ("PutDomain", GrpcAccess::Admin),
    ("AppendDomainSamples", GrpcAccess::Admin),
    ("DeleteDomain", GrpcAccess::Admin),
    ("PutMap", GrpcAccess::Admin),
    ("DeleteMap", GrpcAccess::Admin),
    ("CreateMission", GrpcAccess::Admin),
    ("UpdateMission", GrpcAccess::Admin),
    ("DeleteMission", GrpcAccess::Admin),
    ("Promote", GrpcAccess::Admin),
];

/// What a gRPC method needs before its message is read, from
/// [`GRPC_ACCESS`]; ingest methods check the mission in the message
/// (`None` here: any valid token).
pub fn grpc_need(path: &str) -> Option<Need> {
    let method = path.rsplit('/').next().unwrap_or_default();
    let access = GRPC_ACCESS
        .iter()
        .find(|(name, _)| *name == method)
        .map_or(GrpcAccess::Admin, |(_, access)| *access);
    match access {
        GrpcAccess::Read => Some(Need::Read),
        GrpcAccess::IngestNamedInMessage => None,
        GrpcAccess::Admin => Some(Need::Admin),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn auth() -> Auth {
        Auth::new(&[
            TokenConfig {
                name: "control".into(),
                sha256: hash_token("secret-admin"),
                scopes: vec!["admin".into()],
            },
            TokenConfig {
                name: "rover-7".into(),
                sha256: hash_token("secret-rover").to_uppercase(),
                scopes: vec!["ingest:m7".into(), "read".into()],
            },
        ])
        .unwrap()
    }

    #[test]
    fn tokens_are_matched_by_hash_and_scopes_are_enforced() {
        let a = auth();
        assert_eq!(a.authenticate(None), Err(AuthError::Missing));
        assert_eq!(a.authenticate(Some("Bearer nope")), Err(AuthError::Unknown));
        let rover = a.authenticate(Some("Bearer secret-rover")).unwrap();
        assert!(rover.allows(&Need::Ingest("m7".into())));
        assert!(
            !rover.allows(&Need::Ingest("m8".into())),
            "only its own mission"
        );
        assert!(rover.allows(&Need::Read) && !rover.allows(&Need::Admin));
        let admin = a.authenticate(Some("Bearer secret-admin")).unwrap();
        assert!(admin.allows(&Need::Ingest("m8".into())) && admin.allows(&Need::Admin));
        assert!(
            Auth::default()
                .authenticate(None)
                .unwrap()
                .allows(&Need::Admin)
        );
        // SHA-256 of "abc", a published test vector.
        assert_eq!(
            hash_token("abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }

    #[test]
    fn bad_configs_are_refused_by_name() {
        let bad = |sha256: &str, scope: &str| {
            Auth::new(&[TokenConfig {
                name: "x".into(),
                sha256: sha256.into(),
                scopes: vec![scope.into()],
            }])
        };
        assert!(bad("abc", "read").unwrap_err().contains("64 hex"));
        assert!(
            bad(&hash_token("t"), "write")
                .unwrap_err()
                .contains("write")
        );
        assert!(bad(&hash_token("t"), "ingest:").is_err());
    }

    #[test]
    fn requests_map_to_needs() {
        use axum::http::Method;
        assert_eq!(rest_need(&Method::GET, "/v1/domains"), Need::Read);
        assert_eq!(
            rest_need(&Method::POST, "/v1/missions/m3/predict"),
            Need::Read
        );
        assert_eq!(
            rest_need(&Method::POST, "/v1/missions/m3/samples"),
            Need::Ingest("m3".into())
        );
        assert_eq!(
            rest_need(&Method::POST, "/v1/domains/a/samples"),
            Need::Admin
        );
        assert_eq!(rest_need(&Method::DELETE, "/v1/domains/a"), Need::Admin);
        assert_eq!(
            rest_need(&Method::POST, "/v1/missions/m3/promote"),
            Need::Admin
        );
        assert_eq!(grpc_need("/travd.v1.Missions/Predict"), Some(Need::Read));
        assert_eq!(grpc_need("/travd.v1.Domains/ListDomains"), Some(Need::Read));
        assert_eq!(
            grpc_need("/travd.v1.Missions/CreateMission"),
            Some(Need::Admin)
        );
        assert_eq!(grpc_need("/travd.v1.Missions/StreamSamples"), None);
    }

    /// The methods the protos declare, read from their text.
    fn proto_methods() -> Vec<String> {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("proto/travd/v1");
        let mut methods = Vec::new();
        for entry in std::fs::read_dir(dir).expect("the protos") {
            let text = std::fs::read_to_string(entry.expect("an entry").path()).expect("a proto");
            for line in text.lines() {
                if let Some(rest) = line.trim_start().strip_prefix("rpc ") {
                    let name: String = rest.chars().take_while(|c| c.is_alphanumeric()).collect();
                    methods.push(name);
                }
            }
        }
        methods.sort();
        methods
    }

    #[test]
    fn the_grpc_access_table_names_every_method_of_the_protos_once() {
        let mut listed: Vec<String> = GRPC_ACCESS.iter().map(|(m, _)| m.to_string()).collect();
        listed.sort();
        assert_eq!(listed, proto_methods());
        // A method not in the table (a new one, say `GetSecrets`) needs admin.
        assert_eq!(
            grpc_need("/travd.v1.Missions/GetSecrets"),
            Some(Need::Admin)
        );
        assert_eq!(grpc_need("/travd.v1.Missions/GetModel"), Some(Need::Read));
        assert_eq!(grpc_need("/travd.v1.Missions/StreamSamples"), None);
    }

    /// The scopes the OpenAPI document states for each operation are the
    /// ones the REST guard asks for.
    #[test]
    fn the_api_document_states_the_scope_the_rest_guard_asks_for() {
        let doc = serde_json::to_value(crate::api::rest::openapi_document()).expect("serialises");
        let mut checked = 0;
        for (path, item) in doc["paths"].as_object().expect("paths") {
            for (method, operation) in item.as_object().expect("an item") {
                let Ok(verb) = axum::http::Method::from_bytes(method.to_uppercase().as_bytes())
                else {
                    continue;
                };
                let concrete = path
                    .replace("{id}", "m1")
                    .replace("{name}", "d1")
                    .replace("{index}", "slip");
                let stated: Vec<String> = operation["security"]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .flat_map(|s| s["bearer"].as_array().cloned().unwrap_or_default())
                    .filter_map(|v| v.as_str().map(String::from))
                    .collect();
                let needed = match rest_need(&verb, &concrete) {
                    Need::Read => vec!["read".to_string()],
                    Need::Admin => vec!["admin".to_string()],
                    Need::Ingest(_) => vec!["ingest:{id}".to_string(), "admin".to_string()],
                };
                // Every API operation states its scope; the document's own
                // path and the page are open.
                if !path.starts_with("/v1/") {
                    continue;
                }
                assert_eq!(stated, needed, "{method} {path}");
                checked += 1;
            }
        }
        assert!(checked >= 20, "only {checked} operations were checked");
    }
}
