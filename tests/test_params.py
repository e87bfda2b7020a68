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

    g = Params().gaskets.replace(max_count=40)
    sums = jax.vmap(lambda n: jnp.sum(slot_weights(g.replace(count=n))))(
        jnp.array([5.0, 20.0, 40.0])
    )
    assert list(map(float, sums)) == [5.0, 20.0, 40.0]


def _with_dt(params, dt):
    """``params`` with sim.dt replaced without validation (as a tracer would be)."""

    def swap(path, x):
        return dt if [k.name for k in path[-2:]] == ["sim", "dt"] else x

    return jax.tree_util.tree_map_with_path(swap, params)


def test_a_step_past_the_rk4_bound_is_refused_with_the_bound():
    from sepjax.case import prepare
    from sepjax.config import Config, ConfigError

    with pytest.raises(ConfigError) as e:
        prepare(Config.load(None, ["gaskets.stiffness=5e7", "sim.dt=0.01", "sim.save_every=1"]))
    msg = str(e.value)
    assert msg.startswith("sim.dt = 0.01: must be <= 0.00171 s for RK4 to stay stable")
    assert "all 20 gaskets" in msg and "\n" not in msg


def test_the_rk4_bound_separates_stable_from_unstable_steps():
    """Below the bound the stiff layout stays finite; at twice it, it blows up.

    On the 3.49 m tube of the paper-sized sub-vehicle (R_s 0.25 m, l_s2 2.6 m): on the
    calibrated 2.83 m tube full engagement is shorter-lived and 2 × the bound stays finite,
    the bound being conservative there by more.
    """
    from sepjax.case import prepare
    from sepjax.config import Config
    from sepjax.integrate import simulate
    from sepjax.params import RK4_LIMIT, stiffest_contact

    p, _ = prepare(Config.load(None, ["gaskets.stiffness=5e7", "sim.dt=5e-4", "sim.save_every=1",
                              'sim.contact="hard"', "sim.duration=1.0", "sub.radius=0.25",
                              "tube.radius=0.27", "sub.head_length=2.6"]))  # fmt: skip
    omega, _ = stiffest_contact(p)
    bound = RK4_LIMIT / omega
    assert bool(simulate(_with_dt(p, 0.95 * bound)).ok)
    assert not bool(simulate(_with_dt(p, 2.0 * bound)).ok)


def test_import_changes_no_jax_setting_and_32_bit_mode_fails_with_one_line():
    import subprocess
    import sys

    code = (
        "import jax, sepjax\n"
        "assert not jax.config.jax_enable_x64, 'import sepjax switched on x64'\n"
        "from sepjax.params import Params\n"
        "Params()\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env={k: v for k, v in __import__("os").environ.items() if k != "JAX_ENABLE_X64"})  # fmt: skip
    assert r.returncode == 1
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("ValueError: sepjax computes in float64") and "jax_enable_x64" in last
