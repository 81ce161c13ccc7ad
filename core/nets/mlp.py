"""Small MLP helpers shared by the four networks (smooth activations, controlled last layer)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import Array


def mlp(
    in_size: int,
    out_size: int | Literal["scalar"],
    width: int,
    depth: int,
    *,
    key: Array,
    activation: Callable[[Array], Array] = jax.nn.tanh,
    final_bias: Array | float | None = None,
    zero_last: bool = False,
) -> eqx.nn.MLP:
    """eqx.nn.MLP with tanh (smooth, so ∂M/∂q and ∇V exist) and, optionally, a zeroed last
    weight matrix and a chosen last bias, so the output at init is exactly that bias."""
    net = eqx.nn.MLP(in_size, out_size, width, depth, activation=activation, key=key)
    last = net.layers[-1]
    if zero_last:
        net = eqx.tree_at(lambda m: m.layers[-1].weight, net, jnp.zeros_like(last.weight))
    if final_bias is not None:
        bias = jnp.broadcast_to(jnp.asarray(final_bias, last.bias.dtype), last.bias.shape)
        net = eqx.tree_at(lambda m: m.layers[-1].bias, net, bias)
    return net


def run_mlp(net: eqx.nn.MLP, x: Array, dtype: str = "float32") -> Array:
    """net(x) with its matmuls and activations in `dtype` ("float32" or "bfloat16"): weights
    and input are cast for the call (the float32 master weights are what the optimiser sees),
    the last layer's bias is added in float32 and the result is float32, so a zero-initialised
    last layer still outputs exactly its bias, and what follows (bounds, softmax, loss) is
    float32. For the nets built by `mlp` (identity final activation)."""
    if dtype == "float32":
        return net(x)
    dt = jnp.dtype(dtype)
    low = jax.tree_util.tree_map(lambda a: a.astype(dt) if eqx.is_inexact_array(a) else a, net)
    bias = net.layers[-1].bias
    low = eqx.tree_at(lambda m: m.layers[-1].bias, low, jnp.zeros(bias.shape, dt))
    return low(x.astype(dt)).astype(jnp.float32) + bias
