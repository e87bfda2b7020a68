"""Parameter pytrees: structure, validation where asked and outside jit only."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import make_params

from sepjax.params import Gaskets, Params, Sim


def test_static_fields_are_metadata_and_numbers_are_leaves():
    p = Params(sim=Sim(contact="hard", n_steps=10000, save_every=10))
    leaves, treedef = jax.tree_util.tree_flatten(p)
    assert all(jnp.asarray(x).dtype == jnp.float64 for x in leaves)
    assert "hard" in str(treedef) and len(leaves) > 30


def test_validation_runs_where_asked_not_at_construction_nor_on_tracers():
    # construction is plain data: an intermediate state (a zero run length in a
    # program's signature, a half-updated fit) needs no bypass
    bad = Gaskets(stiffness=-1.0)
    with pytest.raises(ValueError, match=r"^gaskets.stiffness = -1.0: must be > 0 N/m$"):
        bad.validate()
    zero = Params().replace(sim=Params().sim.replace(n_steps=0))
    assert int(zero.sim.n_steps) == 0
    with pytest.raises(ValueError, match="^sim.duration = 0: must be at least one step"):
        zero.validate()
    with pytest.raises(ValueError, match="gaskets.stiffness"):
        Params(gaskets=bad).validate()
    p = Params()
    assert p.validate() is p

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


def test_a_step_past_the_rk4_bound_is_refused_with_the_bound():
    from sepjax.case import prepare
    from sepjax.config import Config, ConfigError

    # hard contact (the default): ω = 1575 rad/s; smooth contact stiffens it 1.0998 ×
    for mode, bound in (("hard", "0.0018"), ("smooth", "0.00171")):
        with pytest.raises(ConfigError) as e:
            prepare(
                Config.load(
                    None,
                    [
                        "gaskets.stiffness=5e7",
                        "sim.dt=0.01",
                        "sim.save_every=1",
                        f'sim.contact="{mode}"',
                    ],
                )
            )
        msg = str(e.value)
        assert msg.startswith(f"sim.dt = 0.01: must be <= {bound} s for RK4 to stay stable"), mode
        assert "all 20 gaskets" in msg and "\n" not in msg


@pytest.mark.slow
def test_the_rk4_bound_separates_stable_from_unstable_steps():
    """Below the bound the stiff layout stays finite; at twice it, it blows up.

    On the 3.49 m tube of the paper-sized sub-vehicle (R_s 0.25 m, l_s2 2.6 m): on the
    calibrated 2.83 m tube full engagement is shorter-lived and 2 × the bound stays finite,
    the bound being conservative there by more.
    """
    from sepjax.case import prepare
    from sepjax.config import Config
    from sepjax.integrate import simulate
    from sepjax.stability import RK4_LIMIT, stiffest_contact

    p, _ = prepare(
        Config.load(
            None,
            [
                "gaskets.stiffness=5e7",
                "sim.dt=5e-4",
                "sim.save_every=1",
                'sim.contact="hard"',
                "sim.duration=1.0",
                "sub.radius=0.25",
                "tube.radius=0.27",
                "sub.head_length=2.6",
            ],
        )
    )
    omega, _ = stiffest_contact(p)
    bound = RK4_LIMIT / omega
    assert bool(simulate(p.replace(sim=p.sim.replace(dt=0.95 * bound))).ok)
    assert not bool(simulate(p.replace(sim=p.sim.replace(dt=2.0 * bound))).ok)


@pytest.mark.slow
def test_import_changes_no_jax_setting_and_32_bit_mode_fails_with_one_line():
    import subprocess
    import sys

    code = (
        "import jax, sepjax\n"
        "assert not jax.config.jax_enable_x64, 'import sepjax switched on x64'\n"
        "from sepjax.params import Params\n"
        "Params()\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={k: v for k, v in __import__("os").environ.items() if k != "JAX_ENABLE_X64"},
    )
    assert r.returncode == 1
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("ValueError: sepjax computes in float64") and "jax_enable_x64" in last


def _graded_forms(p):
    g = p.gaskets
    pos = [float(v) for v in np.asarray(g.first + np.arange(20) * g.spacing)]
    return (
        "gaskets.stiffness=" + str([float(g.stiffness)] * 20),
        f"gaskets.stiffness_right={float(g.stiffness)}",
        "gaskets.positions=" + str(pos),
    )


@pytest.mark.slow
def test_a_graded_layout_written_out_uniformly_runs_the_uniform_layout():
    """Per-gasket lists equal to the uniform values give the uniform run, every state
    within 1e-12 of its range (hard contact: a switch would show any difference)."""
    from sepjax import integrate

    base = make_params('sim.contact="hard"', "sim.duration=0.6")
    graded = make_params('sim.contact="hard"', "sim.duration=0.6", *_graded_forms(base))
    assert graded.gaskets.stiffness.shape == (20,) and graded.gaskets.positions.shape == (20,)
    y0 = np.asarray(integrate.simulate(base).trajectory.y)
    y1 = np.asarray(integrate.simulate(graded).trajectory.y)
    scale = np.maximum(np.ptp(y0, axis=0), 1e-3 * np.max(np.abs(y0), axis=0)) + 1e-300
    assert np.max(np.abs(y1 - y0) / scale) < 1e-12


@pytest.mark.slow
def test_each_wall_and_gasket_carries_its_own_stiffness():
    import jax.numpy as jnp

    from sepjax import forces

    k_left = [float(k) for k in np.linspace(1e5, 2e6, 20)]
    p = make_params("gaskets.stiffness=" + str(list(k_left)), "gaskets.stiffness_right=7e5")
    ones = make_params("gaskets.stiffness=1.0")
    y_s, eta2 = jnp.asarray(0.004), jnp.asarray(0.01)
    for q in (p, ones):
        assert q.gaskets.max_count == 20
    f_l, f_r, c_l, c_r, _ = forces.gasket_forces(jnp.asarray(2.0), y_s, eta2, p, False)
    assert np.any(np.asarray(c_l) > 0) and np.any(np.asarray(c_r) > 0)
    np.testing.assert_allclose(np.asarray(f_l), np.array(k_left) * np.asarray(c_l), rtol=1e-14)
    np.testing.assert_allclose(np.asarray(f_r), 7e5 * np.asarray(c_r), rtol=1e-14)


@pytest.mark.parametrize(
    "override, message",
    [
        (
            "gaskets.stiffness=[1e5, 2e5]",
            "gaskets.stiffness = [100000.0, 200000.0]: must be a number or a list of gaskets.count = 20 values",
        ),
        (
            "gaskets.stiffness_right=" + str([5e5] * 19 + [-1.0]),
            "gaskets.stiffness_right[19] = -1.0: must be > 0 N/m",
        ),
        (
            "gaskets.positions=" + str([0.1 * i for i in range(20, 0, -1)]),
            "gaskets.positions[1] = 1.9000000000000001: must be > gaskets.positions[0]",
        ),
        (
            "gaskets.positions=" + str([0.1 + 0.15 * i for i in range(20)]),
            "gaskets.positions[19] = 2.95: must be <= tube.length",
        ),
        (
            "gaskets.positions=[0.1, 0.2, 0.2" + ", 0.5" * 17 + "]",
            "gaskets.positions[2] = 0.2: must be > gaskets.positions[1]",
        ),
    ],
)
def test_bad_per_gasket_lists_are_one_line_naming_the_key_and_index(override, message):
    from sepjax.config import ConfigError

    with pytest.raises(ConfigError) as e:
        make_params(override)
    assert str(e.value).startswith(message) and "\n" not in str(e.value)


@pytest.mark.slow
def test_a_graded_config_is_written_back_runnable():
    from sepjax.config import Config, as_run

    base = make_params()
    p = make_params(
        *_graded_forms(base), "gaskets.stiffness_right=" + str([3e5 + 1e4 * i for i in range(20)])
    )
    g = as_run(p)["gaskets"]
    assert len(g["stiffness"]) == len(g["stiffness_right"]) == len(g["positions"]) == 20
    assert "first" not in g and "spacing" not in g
    again = Config({s: t for s, t in as_run(p).items()}).build().gaskets
    for name in ("stiffness", "stiffness_right", "positions"):
        np.testing.assert_array_equal(getattr(again, name), getattr(p.gaskets, name))


def test_a_nose_out_of_the_tube_at_the_start_is_warned_of_in_one_line():
    from sepjax.stability import nose_out_warning

    assert nose_out_warning(make_params()) is None  # nose flush with the exit
    msg = nose_out_warning(make_params("sub.head_length=4.0", "tube.length=3.2"))
    assert msg.startswith("the sub-vehicle's nose starts 1.687 m out of the tube")
    assert "tube.length = 3.2 m" in msg and "\n" not in msg
