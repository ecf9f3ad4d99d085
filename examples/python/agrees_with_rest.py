"""Checks the Python client's printed predictions against REST.

    python examples/python/agrees_with_rest.py OUTPUT.json http://127.0.0.1:8080

For each index, posts the same slopes to /v1/missions/{id}/predict and
requires every number to agree within 1e-12 (relative above 1), the same
model version and the same per-source summary; then asks REST for the
next samples the client was advised and requires the same suggestions.
Exits 1 on any difference.
"""

import json
import sys
import urllib.request

TOLERANCE = 1e-12


def close(a, b):
    return abs(a - b) <= TOLERANCE * max(1.0, abs(b))


def post(base, path, body):
    request = urllib.request.Request(
        f"{base}{path}",
        data=json.dumps(body).encode(),
        headers={"content-type": "application/json"},
    )
    with urllib.request.urlopen(request, timeout=60) as reply:
        return json.load(reply)


def rest_predict(base, mission, index, pitches):
    return post(
        base, f"/v1/missions/{mission}/predict", {"index": index, "x": [[p] for p in pitches]}
    )


def main(path, base):
    with open(path) as f:
        printed = json.load(f)
    mission = printed["mission"]
    compared = 0
    for index, grpc in printed["indices"].items():
        pitches = [p["x"][0] for p in grpc["points"]]
        rest = rest_predict(base, mission, index, pitches)
        if rest["model_version"] != grpc["model_version"]:
            sys.exit(f"{index}: model version {grpc['model_version']} vs REST {rest['model_version']}")
        for g, r in zip(grpc["points"], rest["points"], strict=True):
            for key in ("mean", "variance", "latent_variance"):
                if not close(g[key], r[key]):
                    sys.exit(f"{index} at {g['x']}: {key} {g[key]!r} vs REST {r[key]!r}")
                compared += 1
            for a, b in zip(g["interval95"], r["interval95"], strict=True):
                if not close(a, b):
                    sys.exit(f"{index} at {g['x']}: interval95 {a!r} vs REST {b!r}")
                compared += 1
            if ("p_risk" in g) != ("p_risk" in r):
                sys.exit(f"{index} at {g['x']}: p_risk present on one side only")
            if "p_risk" in g:
                if not close(g["p_risk"], r["p_risk"]):
                    sys.exit(f"{index} at {g['x']}: p_risk {g['p_risk']!r} vs REST {r['p_risk']!r}")
                compared += 1
        for g, r in zip(grpc["sources"], rest["sources"], strict=True):
            if g["source"] != r["source"] or not (
                close(g["weight"], r["weight"]) and close(g["lambda"], r["lambda"])
            ):
                sys.exit(f"{index}: source summary {g} vs REST {r}")
            compared += 2
    advice = printed["next_samples"]
    rest = post(
        base,
        f"/v1/missions/{mission}/next-samples",
        {"index": "slip", "candidate_slopes": {"from": 0.0, "to": 12.0, "step": 1.0}, "count": 3},
    )
    if rest["model_version"] != advice["model_version"] or not advice["suggestions"]:
        sys.exit(f"next samples: {advice} vs REST {rest}")
    for g, r in zip(advice["suggestions"], rest["suggestions"], strict=True):
        if g["x"] != r["x"]:
            sys.exit(f"next samples: {g['x']} vs REST {r['x']}")
        for key in ("score", "information", "variance_reduction", "p_risk"):
            if not close(g[key], r[key]):
                sys.exit(f"next sample at {g['x']}: {key} {g[key]!r} vs REST {r[key]!r}")
            compared += 1
    print(f"python client agrees with REST: {compared} numbers within {TOLERANCE}")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
