"""Paper B's Eqs. 1, 7, 8 against a direct NumPy transcription of the paper's formulas."""

import math

import jax
import jax.numpy as jnp
import numpy as np

from retarget import objective, residuals, similarity


def _eq1(sigma, sigma_ref, p, p_ref, l_arm):
    n = len(sigma)
    return 2 - (np.sum((sigma_ref - sigma) ** 2) / n) / math.pi**2 - (np.sum((p_ref - p) ** 2) / 3) / (2 * l_arm) ** 2


def test_eq1_and_eq8_agree_with_the_paper():
    rng = np.random.default_rng(0)
    for _ in range(20):
        s, sr = rng.uniform(-2, 2, 7), rng.uniform(-2, 2, 7)
        p, pr = rng.uniform(-0.5, 0.5, 3), rng.uniform(-0.5, 0.5, 3)
        np.testing.assert_allclose(float(similarity(s, sr, p, pr, 0.68)), _eq1(s, sr, p, pr, 0.68), rtol=1e-13)
        np.testing.assert_allclose(float(objective(s, sr, p, pr, 0.68)), 2 - _eq1(s, sr, p, pr, 0.68), rtol=1e-12)


def test_eq7_residual_layout_and_weights():
    s, sr = np.linspace(-1, 1, 7), np.zeros(7)
    p, pr = np.array([0.1, 0.2, 0.3]), np.zeros(3)
    r = np.asarray(residuals(s, sr, p, pr, 0.5))
    np.testing.assert_allclose(r[:3], p / (math.sqrt(3) * 2 * 0.5))
    np.testing.assert_allclose(r[3:], s / (math.sqrt(7) * math.pi))
    w = np.arange(7.0)
    rw = np.asarray(residuals(s, sr, p, pr, 0.5, w, tcp_weight=4.0))
    np.testing.assert_allclose(rw[:3], 2 * r[:3])
    np.testing.assert_allclose(rw[3:], np.sqrt(w) * r[3:])
    # weighted S' = lambda * TCP term + sum w_i joint term
    expect = 4 * np.sum(r[:3] ** 2) + np.sum(w * r[3:] ** 2)
    np.testing.assert_allclose(float(objective(s, sr, p, pr, 0.5, w, 4.0)), expect, rtol=1e-12)


def test_jit_vmap_grad():
    rng = np.random.default_rng(1)
    s = jnp.asarray(rng.normal(size=(5, 7)))
    f = jax.jit(jax.vmap(lambda x: similarity(x, jnp.zeros(7), jnp.ones(3), jnp.zeros(3), 0.7)))
    ref = [_eq1(np.asarray(x), np.zeros(7), np.ones(3), np.zeros(3), 0.7) for x in s]
    np.testing.assert_allclose(np.asarray(f(s)), ref, rtol=1e-12)
    g = jax.grad(lambda x: similarity(x, jnp.zeros(7), jnp.ones(3), jnp.zeros(3), 0.7))(s[0])
    np.testing.assert_allclose(np.asarray(g), -2 * np.asarray(s[0]) / (7 * math.pi**2), rtol=1e-12)
