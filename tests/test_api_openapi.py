"""``openapi.yaml`` is the app's spec: regenerate with ``havsim openapi`` when this fails."""

from __future__ import annotations

from pathlib import Path

import yaml

from api.cli import main
from api.openapi import openapi_yaml

SPEC = Path(__file__).resolve().parents[1] / "openapi.yaml"


def test_checked_in_spec_matches_the_app() -> None:
    assert yaml.safe_load(SPEC.read_text()) == yaml.safe_load(openapi_yaml()), \
        "openapi.yaml is stale: run `havsim openapi` (or python -m api.cli openapi) and commit it"


def test_spec_documents_the_routes_and_problem_errors() -> None:
    spec = yaml.safe_load(SPEC.read_text())
    paths = spec["paths"]
    for path in ("/v1/simulations", "/v1/simulations/{job_id}", "/v1/simulations/{job_id}/result",
                 "/v1/simulations/{job_id}/pressure-map", "/v1/simulations/{job_id}/transmissibility",
                 "/v1/simulations/{job_id}/model.vtu", "/v1/batches", "/v1/batches/{batch_id}", "/v1/presets",
                 "/v1/exposure", "/healthz", "/readyz"):
        assert path in paths, path
    problem = {"schema": {"$ref": "#/components/schemas/Problem"}}
    for path, operations in paths.items():
        for method, operation in operations.items():
            for code, response in operation["responses"].items():
                if int(code) >= 400:    # served as application/problem+json, and declared so
                    assert response["content"] == {"application/problem+json": problem}, (path, method, code)
    assert "Problem" in spec["components"]["schemas"]
    assert spec["components"]["securitySchemes"]["HTTPBearer"]["scheme"] == "bearer"


def test_writing_the_spec_to_an_unwritable_path_is_a_message(tmp_path: Path, capsys) -> None:
    assert main(["openapi", "--output", str(tmp_path / "no" / "such" / "openapi.yaml")]) == 2
    assert capsys.readouterr().err.startswith("error: cannot write")
