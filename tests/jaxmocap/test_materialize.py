"""``jaxmocap._materialize.materialize``: the identity, under every transformation, kept by XLA."""

import jax
import jax.numpy as jnp
import numpy as np

from jaxmocap._materialize import materialize
from jaxmocap.images import dilate


def _tree(seed=0):
    rng = np.random.default_rng(seed)
    return {"mask": jnp.asarray(rng.random((6, 7)) < 0.3), "value": jnp.asarray(rng.normal(size=(4,))),
            "count": jnp.asarray(rng.integers(-5, 5, size=(3,)), jnp.int32)}


def test_values_unchanged_under_jit_vmap_and_for_a_negative_probe():
    tree = _tree()
    for fn in (materialize, jax.jit(materialize)):
        out = fn(tree)
        for k in tree:
            np.testing.assert_array_equal(out[k], tree[k])
    # the first element decides the trip count (0 or 1); the values never depend on it
    neg = {"a": jnp.array([-3.0, 2.0]), "b": jnp.arange(3)}
    out = jax.jit(materialize)(neg)
    np.testing.assert_array_equal(out["a"], neg["a"])
    np.testing.assert_array_equal(out["b"], neg["b"])
    batch = jnp.asarray(np.random.default_rng(1).normal(size=(5, 3)))
    np.testing.assert_array_equal(jax.vmap(materialize)(batch), batch)
    assert materialize({}) == {}


def test_derivatives_are_the_identity_in_both_modes():
    x = jnp.asarray(np.random.default_rng(2).normal(size=(4,)))
    f = lambda v: jnp.sum(jnp.sin(materialize(v * 2.0)))  # noqa: E731
    np.testing.assert_allclose(jax.grad(f)(x), 2.0 * jnp.cos(2.0 * x), rtol=1e-12)
    _, t = jax.jvp(materialize, (x,), (jnp.ones_like(x),))
    np.testing.assert_array_equal(t, jnp.ones_like(x))


def test_the_compiled_program_keeps_the_boundary_even_for_constants():
    # a model closed over by jit makes its parameters constants (here the threshold): the
    # boundary must still stand (a cond on a parameter would be folded away)
    img = jnp.asarray(np.random.default_rng(3).integers(0, 255, (32, 40)), jnp.uint8)
    threshold = jnp.uint8(128)
    fn = jax.jit(lambda im: dilate(materialize(im > threshold), 9))
    hlo = fn.lower(img).compile().as_text()
    assert "while" in hlo
    np.testing.assert_array_equal(fn(img), dilate(img > 128, 9))


def _equations(jaxpr):
    for eqn in jaxpr.eqns:
        yield eqn
        for p in eqn.params.values():
            for sub in p if isinstance(p, (list, tuple)) else [p]:
                inner = getattr(sub, "jaxpr", sub)
                if hasattr(inner, "eqns"):
                    yield from _equations(inner)


def test_the_loop_never_copies_a_whole_array_even_vmapped():
    # the loop's body writes one element in place, and a vmapped materialize runs one loop over
    # the batch (a batched trip count would make JAX select between whole carries every trip)
    batch = jnp.asarray(np.random.default_rng(4).normal(size=(5, 30)), jnp.float32)
    for fn in (materialize, jax.vmap(materialize)):
        jaxpr = jax.make_jaxpr(fn)(batch).jaxpr
        eqns = list(_equations(jaxpr))
        assert any(e.primitive.name == "while" for e in eqns)
        whole = [e for e in eqns if e.primitive.name == "select_n" and e.outvars[0].aval.size > 1]
        assert not whole, whole
    np.testing.assert_array_equal(jax.jit(jax.vmap(materialize))(batch), batch)
