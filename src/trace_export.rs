//! Optional export of travd's spans (each request's `request` span with its
//! id, route, mission and status, and the use cases within it) to an
//! OpenTelemetry collector over OTLP (HTTP, protobuf). Off unless
//! `otlp_endpoint` is set; the log is written either way.

use opentelemetry::trace::TracerProvider as _;
use opentelemetry_otlp::WithExportConfig as _;
use opentelemetry_sdk::trace::{SdkTracer, SdkTracerProvider};
use thiserror::Error;

/// Why the export could not start.
#[derive(Debug, Error)]
#[error("OTLP export to {endpoint}: {reason}")]
pub struct ExportError {
    endpoint: String,
    reason: String,
}

/// The running export; dropping it sends what is still batched.
pub struct TraceExport {
    provider: SdkTracerProvider,
}

impl TraceExport {
    /// Starts exporting to `endpoint` (the collector's traces URL, e.g.
    /// `http://127.0.0.1:4318/v1/traces`). Spans are sent in batches from
    /// a thread of the exporter's own, never from a request's; the batch
    /// size and delay follow the standard `OTEL_BSP_*` variables.
    pub fn start(endpoint: &str) -> Result<Self, ExportError> {
        let fail = |reason: String| ExportError {
            endpoint: endpoint.to_string(),
            reason,
        };
        if !(endpoint.starts_with("http://") || endpoint.starts_with("https://")) {
            return Err(fail("the endpoint is an http:// or https:// URL".into()));
        }
        // Where the HTTP client has TLS (feature unification can give it
        // rustls), it takes the process's provider.
        crate::api::tls::install_default_provider();
        let exporter = opentelemetry_otlp::SpanExporter::builder()
            .with_http()
            .with_endpoint(endpoint)
            .build()
            .map_err(|e| fail(e.to_string()))?;
        let resource = opentelemetry_sdk::Resource::builder()
            .with_service_name("travd")
            .with_attribute(opentelemetry::KeyValue::new(
                "service.version",
                env!("CARGO_PKG_VERSION"),
            ))
            .build();
        let provider = SdkTracerProvider::builder()
            .with_batch_exporter(exporter)
            .with_resource(resource)
            .build();
        Ok(Self { provider })
    }

    /// The tracer the tracing layer hands spans to.
    pub fn tracer(&self) -> SdkTracer {
        self.provider.tracer("travd")
    }
}

impl Drop for TraceExport {
    fn drop(&mut self) {
        // At exit: the log may already be gone, so say it on stderr.
        if let Err(e) = self.provider.shutdown() {
            eprintln!("travd: the last spans were not exported: {e}");
        }
    }
}
