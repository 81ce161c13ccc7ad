"""Service settings from the environment (prefix EXECHOI_), created by the app factory."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """Everything the service, its workers and the CLI read from the environment."""

    model_config = SettingsConfigDict(env_prefix="EXECHOI_", extra="ignore", frozen=True)

    data_dir: Path = Field(Path("data"), description="where the SQLite file and demo key live")
    database_url: str | None = Field(None, description="SQLAlchemy URL; default SQLite in data_dir")
    api_keys: str = Field(
        "", description="bootstrap keys 'owner:key,owner2:key2' (created hashed at start-up)"
    )
    workers: int = Field(1, ge=0, le=64, description="local worker processes started by serve")
    max_body_bytes: int = Field(1_000_000, ge=1024, le=100_000_000)
    cost_budget: int = Field(
        5_000_000, ge=1, description="max H x R x trials x grid cells of one job"
    )
    max_queued_per_owner: int = Field(50, ge=1, le=100_000)
    max_attempts: int = Field(3, ge=1, le=20)
    lease_s: float = Field(60.0, gt=0.5, le=3600.0, description="worker lease length [s]")
    reaper_interval_s: float = Field(5.0, gt=0.05, le=600.0)
    worker_poll_s: float = Field(1.0, gt=0.01, le=60.0, description="idle worker poll [s]")
    retry_after_s: int = Field(2, ge=1, le=3600, description="Retry-After sent with 202/429")
    job_timeout_s: float = Field(
        3600.0, gt=1.0, le=7 * 86400.0, description="a run longer than this fails as timeout [s]"
    )
    db_busy_timeout_s: float = Field(
        30.0, ge=0.0, le=600.0, description="SQLite: wait this long for a locked file, then 503"
    )
    sse_poll_s: float = Field(0.25, gt=0.01, le=10.0)
    run_migrations: bool = Field(True, description="alembic upgrade head at start-up")
    executor: str = Field(
        "local",
        description="where sweep/eval batch tasks run: local (in the worker) | ray (the cluster "
        "at RAY_ADDRESS, else a local Ray on 127.0.0.1; trusted networks only)",
    )

    @field_validator("executor", mode="before")
    @classmethod
    def _executor(cls, v: object) -> str:
        from core.evaluate.executors import executor_name

        return executor_name(str(v))

    def db_url(self) -> str:
        """The database URL, defaulting to a SQLite file under the data dir."""
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'exechoi.db').resolve()}"

    def bootstrap_keys(self) -> list[tuple[str, str]]:
        """(owner, key) pairs parsed from `api_keys`."""
        pairs = []
        for item in filter(None, (s.strip() for s in self.api_keys.split(","))):
            owner, sep, key = item.partition(":")
            if not sep or not owner or len(key) < 16:
                raise ValueError(
                    "EXECHOI_API_KEYS: each entry must be 'owner:key' with a key of >= 16 chars"
                )
            pairs.append((owner, key))
        return pairs
