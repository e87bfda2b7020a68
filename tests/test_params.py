"""Parameter pytrees: structure, validation outside jit only."""

import jax
import jax.numpy as jnp
import pytest

from sepjax.params import Gaskets, Params, Sim


def test_static_fields_are_metadata_and_numbers_are_leaves():
    p = Params(sim=Sim(contact="hard", n_steps=10000, save_every=10))
    leaves, treedef = jax.tree_util.tree_flatten(p)
    assert all(jnp.asarray(x).dtype == jnp.float64 for x in leaves)
    assert "hard" in str(treedef) and len(leaves) > 30


def test_validation_runs_at_construction_not_on_tracers():
    with pytest.raises(ValueError, match="gaskets.stiffness"):
        Gaskets(stiffness=-1.0)

    @jax.jit
    def f(p):  # replace() with a tracer must not try to validate it
        return p.replace(
            gaskets=p.gaskets.replace(stiffness=-p.gaskets.stiffness)
        ).gaskets.stiffness

    assert float(f(Params())) == -5e5


def test_gasket_count_is_data_under_vmap():
    from sepjax.geometry import slot_weights

    g = Params().gaskets
    sums = jax.vmap(lambda n: jnp.sum(slot_weights(g.replace(count=n))))(
        jnp.array([5.0, 20.0, 40.0])
    )
    assert list(map(float, sums)) == [5.0, 20.0, 40.0]
