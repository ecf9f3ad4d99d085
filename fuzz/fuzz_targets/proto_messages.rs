//! gRPC request messages: prost's decoders and travd's translations of what
//! they decode answer any bytes without panicking, and a decoded message
//! re-encodes to bytes that decode and encode to the same bytes (bytes, not
//! `==`: a decoded NaN is not equal to itself).
#![no_main]

use libfuzzer_sys::fuzz_target;
use prost::Message;
use travd::api::grpc::{record_from, sample_from};
use travd::api::grpc_proto::v1 as pb;

fn round_trips<M: Message + Default>(m: &M) {
    let bytes = m.encode_to_vec();
    let again = M::decode(bytes.as_slice()).expect("re-encoded message decodes");
    assert_eq!(bytes, again.encode_to_vec());
}

fuzz_target!(|data: &[u8]| {
    if let Ok(m) = pb::AppendSamplesRequest::decode(data) {
        round_trips(&m);
        for s in m.samples {
            let _ = sample_from(s).validate();
        }
    }
    if let Ok(m) = pb::TelemetryMessage::decode(data) {
        round_trips(&m);
        for r in m.records {
            let _ = record_from(r);
        }
    }
    if let Ok(m) = pb::PredictRequest::decode(data) {
        round_trips(&m);
    }
    if let Ok(m) = pb::CreateMissionRequest::decode(data) {
        round_trips(&m);
    }
});
