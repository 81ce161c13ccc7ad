"""The demo: a demo owner and key, and the example specs submitted once (idempotently)."""

from __future__ import annotations

import os
from pathlib import Path

from sqlalchemy.orm import Session, sessionmaker

from core.spec import SpecError, load_spec
from service.auth import install_key
from service.jobs import Submission, parse_submission, submit
from service.pages import DEMO_OWNER
from service.settings import Settings

EXAMPLES_DIR = Path(__file__).resolve().parents[1] / "examples"


def demo_key(factory: sessionmaker[Session], data_dir: Path) -> str:
    """The demo API key, kept in data_dir/demo_api_key so it can be printed on every start."""
    path = data_dir / "demo_api_key"
    if path.is_file():
        key = path.read_text().strip()
    else:
        import secrets

        key = f"exh_demo{secrets.token_hex(4)}_{secrets.token_urlsafe(24)}"
        data_dir.mkdir(parents=True, exist_ok=True)
        path.write_text(key + "\n")
        os.chmod(path, 0o600)
    with factory() as s, s.begin():
        install_key(s, DEMO_OWNER, key)
    return key


def submit_examples(
    factory: sessionmaker[Session], settings: Settings, examples_dir: Path = EXAMPLES_DIR
) -> list[tuple[str, str, bool]]:
    """Submit every example spec once for the demo owner; (file, job id, newly queued)."""
    from service.auth import get_or_create_owner

    with factory() as s, s.begin():
        owner = get_or_create_owner(s, DEMO_OWNER)
    out = []
    for path in sorted(examples_dir.glob("*.yaml")):
        try:
            spec = load_spec(path)
        except SpecError:
            continue
        body = {"kind": "execute", "method": "exechoi", "spec": spec.model_dump(mode="json")}
        import json

        sub: Submission = parse_submission(json.dumps(body).encode())
        key = f"demo:{path.name}:{spec.content_hash()[:16]}"
        job, replayed = submit(factory, owner, sub, key, settings)
        out.append((path.name, str(job.id), not replayed))
    return out
