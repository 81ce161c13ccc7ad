"""API keys: created once, stored as SHA-256 hashes, compared in constant time."""

from __future__ import annotations

import hashlib
import hmac
import secrets

from sqlalchemy import select
from sqlalchemy.orm import Session

from service.models import ApiKey, Owner

KEY_PREFIX = "exh"


def hash_secret(secret: str) -> str:
    return hashlib.sha256(secret.encode()).hexdigest()


def _split(key: str) -> tuple[str, str] | None:
    """'exh_<key_id>_<secret>' -> (key_id, full key); anything else -> None."""
    parts = key.split("_", 2)
    if len(parts) != 3 or parts[0] != KEY_PREFIX or not parts[1] or not parts[2]:
        return None
    return parts[1], key


def lookup_id(key: str) -> str:
    """The key id a presented key is looked up by ('exh_<id>_<secret>' -> id, else hash-derived)."""
    parsed = _split(key)
    return parsed[0] if parsed else "h" + hash_secret(key)[:15]


def keys_match(stored: str | None, key: str) -> bool:
    """The presented key hashes to the stored hash; compared in constant time, and compared
    even when no row exists (stored None) so timing does not reveal which key ids exist."""
    ok = hmac.compare_digest(stored if stored is not None else "0" * 64, hash_secret(key))
    return ok and stored is not None


def get_or_create_owner(s: Session, name: str) -> Owner:
    owner = s.scalar(select(Owner).where(Owner.name == name))
    if owner is None:
        owner = Owner(name=name)
        s.add(owner)
        s.flush()
    return owner


def create_key(s: Session, owner_name: str) -> str:
    """Create a new key for an owner (created if absent); returns the key, shown only once."""
    owner = get_or_create_owner(s, owner_name)
    key_id = secrets.token_hex(6)
    key = f"{KEY_PREFIX}_{key_id}_{secrets.token_urlsafe(24)}"
    s.add(ApiKey(owner_id=owner.id, key_id=key_id, key_hash=hash_secret(key)))
    s.flush()
    return key


def install_key(s: Session, owner_name: str, key: str) -> None:
    """Store a given key (bootstrap from settings, demo key) if it is not stored yet.

    Keys not in the 'exh_<id>_<secret>' form get a key id derived from their hash."""
    key_id = lookup_id(key)
    if s.scalar(select(ApiKey).where(ApiKey.key_id == key_id)) is not None:
        return
    owner = get_or_create_owner(s, owner_name)
    s.add(ApiKey(owner_id=owner.id, key_id=key_id, key_hash=hash_secret(key)))
    s.flush()


def revoke_key(s: Session, key_or_id: str) -> int:
    """Revoke a key given in full ('exh_<id>_<secret>') or by its key id; the number of keys
    newly revoked (0 when unknown or already revoked). A revoked key authenticates no more."""
    from service.models import utcnow

    parsed = _split(key_or_id)
    key_id = parsed[0] if parsed else key_or_id
    row = s.scalar(select(ApiKey).where(ApiKey.key_id == key_id, ApiKey.revoked_at.is_(None)))
    if row is None and not parsed:  # a bootstrap key not in the exh_ form, given in full
        hid = "h" + hash_secret(key_or_id)[:15]
        row = s.scalar(select(ApiKey).where(ApiKey.key_id == hid, ApiKey.revoked_at.is_(None)))
    if row is None:
        return 0
    row.revoked_at = utcnow()
    s.flush()
    return 1


def authenticate(s: Session, key: str) -> Owner | None:
    """The owner of a valid, unrevoked key, else None (hash compared in constant time)."""
    row = s.scalar(
        select(ApiKey).where(ApiKey.key_id == lookup_id(key), ApiKey.revoked_at.is_(None))
    )
    if not keys_match(row.key_hash if row is not None else None, key):
        return None
    return s.get(Owner, row.owner_id)  # type: ignore[union-attr]
