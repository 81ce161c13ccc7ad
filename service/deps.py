"""Typed FastAPI dependencies: the service state and the authenticated owner."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated, Any, TypeVar

import anyio
from fastapi import Depends, Request, Security
from fastapi.security import APIKeyHeader, HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy import Engine
from sqlalchemy.exc import DBAPIError
from sqlalchemy.orm import Session, sessionmaker

from service.auth import authenticate
from service.errors import ApiError
from service.models import Owner
from service.settings import Settings

T = TypeVar("T")


@dataclass
class ServiceState:
    settings: Settings
    engine: Engine
    factory: sessionmaker[Session]
    local: Any = None  # service.worker.LocalWorkers when serve runs local workers
    reader: sessionmaker[Session] | None = None  # read-only sessions (db.read_session_factory)
    single: Engine | None = None  # one-statement reads outside a transaction (status reads)
    read_limiter: Any = None  # anyio.CapacityLimiter bounding concurrent status reads

    def read(self) -> Session:
        """A session for read-only work (never takes SQLite's write lock)."""
        return (self.reader or self.factory)()

    def read_retry(self, fn: Callable[[Session], T]) -> T:
        """fn(session) in a read session, once more on a fresh connection if the first one
        turned out dead (PostgreSQL backend terminated or restarted): reads are idempotent."""
        try:
            with self.read() as s:
                return fn(s)
        except DBAPIError as exc:
            if not exc.connection_invalidated:
                raise
        with self.read() as s:
            return fn(s)

    @property
    def workers(self) -> list[Any]:
        return list(self.local.procs) if self.local is not None else []


async def get_state(request: Request) -> ServiceState:
    # async: a plain def dependency would cost every request a thread-pool round trip
    return request.app.state.svc


StateDep = Annotated[ServiceState, Depends(get_state)]

bearer_scheme = HTTPBearer(auto_error=False, description="API key as a Bearer token")
api_key_scheme = APIKeyHeader(name="X-API-Key", auto_error=False, description="API key")

UNAUTHORIZED = {"WWW-Authenticate": 'Bearer realm="exechoi", charset="UTF-8"'}


def invalid_key() -> ApiError:
    return ApiError(
        401,
        "invalid API key",
        headers={"WWW-Authenticate": 'Bearer realm="exechoi", error="invalid_token"'},
    )


async def presented_key(
    bearer: Annotated[HTTPAuthorizationCredentials | None, Security(bearer_scheme)],
    x_api_key: Annotated[str | None, Security(api_key_scheme)],
) -> str:
    """The API key the request presents (not yet checked), else 401."""
    key = bearer.credentials if bearer is not None else x_api_key
    if not key:
        raise ApiError(
            401, "missing API key (Authorization: Bearer <key> or X-API-Key)", headers=UNAUTHORIZED
        )
    return key


KeyDep = Annotated[str, Depends(presented_key)]


async def current_owner(state: StateDep, key: KeyDep) -> Owner:
    def _lookup() -> Owner | None:
        return state.read_retry(lambda s: authenticate(s, key))

    owner = await anyio.to_thread.run_sync(_lookup)
    if owner is None:
        raise invalid_key()
    return owner


OwnerDep = Annotated[Owner, Depends(current_owner)]
