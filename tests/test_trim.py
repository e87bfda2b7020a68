"""Trim (MODEL.md §6) against the paper's Table 2, and stage-1 equilibrium."""

import jax
import numpy as np
import pytest
from conftest import make_params

from sepjax import integrate, trim
from sepjax import kinematics as kin
from sepjax.dynamics import Switches, vector_field


def test_trim_matches_table_2():
    t = trim.solve(make_params())
    assert float(t.thrust) == pytest.approx(40.42, rel=1e-3)
    assert float(t.elevator_moment) == pytest.approx(4470.44, rel=1e-3)
    assert abs(float(t.alpha)) < 1e-9


def test_stage1_at_trim_stays_in_equilibrium():
    p = make_params("sim.duration=0.6")
    tr = integrate.simulate(p).trajectory
    sw = Switches(np.array(True), np.array(False), np.array(False))
    locked = np.asarray(tr.y)[np.asarray(tr.stage) == 1]
    ydot = jax.jit(jax.vmap(lambda y: vector_field(0.0, y, (p, sw))))(locked)
    assert len(locked) > 100
    assert np.max(np.abs(np.asarray(kin.velocities(ydot)))) < 1e-9  # every acceleration


def test_trim_at_another_speed_and_pitch_balances_the_uuv():
    p = make_params("uuv.speed=2.0", "uuv.pitch=-5.0", "env.rho=1000")
    sw = Switches(np.array(True), np.array(False), np.array(False))
    acc = np.asarray(kin.velocities(vector_field(0.0, integrate.initial_state(p), (p, sw))))
    assert np.max(np.abs(acc)) < 1e-9
    assert float(p.uuv.thrust) > 40.42  # drag grows with speed


@pytest.mark.slow
def test_trim_that_cannot_converge_says_so():
    p = make_params(
        "uuv.cl=[5.0]",
        "uuv.cd=[0.0]",
        "uuv.cm=[0.0]",
        "uuv.alpha=0",
        "uuv.thrust=0",
        "uuv.elevator_moment=0",
    )
    with pytest.raises(ValueError, match="did not converge"):
        trim.solve(p)


def test_one_trim_program_serves_every_run_length_contact_mode_and_gasket_count():
    """Stage 1 reads neither the integration settings nor the gaskets (the sub-vehicle
    is locked), so a sweep over them solves its trims with one compiled program."""
    a = trim.solve(make_params())
    n = trim.newton._cache_size()  # pyright: ignore[reportFunctionMemberAccess]
    for over in (("gaskets.count=10",), ('sim.contact="hard"', "sim.duration=0.7")):
        b = trim.solve(make_params(*over, "gaskets.stiffness=2.5e5"))
        assert [float(v) for v in b] == [float(v) for v in a]
    assert trim.newton._cache_size() == n  # pyright: ignore[reportFunctionMemberAccess]


def test_a_trimmed_params_has_the_leaf_kinds_of_its_written_config(tmp_path):
    """A program that closes over Params lowers each leaf by its kind (a device array
    and a numpy scalar give different programs): solved in ``prepare`` or read back
    from the config a run wrote, the leaves are the same kinds, so a resumed run
    finds the first run's programs in the cache."""
    import tomli_w

    from sepjax.case import prepare
    from sepjax.config import Config, as_run

    fresh, t = prepare(Config.load(None, []))
    assert t is not None  # the default config is trimmed
    path = tmp_path / "config.toml"
    path.write_text(tomli_w.dumps(as_run(fresh)))
    read, _ = prepare(Config.load(path))

    def kinds(p):
        return [
            (jax.tree_util.keystr(k), type(v).__name__)
            for k, v in jax.tree_util.tree_leaves_with_path(p)
        ]

    assert kinds(fresh) == kinds(read)
