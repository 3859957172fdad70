"""The OpenAPI spec of the app as YAML: what ``openapi.yaml`` holds (``havsim openapi`` writes it).

The spec does not depend on the environment: the app is built on throwaway settings (an
embedded store in a temporary directory and a throwaway key) only to ask it for its schema.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import yaml

from worker.config import Settings


def openapi_yaml() -> str:
    from api.app import create_app

    with tempfile.TemporaryDirectory(prefix="havsim-openapi-") as tmp:
        app = create_app(Settings(data_dir=Path(tmp), api_keys=("openapi",)))
        spec = app.openapi()
        app.state.store.close()
    return yaml.safe_dump(spec, sort_keys=False, allow_unicode=True, width=100)
