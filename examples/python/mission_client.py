"""A mission-control client for travd over gRPC.

Creates a mission, streams a CSV of in-situ samples with
Missions.StreamSamples, waits (Missions.WatchModel) for the slip and power
models trained on every sample, and prints their predictions at the given
slopes as JSON, one object per index, and where to sample next
(Missions.SuggestSamples: three safe slopes up to 12 degrees).

Stubs come from proto/ by grpcio-tools (examples/python/run.sh makes them):

    python -m grpc_tools.protoc -I proto --python_out=OUT --grpc_python_out=OUT \
        proto/travd/v1/*.proto
    PYTHONPATH=OUT python examples/python/mission_client.py --csv gentle.csv \
        --sources compacted_sand,gravel --pitch 5,12,18
"""

import argparse
import csv
import json
import sys

import grpc

from travd.v1 import missions_pb2, missions_pb2_grpc, samples_pb2

BATCH = 50
"""Samples per streamed message: each is stored all or nothing."""


def read_samples(path):
    """The CSV's rows as protobuf samples (the columns travd's CSV uses)."""
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            if row.get("anchor", "0") not in ("", "0"):
                continue
            sample = samples_pb2.Sample(pitch_deg=float(row["pitch_deg"]))
            for column in ("roll_deg", "roughness_m", "slip", "power_w"):
                if row.get(column):
                    setattr(sample, column, float(row[column]))
            sample.rover = row.get("rover", "")
            sample.time = row.get("time", "")
            sample.domain = row.get("domain", "")
            yield sample


def batches(mission_id, samples, run):
    """Stream messages of BATCH samples, each with its own batch_id so a
    retried stream stores nothing twice."""
    chunk = []
    for i, sample in enumerate(samples):
        chunk.append(sample)
        if len(chunk) == BATCH:
            yield missions_pb2.AppendSamplesRequest(
                mission_id=mission_id, samples=chunk, batch_id=f"{run}-{i // BATCH}"
            )
            chunk = []
    if chunk:
        yield missions_pb2.AppendSamplesRequest(
            mission_id=mission_id, samples=chunk, batch_id=f"{run}-last"
        )


def wait_for_model(stub, mission_id, index, total, timeout_s):
    """The first version trained on all `total` samples."""
    request = missions_pb2.ModelRequest(mission_id=mission_id, index=index)
    for model in stub.WatchModel(request, timeout=timeout_s):
        if model.status == "failed":
            raise RuntimeError(f"{index} model failed: {model.error}")
        if model.status == "ready" and model.trained_on == total:
            return model
    raise RuntimeError(f"the {index} model stream ended before a model")


def point_json(point):
    """One predicted point; floats as Python prints them (round-trip exact)."""
    out = {
        "x": list(point.x),
        "mean": point.mean,
        "variance": point.variance,
        "latent_variance": point.latent_variance,
        "interval95": [point.interval95_lower, point.interval95_upper],
    }
    if point.HasField("p_risk"):
        out["p_risk"] = point.p_risk
    return out


def main(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--server", default="127.0.0.1:50051")
    parser.add_argument("--csv", required=True)
    parser.add_argument("--name", default="python client")
    parser.add_argument("--sources", required=True, help="comma-separated domain names")
    parser.add_argument("--pitch", default="5,12,18", help="comma-separated slopes (degrees)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--token", default="", help="bearer token, if the server has tokens")
    parser.add_argument("--timeout-s", type=float, default=300.0)
    args = parser.parse_args(argv)

    metadata = [("authorization", f"Bearer {args.token}")] if args.token else []
    with grpc.insecure_channel(args.server) as channel:
        stub = missions_pb2_grpc.MissionsStub(channel)
        mission = stub.CreateMission(
            missions_pb2.CreateMissionRequest(
                name=args.name,
                seed=args.seed,
                sources=missions_pb2.SourceList(names=args.sources.split(",")),
            ),
            metadata=metadata,
        )
        samples = list(read_samples(args.csv))
        reply = stub.StreamSamples(
            batches(mission.id, samples, f"py-{mission.id}"), metadata=metadata
        )
        print(
            f"mission {mission.id}: streamed {reply.accepted} samples (total {reply.total})",
            file=sys.stderr,
        )
        pitches = [float(p) for p in args.pitch.split(",")]
        out = {"mission": mission.id, "indices": {}}
        for index in ("slip", "power"):
            model = wait_for_model(stub, mission.id, index, reply.total, args.timeout_s)
            detail = model.detail
            prediction = stub.Predict(
                missions_pb2.PredictRequest(
                    mission_id=mission.id,
                    index=index,
                    x=[missions_pb2.Point(x=[p]) for p in pitches],
                ),
                metadata=metadata,
            )
            out["indices"][index] = {
                "model_version": prediction.model_version,
                "method": detail.method,
                "sigma_t": detail.sigma_t,
                "sources": [
                    {"source": s.source, "weight": s.weight, "lambda": getattr(s, "lambda")}
                    for s in prediction.sources
                ],
                "points": [point_json(p) for p in prediction.points],
            }
            print(
                f"{index}: version {model.version} on {model.trained_on} samples, "
                f"sigma_T {detail.sigma_t:.4g}",
                file=sys.stderr,
            )
        # Where to sample next: the three safe slopes up to 12 degrees
        # whose samples would teach the slip model the most.
        advice = stub.SuggestSamples(
            missions_pb2.SuggestSamplesRequest(
                mission_id=mission.id,
                index="slip",
                candidate_slopes=missions_pb2.SlopeRange(**{"from": 0.0, "to": 12.0, "step": 1.0}),
                count=3,
            ),
            metadata=metadata,
        )
        out["next_samples"] = {
            "model_version": advice.model_version,
            "suggestions": [
                {
                    "x": list(s.x),
                    "score": s.score,
                    "information": s.information,
                    "variance_reduction": s.variance_reduction,
                    "p_risk": s.p_risk,
                }
                for s in advice.suggestions
            ],
        }
        for s in advice.suggestions:
            print(
                f"sample next at {s.x[0]:g} deg: score {s.score:.3f} "
                f"(information {s.information:.3f} nats, variance {s.variance_reduction:.3f}), "
                f"p_risk {s.p_risk:.2g}",
                file=sys.stderr,
            )
        json.dump(out, sys.stdout, indent=1)
        print()


if __name__ == "__main__":
    main(sys.argv[1:])
