//! Wire strings both transports turn into domain values, with the field
//! name a client sees in the error.

use crate::domain::{DomainName, MissionId, parse_index};
use crate::samples::Index;
use crate::service::ServiceError;

/// A mission id from a path segment or a `mission_id` field.
pub fn mission_id(s: &str) -> Result<MissionId, ServiceError> {
    let id = MissionId::parse("mission_id", s)?;
    crate::api::request_id::record_mission(id.as_str());
    Ok(id)
}

/// A domain name from a path segment or a `name` field.
pub fn domain_name(s: &str) -> Result<DomainName, ServiceError> {
    let name = DomainName::parse("name", s)?;
    crate::api::request_id::record_domain(name.as_str());
    Ok(name)
}

/// An index from a path segment or an `index` field.
pub fn index(s: &str) -> Result<Index, ServiceError> {
    Ok(parse_index("index", s)?)
}

/// A map's name from a path segment or a `map` field.
pub fn map_name(s: &str) -> Result<crate::domain::MapName, ServiceError> {
    Ok(crate::domain::MapName::parse("name", s)?)
}
