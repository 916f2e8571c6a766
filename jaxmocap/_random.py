"""Counter-based random numbers for the filters' per-frame draws.

The capture chain draws about 12 000 normals a frame (particle diffusion of both arms and the
three blobs, IK samples) and derives some 20 sub-keys. On XLA:CPU ``jax.random``'s threefry is
lowered to a rolled loop that copies its state in every round: these draws were about 1 300 of
the step's small kernels, and an arm step took 3.4-3.9 ms with them against 3.1-3.4 ms with
these, timed in turn in one process (jaxlib 0.10.2, 2-core x86-64).

Here a draw is one fused elementwise expression, stored once (:mod:`jaxmocap._materialize`;
fused into each consumer, the hash would be recomputed in every one of them). The 32-bit word
for counter ``c`` under key words ``(a, b)`` is ``h(h(c * phi + (a ^ k1)) ^ b ^ k2)``, ``h`` the
integer hash ``lowbias32`` (C. Wellons, "Hash function prospector", 2018), a bijection of
uint32, so one key's stream has no repeats. Uniforms take the top 24 bits; normals are the
inverse error function of a uniform, as in ``jax.random.normal``. Keys are ``jax.random`` keys
(typed, or raw ``uint32`` data), split and folded by the same hash, so these functions mix with
``jax.random`` and vmap over keys.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import jax.random as jr
from jax import lax
from jaxtyping import Array, PRNGKeyArray

from ._materialize import materialize


_PHI = 0x9E3779B9  # 2^32 / golden ratio: spreads consecutive counters over the 32 bits
_SPLIT = 0x85EBCA6B  # separates the domains of split / fold_in from the draws
_FOLD = 0xC2B2AE35
_OFFSET_A = 0x27D4EB2F
_OFFSET_B = 0x165667B1
_RECOMPUTE_BELOW = 32


def _u32(x) -> Array:
    return jnp.asarray(x, jnp.uint32)


def _hash(x: Array) -> Array:
    """``lowbias32``: xor-shift-multiply finaliser, a bijection of uint32."""
    x = x ^ (x >> 16)
    x = x * _u32(0x7FEB352D)
    x = x ^ (x >> 15)
    x = x * _u32(0x846CA68B)
    return x ^ (x >> 16)


def _key_data(key) -> tuple[Array, bool]:
    """(uint32 words of a single key, whether it was a typed key)."""
    typed = jnp.issubdtype(jnp.result_type(key), jax.dtypes.prng_key)
    data = jr.key_data(key) if typed else jnp.asarray(key)
    want = "()" if typed else "(2,) or (4,) uint32"
    if (typed and jnp.shape(key) != ()) or (not typed and (data.ndim != 1 or data.dtype != jnp.uint32)):
        raise ValueError(f"expected a single PRNG key {want}; got shape {jnp.shape(key)} of {jnp.result_type(key)}")
    return data, typed


def _two_words(data: Array) -> tuple[Array, Array]:
    a, b = data[0], data[1]
    for i in range(2, data.shape[0]):  # keys of more than two words (rbg) folded in
        a = _hash(a ^ data[i]) ^ b
    return a, b


def _stream(a: Array, b: Array, counters: Array) -> Array:
    # the offsets keep the all-zero key (jax.random.key(0)) off the hash's fixed point 0
    return _hash(_hash(counters * _u32(_PHI) + (a ^ _u32(_OFFSET_A))) ^ b ^ _u32(_OFFSET_B))


def bits(key: PRNGKeyArray, num: int) -> Array:
    """``num`` pseudo-random uint32 words of ``key``."""
    data, _ = _key_data(key)
    a, b = _two_words(data)
    return _stream(a, b, jnp.arange(num, dtype=jnp.uint32))


def _stored(x: Array) -> Array:
    """A draw stored once; a handful of numbers are cheaper recomputed by their consumers than
    kept by a loop of their own."""
    return materialize(x) if x.size > _RECOMPUTE_BELOW else x


def _unit(words: Array) -> Array:
    """[0, 1) from the top 24 bits (float32 has 24 significant bits)."""
    return (words >> 8).astype(jnp.float32) * (1.0 / (1 << 24))


def uniform(key: PRNGKeyArray, shape=(), dtype=jnp.float32, minval=0.0, maxval=1.0) -> Array:
    """Uniform in ``[minval, maxval)`` (24-bit resolution), as ``jax.random.uniform``."""
    shape = tuple(shape)
    u = _unit(bits(key, math.prod(shape))).reshape(shape).astype(dtype)
    minval = jnp.asarray(minval, dtype)
    maxval = jnp.asarray(maxval, dtype)
    return _stored(minval + u * (maxval - minval))


def normal(key: PRNGKeyArray, shape=(), dtype=jnp.float32) -> Array:
    """Standard normal, as ``jax.random.normal``: the inverse error function of a uniform on the
    open interval (24-bit resolution, so |x| < 5.4)."""
    shape = tuple(shape)
    u = _unit(bits(key, math.prod(shape))) + (0.5 / (1 << 24))  # (0, 1): erf_inv finite
    z = math.sqrt(2.0) * lax.erf_inv(2.0 * u - 1.0)
    return _stored(z.reshape(shape).astype(dtype))


def _rewrap(key, typed: bool, words: Array) -> Array:
    """Words as keys of ``key``'s kind: typed keys of its implementation, or raw data."""
    return jr.wrap_key_data(words, impl=jr.key_impl(key)) if typed else words


def split(key: PRNGKeyArray, num: int = 2) -> Array:
    """``num`` new keys of the same kind (typed or raw data), as ``jax.random.split``."""
    data, typed = _key_data(key)
    a, b = _two_words(data)
    k = data.shape[0]
    counters = jnp.arange(num * k, dtype=jnp.uint32)
    words = _stream(a ^ _u32(_SPLIT), b, counters).reshape(num, k)
    return _rewrap(key, typed, words)


def fold_in(key: PRNGKeyArray, value) -> Array:
    """A new key from ``key`` and an integer ``value`` (its 32 bits; negative values wrap), as
    ``jax.random.fold_in``."""
    data, typed = _key_data(key)
    a, b = _two_words(data)
    v = _hash(jnp.asarray(value).astype(jnp.uint32) ^ _u32(_FOLD))
    k = data.shape[0]
    words = _stream(a ^ v, b ^ _u32(_FOLD), jnp.arange(k, dtype=jnp.uint32))
    return _rewrap(key, typed, words)
