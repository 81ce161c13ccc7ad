"""core.ergonomics: musculoskeletal risk scored from the executed motion (pure numpy)."""

from core.ergonomics.rank import rank_variants
from core.ergonomics.score import ErgoReport, SimFacts, evaluate_rollout, score_rollout

__all__ = ["ErgoReport", "SimFacts", "evaluate_rollout", "rank_variants", "score_rollout"]
