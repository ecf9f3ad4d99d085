//! Optional export of travd's spans (each request's `request` span with its
//! id, route, mission and status, and the use cases within it) to an
//! OpenTelemetry collector over OTLP (HTTP, protobuf). Off unless
//! `otlp_endpoint` is set; the log is written either way. A build without
//! the `otlp` feature refuses the setting instead.

use thiserror::Error;

/// Why the export could not start.
#[derive(Debug, Error)]
#[error("OTLP export to {endpoint}: {reason}")]
pub struct ExportError {
    endpoint: String,
    reason: String,
}

#[cfg(feature = "otlp")]
pub use exporting::TraceExport;
#[cfg(not(feature = "otlp"))]
pub use refusing::TraceExport;

fn failure(endpoint: &str, reason: String) -> ExportError {
    ExportError {
        endpoint: endpoint.to_string(),
        reason,
    }
}

#[cfg(feature = "otlp")]
mod exporting {
    use opentelemetry::trace::TracerProvider as _;
    use opentelemetry_otlp::WithExportConfig as _;
    use opentelemetry_sdk::trace::SdkTracerProvider;
    use tracing_subscriber::Layer as _;

    use super::{ExportError, failure};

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
            let fail = |reason: String| failure(endpoint, reason);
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

        /// The layer that hands travd's spans at info and above to the
        /// exporter, whatever the log's filter shows.
        pub fn layer<S>(&self) -> impl tracing_subscriber::Layer<S>
        where
            S: tracing::Subscriber + for<'a> tracing_subscriber::registry::LookupSpan<'a>,
        {
            tracing_opentelemetry::layer()
                .with_tracer(self.provider.tracer("travd"))
                .with_filter(
                    tracing_subscriber::filter::Targets::new()
                        .with_target("travd", tracing::Level::INFO),
                )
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
}

#[cfg(not(feature = "otlp"))]
mod refusing {
    use super::{ExportError, failure};

    /// Never built: this travd has no exporter.
    pub enum TraceExport {}

    impl TraceExport {
        /// Refuses: the binary was built without the `otlp` feature.
        pub fn start(endpoint: &str) -> Result<Self, ExportError> {
            Err(failure(
                endpoint,
                "this travd was built without the `otlp` feature".into(),
            ))
        }

        /// The layer (never reached: no value of this type exists).
        pub fn layer<S: tracing::Subscriber>(&self) -> impl tracing_subscriber::Layer<S> {
            match *self {}
            #[allow(unreachable_code)]
            tracing_subscriber::layer::Identity::new()
        }
    }
}
