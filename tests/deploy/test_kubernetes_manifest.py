"""deploy/kubernetes.yaml checked against the Kubernetes API schema (the
official client's models), since no cluster runs here.

A document is deserialised into its typed model (required fields are enforced
by the client's validation) and serialised back; a misspelt or misplaced field
is dropped on the way, so the round trip must reproduce the document exactly.
"""
from pathlib import Path

import pytest
import yaml

kubernetes = pytest.importorskip("kubernetes")
from kubernetes.client import ApiClient  # noqa: E402

MANIFEST = Path(__file__).resolve().parents[2] / "deploy" / "kubernetes.yaml"
KINDS = {"Deployment": "V1Deployment", "Service": "V1Service", "HorizontalPodAutoscaler": "V2HorizontalPodAutoscaler"}


def _docs():
    return [d for d in yaml.safe_load_all(MANIFEST.read_text()) if d]


def _roundtrip(doc):
    import json
    api = ApiClient()
    obj = api.deserialize(json.dumps(doc), KINDS[doc["kind"]], "application/json")
    return api.sanitize_for_serialization(obj)


def _normalise(x):
    if isinstance(x, dict):
        return {k: _normalise(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_normalise(v) for v in x]
    return str(x) if isinstance(x, int) and not isinstance(x, bool) else x


def test_manifest_has_the_three_objects():
    assert sorted(d["kind"] for d in _docs()) == sorted(KINDS)


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_document_matches_the_api_schema(kind):
    doc = next(d for d in _docs() if d["kind"] == kind)
    assert _normalise(_roundtrip(doc)) == _normalise(doc)


def test_roundtrip_catches_a_misspelt_field():
    doc = next(d for d in _docs() if d["kind"] == "Deployment")
    doc["spec"]["template"]["spec"]["containers"][0]["readinessProbes"] = {}
    assert _normalise(_roundtrip(doc)) != _normalise(doc)


def test_probes_use_the_service_endpoints_and_requests_match_threads():
    dep = next(d for d in _docs() if d["kind"] == "Deployment")
    c = dep["spec"]["template"]["spec"]["containers"][0]
    assert c["livenessProbe"]["httpGet"]["path"] == "/healthz"
    assert c["readinessProbe"]["httpGet"]["path"] == "/readyz"
    assert c["startupProbe"]["httpGet"]["path"] == "/readyz"
    env = {e["name"]: e["value"] for e in c["env"]}
    assert c["resources"]["requests"]["cpu"] == env["GENPLANNER_THREADS"]
    svc = next(d for d in _docs() if d["kind"] == "Service")
    assert svc["spec"]["selector"] == dep["spec"]["selector"]["matchLabels"]
    hpa = next(d for d in _docs() if d["kind"] == "HorizontalPodAutoscaler")
    assert hpa["spec"]["scaleTargetRef"]["name"] == dep["metadata"]["name"]
