//! travd's vocabulary as values that cannot be invalid: transports parse
//! their wire types into these (parse, don't validate), the service works
//! with them, and the store maps them to records of its own. Knows nothing
//! of transport or storage.

pub mod batch;
pub mod field;
pub mod geotiff;
pub mod idempotency;
pub mod learning_method;
pub mod library;
pub mod map_layer;
pub mod mission;
pub mod mission_patch;
pub mod names;
pub mod plan;
pub mod query;
pub mod route;
pub mod sampling;
pub mod terrain_map;
pub mod time;

pub use batch::{Batch, BatchError, MAX_BATCH, MAX_ROVER_LEN, Owner, parse_anchors};
pub use field::FieldError;
pub use idempotency::{BatchKey, RECEIPTS_KEPT, Receipt};
pub use library::{MissionModel, ReferenceFit, SourceDomain, VersionInfo};
pub use mission::{
    IndexChange, IndexDraft, IndexSettings, LambdaThreshold, Mission, MissionDraft, MissionSpec,
    parse_learning,
};
pub use mission_patch::{MissionPatch, MissionPatchDraft, SourceChoice};
pub use names::{DomainName, MapName, MissionId, MissionName};
pub use query::parse_index;
pub use time::SampleTime;
