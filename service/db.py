"""Engines, sessions and alembic migrations for SQLite and PostgreSQL."""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from functools import partial
from pathlib import Path

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.orm import Session, sessionmaker

MIGRATIONS_DIR = Path(__file__).resolve().parents[1] / "migrations"
READ_ONLY = "exechoi_read_only"  # execution option: this connection's transactions only read
NO_BEGIN = "exechoi_no_begin"  # execution option (SQLite): emit no BEGIN; each statement alone


def is_sqlite(url: str) -> bool:
    return url.startswith("sqlite")


def make_engine(url: str, busy_timeout_s: float = 30.0) -> Engine:
    """An engine with the settings the queue relies on.

    SQLite: WAL, a busy timeout, and every transaction opened with BEGIN IMMEDIATE, so a
    read-then-write (claim, fenced finish) holds the write lock from its first statement and
    two claimers can never read the same queued row. PostgreSQL: plain pooled connections;
    the queue uses FOR UPDATE SKIP LOCKED.
    """
    # NaN/Inf must never reach a JSON column (it would be invalid JSON): fail loudly instead.
    strict_json = partial(json.dumps, allow_nan=False)
    if not is_sqlite(url):
        return create_engine(
            url, pool_pre_ping=True, pool_size=5, max_overflow=10, json_serializer=strict_json
        )
    if url.startswith("sqlite:///") and url != "sqlite:///:memory:":
        Path(url.removeprefix("sqlite:///")).parent.mkdir(parents=True, exist_ok=True)
    engine = create_engine(
        url,
        connect_args={"timeout": busy_timeout_s, "check_same_thread": False},
        json_serializer=strict_json,
    )

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_conn, _record) -> None:  # type: ignore[no-untyped-def]
        dbapi_conn.isolation_level = None  # let SQLAlchemy's "begin" hook emit BEGIN
        cur = dbapi_conn.cursor()
        cur.execute("PRAGMA journal_mode=WAL")
        cur.execute(f"PRAGMA busy_timeout={int(busy_timeout_s * 1000)}")
        cur.execute("PRAGMA foreign_keys=ON")
        cur.close()

    @event.listens_for(engine, "begin")
    def _on_begin(conn) -> None:  # type: ignore[no-untyped-def]
        opts = conn.get_execution_options()
        if opts.get(NO_BEGIN, False):
            return  # isolation_level None: the one statement runs in its own implicit snapshot
        conn.exec_driver_sql("BEGIN" if opts.get(READ_ONLY, False) else "BEGIN IMMEDIATE")

    return engine


def session_factory(engine: Engine) -> sessionmaker[Session]:
    return sessionmaker(engine, expire_on_commit=False)


def read_session_factory(engine: Engine) -> sessionmaker[Session]:
    """Sessions for read-only request work. SQLite: a plain (deferred) BEGIN, so in WAL mode a
    read takes a snapshot without the write lock: status reads neither queue behind each other
    nor wait for a writer (a claim, a heartbeat, another process holding the lock).
    PostgreSQL: the same as session_factory."""
    return sessionmaker(engine.execution_options(**{READ_ONLY: True}), expire_on_commit=False)


def single_read_engine(engine: Engine, pool_size: int = 4) -> Engine:
    """An engine for reads of one statement, outside any transaction: a single SELECT sees
    one consistent snapshot on its own. SQLite: `engine` (same pool) emitting no BEGIN (WAL:
    never waits for the write lock). PostgreSQL: its own small autocommit pool without the
    pre-ping, so a read is one round trip; the caller retries a read once on a connection
    that turns out dead (service.status). Dispose it with dispose_single_read."""
    if engine.dialect.name == "sqlite":
        return engine.execution_options(**{READ_ONLY: True, NO_BEGIN: True})
    return create_engine(
        engine.url, pool_size=pool_size, max_overflow=pool_size, isolation_level="AUTOCOMMIT"
    )


def dispose_single_read(single: Engine) -> None:
    if single.dialect.name != "sqlite":  # SQLite's shares the main engine's pool
        single.dispose()


@contextmanager
def transaction(factory: sessionmaker[Session]) -> Iterator[Session]:
    """One session in one transaction: commit on success, roll back on error."""
    with factory() as s, s.begin():
        yield s


def alembic_config(url: str):  # type: ignore[no-untyped-def]
    from alembic.config import Config

    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS_DIR))
    cfg.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    return cfg


def upgrade(url: str, revision: str = "head") -> None:
    """alembic upgrade (run at start-up and by `exechoi db upgrade`)."""
    from alembic import command

    command.upgrade(alembic_config(url), revision)


def downgrade(url: str, revision: str = "base") -> None:
    from alembic import command

    command.downgrade(alembic_config(url), revision)


def current_revision(url: str) -> str | None:
    from alembic.runtime.migration import MigrationContext

    engine = make_engine(url)
    try:
        with engine.connect() as conn:
            return MigrationContext.configure(conn).get_current_revision()
    finally:
        engine.dispose()
