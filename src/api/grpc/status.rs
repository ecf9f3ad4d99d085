//! The one mapping from service errors to gRPC `Status`.

use tonic::Status;

use crate::service::ServiceError;

impl From<ServiceError> for Status {
    fn from(e: ServiceError) -> Self {
        match &e {
            ServiceError::NotFound(_) | ServiceError::FieldNotFound(_) => {
                Status::not_found(e.to_string())
            }
            ServiceError::Invalid(_)
            | ServiceError::Field(_)
            | ServiceError::Samples(_)
            | ServiceError::Engine(_) => Status::invalid_argument(e.to_string()),
            ServiceError::NotReady(_)
            | ServiceError::NoSamples { .. }
            | ServiceError::Conflict(_)
            | ServiceError::FieldConflict(_) => Status::failed_precondition(e.to_string()),
            ServiceError::Exists(_) => Status::already_exists(e.to_string()),
            ServiceError::Extrapolated(_) => Status::out_of_range(e.to_string()),
            ServiceError::Unauthenticated(_) => Status::unauthenticated(e.to_string()),
            ServiceError::Forbidden(_) => Status::permission_denied(e.to_string()),
            ServiceError::Unavailable(_) | ServiceError::StoreFull(_) => {
                Status::unavailable(e.to_string())
            }
            ServiceError::TooLarge(_) => Status::resource_exhausted(e.to_string()),
            ServiceError::Numerical(_) => {
                tracing::error!(error = %e, "the model's numerics failed");
                Status::internal(e.to_string())
            }
            ServiceError::Store(_) | ServiceError::Internal(_) => {
                // The cause goes to the log, not to the client.
                tracing::error!(error = %e, "gRPC request failed");
                Status::internal("the server could not complete the request; see its log")
            }
        }
    }
}
