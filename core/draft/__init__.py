"""Module A: stage-wise kinematic drafting with a contact schedule (paper §2.1, Alg. 1)."""

from core.draft.drafter import make_draft
from core.draft.types import Draft

__all__ = ["Draft", "make_draft"]
