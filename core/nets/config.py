"""Static hyperparameters, dimensions and ablation switches of Module B's four networks."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.methods import NET_METHODS

# Objective terms of Table 1, in this order everywhere (BSNN outputs, constant weights).
OMEGA: tuple[str, ...] = ("t", "c", "g", "p", "e", "s")

NET_DTYPES: tuple[str, ...] = ("float32", "bfloat16")

METHODS: tuple[str, ...] = NET_METHODS


@dataclass(frozen=True)
class Switches:
    """Which networks are on (paper §3.2 ablations). Off means:
    pcrnn -> Δτ ≡ 0, α_d ≡ 1; bsnn -> tuned constant weights; lagbiopn -> L_bio = L_λ = 0;
    limn -> h ≡ 0. A disabled net keeps its parameters but `trainable_filter` excludes them."""

    pcrnn: bool = True
    bsnn: bool = True
    lagbiopn: bool = True
    limn: bool = True

    ORDER = ("pcrnn", "bsnn", "lagbiopn", "limn")  # the entries of as_array / step(on=...)

    def as_array(self) -> Any:
        """(4,) bool array in ORDER, for controller.step(..., on=...) (traced switches)."""
        return np.array([getattr(self, n) for n in self.ORDER], bool)

    @classmethod
    def for_method(cls, method: str) -> Switches:
        """Switches of one of METHODS ("exechoi" = all on, "no-X" = X off)."""
        if method not in METHODS:
            raise ValueError(f"method: {method!r} is not one of {', '.join(METHODS)}")
        if method == "exechoi":
            return cls()
        return cls(**{method.removeprefix("no-"): False})

    @classmethod
    def from_spec(cls, modules: Any) -> Switches:
        """From core.spec.ModuleSwitches (or anything with the four bool attributes)."""
        return cls(
            pcrnn=bool(modules.pcrnn),
            bsnn=bool(modules.bsnn),
            lagbiopn=bool(modules.lagbiopn),
            limn=bool(modules.limn),
        )


@dataclass(frozen=True)
class NetDims:
    """Sizes of the inputs (see core.nets.feature.make_feature for their meaning).

    n_q: generalised coordinates fed to the feature (e.g. the 29 hinges);
    n_act: actuators PCRNN corrects (e.g. the 29 hinge motors);
    n_gates: contact keypoints M (phase gates χ); n_ctx: scene-context entries;
    n_prior: coordinates LagBioPN acts on (e.g. the 29 hinges);
    n_prior_ctx: extra inputs of L and V (e.g. palm gates × object mass), held constant
    when M is differentiated by q (0 = a pure L(q), V(q))."""

    n_q: int = 29
    n_act: int = 29
    n_gates: int = 4
    n_ctx: int = 4
    n_prior: int = 29
    n_prior_ctx: int = 0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            lo = 0 if f.name in ("n_ctx", "n_prior_ctx") else 1
            if not isinstance(v, int) or isinstance(v, bool) or not lo <= v <= 4096:
                raise ValueError(f"dims.{f.name}: {v!r} must be an int in [{lo}, 4096]")

    @property
    def z_dim(self) -> int:
        """Length of z: [q̂, q − q̂, s·q̇, s·(q̇ − q̂̇), object pos (3), quat (4), χ, context]."""
        return 4 * self.n_q + 7 + self.n_gates + self.n_ctx


def _uniform_weights() -> tuple[float, ...]:
    return tuple(1.0 for _ in OMEGA)


@dataclass(frozen=True)
class NetConfig:
    """All static hyperparameters (hashable, so it can be a static pytree field).

    Units: dt_s and tau_min_s in s; eps_tau_frac is a fraction of each actuator's torque
    limit (so ε_τ = eps_tau_frac · limit, in N·m, when limits are given to init); the rest
    are dimensionless unless the name says otherwise."""

    switches: Switches = field(default_factory=Switches)
    dt_s: float = 1.0 / 30.0
    # shared feature
    qdot_scale_s: float = 0.1  # q̇ [rad/s] multiplied by this before entering z
    pos_scale_m: float = 1.0  # object position divided by this
    feature_clip: float = 5.0  # every z entry soft-clipped to (−clip, clip) by c·tanh(x/c)
    # network sizes (all MLPs)
    width: int = 64
    depth: int = 2
    # LiMN
    d_h: int = 16
    tau_min_s: float = 0.1  # lower bound of the liquid time constants
    tau_init_s: float = 0.5
    # PCRNN (Eq. 4)
    eps_tau_frac: float = 0.1
    alpha_min: float = 0.5
    alpha_max: float = 1.5
    # BSNN (Eq. 5)
    temperature: float = 1.0
    w_tot: float = 1.0
    const_weights: tuple[float, ...] = field(default_factory=_uniform_weights)
    lambda_ent: float = 1e-3
    lambda_sm: float = 1e-2
    # LagBioPN (Eq. 6-9)
    eps_m: float = 1e-2  # ε_M, kg·m² (in the prior's coordinates)
    inertia_scale: float = 1.0  # L is multiplied by sqrt(this) [kg·m²]
    potential_scale_j: float = 1.0  # V is multiplied by this [J]
    lambda_max: float = 1.0
    lambda_min: float = 0.05
    eta_lambda: float = 1.0
    rho_p: float = 1e-2
    lambda_p: float = 1e-2
    beta: float = 1.0  # softplus sharpness of (x)_{+,β}, 1/W for powers
    tau_scale_nm: float = 1.0  # torque errors in L_bio/L_dist divided by this
    power_scale_w: float = 1.0  # power differences δ_p divided by this
    train_prior_gate: bool = True  # the gate λ̃ is trained during execution; ψ (L, V) never
    # mixed precision: the MLPs of PCRNN and BSNN compute in this dtype (parameters, the
    # optimiser and everything around the MLPs stay float32; LiMN's memory and the prior too)
    net_dtype: str = "float32"

    def __post_init__(self) -> None:
        _validate(self)

    def replace(self, **changes: Any) -> NetConfig:
        """A validated copy with some fields changed."""
        return dataclasses.replace(self, **changes)


def _check(ok: bool, name: str, value: Any, allowed: str) -> None:
    if not ok:
        raise ValueError(f"config.{name}: {value!r} is outside the allowed range {allowed}")


def _validate(c: NetConfig) -> None:
    """Raise ValueError naming the first bad field and its allowed range."""
    pos = ("qdot_scale_s", "pos_scale_m", "feature_clip", "temperature", "w_tot", "eps_m")
    pos += ("inertia_scale", "potential_scale_j", "beta", "tau_scale_nm", "power_scale_w")
    for name in pos:
        v = getattr(c, name)
        _check(math.isfinite(v) and v > 0, name, v, "(0, inf)")
    for name in ("lambda_ent", "lambda_sm", "eta_lambda", "rho_p", "lambda_p", "eps_tau_frac"):
        v = getattr(c, name)
        _check(math.isfinite(v) and v >= 0, name, v, "[0, inf)")
    _check(0 < c.dt_s <= 1.0, "dt_s", c.dt_s, "(0, 1] s")
    _check(c.net_dtype in NET_DTYPES, "net_dtype", c.net_dtype, f"one of {NET_DTYPES}")
    for name in ("width", "depth", "d_h"):
        _check(
            isinstance(getattr(c, name), int) and 1 <= getattr(c, name) <= 4096,
            name,
            getattr(c, name),
            "[1, 4096] (int)",
        )
    _check(0 <= c.alpha_min < 1.0, "alpha_min", c.alpha_min, "[0, 1)")
    _check(1.0 < c.alpha_max <= 100.0, "alpha_max", c.alpha_max, "(1, 100]")
    _check(
        0 < c.lambda_min < c.lambda_max,
        "lambda_min",
        c.lambda_min,
        f"(0, lambda_max={c.lambda_max})",
    )
    # Forward Euler h += Δt·(−(1/τ + g)h + gA) with g ∈ (0, 1) keeps h a convex combination of
    # h and A (hence bounded) only if Δt·(1/τ_min + 1) ≤ 1.
    bound = c.dt_s / (1.0 - c.dt_s) if c.dt_s < 1.0 else math.inf
    _check(c.tau_min_s >= bound, "tau_min_s", c.tau_min_s, f"[{bound:.4g}, inf) s for this dt_s")
    _check(c.tau_init_s > c.tau_min_s, "tau_init_s", c.tau_init_s, f"({c.tau_min_s}, inf) s")
    w = c.const_weights
    _check(len(w) == len(OMEGA), "const_weights", w, f"{len(OMEGA)} entries for {OMEGA}")
    _check(
        all(math.isfinite(x) and x >= 0 for x in w) and sum(w) > 0,
        "const_weights",
        w,
        "entries in [0, inf) with a positive sum",
    )


def default_config(**changes: Any) -> NetConfig:
    """A fresh default config (never a shared mutable default), with optional changes."""
    return NetConfig(**changes)
