//! Property tests: engine invariants over random inputs (weights sum to 1,
//! variances are non-negative, quantiles are monotone and invert the CDF,
//! risk is a probability), and the sample parsers and protobuf decoders
//! never panic on arbitrary input: they answer Ok or a clear error.

use proptest::prelude::*;
use prost::Message;
use travd_engine::mixture::gaussian_mixture::Mixture;
use travd_engine::mixture::mstgpr::softmax_weights;
use travd_engine::mixture::risk::{cvar, p_risk};

fn mixture() -> impl Strategy<Value = Mixture> {
    prop::collection::vec((0.01f64..1.0, -5.0f64..5.0, 1e-4f64..4.0), 1..6).prop_map(|c| {
        let total: f64 = c.iter().map(|(w, _, _)| w).sum();
        Mixture {
            weights: c.iter().map(|(w, _, _)| w / total).collect(),
            means: c.iter().map(|(_, m, _)| *m).collect(),
            variances: c.iter().map(|(_, _, v)| *v).collect(),
        }
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn softmax_weights_sum_to_one_and_respect_the_threshold(
        lambdas in prop::collection::vec(-1.0f64..=1.0, 1..10),
        threshold in -1.0f64..1.0,
    ) {
        match softmax_weights(&lambdas, threshold) {
            Ok(w) => {
                prop_assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
                for (l, w) in lambdas.iter().zip(&w) {
                    prop_assert!(*w >= 0.0);
                    if *l < threshold { prop_assert_eq!(*w, 0.0); }
                }
            }
            Err(_) => prop_assert!(lambdas.iter().all(|l| *l < threshold)),
        }
    }

    #[test]
    fn mixtures_have_non_negative_variance_monotone_quantiles_and_probabilities(
        m in mixture(),
        p in prop::collection::vec(0.001f64..0.999, 2..6),
        y in -10.0f64..10.0,
    ) {
        prop_assert!(m.variance() >= 0.0);
        let mut p = p;
        p.sort_by(f64::total_cmp);
        let q: Vec<f64> = p.iter().map(|&p| m.quantile(p)).collect();
        for w in q.windows(2) {
            prop_assert!(w[0] <= w[1] + 1e-9, "quantiles {q:?} at {p:?}");
        }
        for (&p, &q) in p.iter().zip(&q) {
            prop_assert!((m.cdf(q) - p).abs() < 1e-6, "cdf(quantile({p})) = {}", m.cdf(q));
        }
        let r = p_risk(&m, y);
        prop_assert!((0.0..=1.0).contains(&r));
        prop_assert!((m.cdf(y) + m.sf(y) - 1.0).abs() < 1e-12);
        let c = cvar(&m, 0.9).unwrap();
        prop_assert!(c >= m.quantile(0.9) - 1e-6, "CVaR {c} below VaR");
    }

    #[test]
    fn the_csv_parser_answers_any_text(text in "\\\\PC{0,400}") {
        let _ = travd::samples::csv::parse_samples(&text);
    }

    #[test]
    fn the_csv_parser_answers_csv_like_text(
        rows in prop::collection::vec("[a-z_]{0,8},(-?[0-9]{0,3}(\\\\.[0-9]{0,3})?|NaN|inf|x)?,[0-9.e-]{0,6},[0-9.]{0,5}", 0..8)
    ) {
        let text = format!("domain,pitch_deg,slip,power_w\n{}", rows.join("\n"));
        if let Ok(samples) = travd::samples::csv::parse_samples(&text) {
            for s in samples {
                prop_assert!(s.pitch_deg.is_finite());
                prop_assert!(s.slip.is_none_or(f64::is_finite));
            }
        }
    }

    #[test]
    fn json_samples_and_logs_decode_or_refuse(bytes in prop::collection::vec(any::<u8>(), 0..300)) {
        let _ = serde_json::from_slice::<Vec<travd::samples::Sample>>(&bytes);
        if let Ok(text) = std::str::from_utf8(&bytes) {
            let _ = travd::processing::parse_log(text);
        }
    }

    #[test]
    fn protobuf_decoders_refuse_garbage_without_panicking(bytes in prop::collection::vec(any::<u8>(), 0..300)) {
        use travd::api::grpc_proto::v1 as pb;
        let _ = pb::AppendSamplesRequest::decode(bytes.as_slice());
        let _ = pb::TelemetryMessage::decode(bytes.as_slice());
        let _ = pb::PredictRequest::decode(bytes.as_slice());
        let _ = pb::CreateMissionRequest::decode(bytes.as_slice());
    }
}
