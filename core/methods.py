"""The execution methods a run can name (paper §3.2), in one place for every layer.

Two baselines (no optimisation) and full ExecHOI with its four ablations (BPTT with the nets in
the loop). Plain tuples, no imports: the CLI, the runner and the service read this before JAX is
configured.
"""

from __future__ import annotations

BASELINES: tuple[str, ...] = ("draft-only", "pd-only")
NET_METHODS: tuple[str, ...] = ("exechoi", "no-pcrnn", "no-bsnn", "no-lagbiopn", "no-limn")
METHODS: tuple[str, ...] = BASELINES + NET_METHODS
