"""optimize/store: the run folder's files read back exactly what was written."""

import jax.numpy as jnp
import numpy as np
import optax
import pytest

from optimize import graded, loop, store


def test_history_reads_back_bit_for_bit_and_checks_its_header(tmp_path):
    rows = [
        (0, 0, 0.1 + 0.2, 1 / 3, 2 / 3, 9.8e5, 20.0, 0.17),
        (0, 1, np.pi, 1e-300, 2.0, 1e6, 20.0, 0.2),
    ]
    store.write_history(tmp_path / "h.csv", rows)
    assert store.read_history(tmp_path / "h.csv") == rows
    (tmp_path / "bad.csv").write_text("step,objective\n0,1.0\n")
    with pytest.raises(ValueError, match="unexpected header"):
        store.read_history(tmp_path / "bad.csv")


def test_a_uniform_checkpoint_restores_the_state(tmp_path):
    z = np.array([[0.3, -1.2]])
    opt = optax.scale_by_adam().init(jnp.asarray(z[0]))
    opt = jax_tree_scale(opt, 1.7)
    state = loop.State(
        7,
        z,
        np.array([12.0]),
        opt,
        z * 2,
        np.array([0.5]),
        [(0, s, 0.5, 0.4, 0.6, 1e6, 12.0, 0.2) for s in range(7)],
        np.array([[1e6, 12.0, 0.2]]),
    )
    store.save_checkpoint(tmp_path, state)
    back = store.load_checkpoint(
        tmp_path, loop.State(0, z * 0, z[:, 0] * 0, opt, z, z[:, 0], [], z)
    )
    assert back.step == 7 and back.history == state.history
    for a, b in zip(
        (back.z, back.count, back.best_z, back.best_objective, back.start),
        (state.z, state.count, state.best_z, state.best_objective, state.start),
    ):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(np.asarray(back.opt_state.mu), np.asarray(opt.mu))


def jax_tree_scale(tree, f):
    import jax

    return jax.tree_util.tree_map(lambda a: a * f + 0.25 if a.dtype.kind == "f" else a, tree)


def test_a_graded_checkpoint_restores_the_progress(tmp_path):
    z = jnp.linspace(-1.0, 1.0, 41)
    opt = jax_tree_scale(optax.scale_by_adam().init(z), 3.0)
    goal = graded.Goal(0.5, 0.25, 0.03, 1.7e4, 450.0, (4e-4, 180.0))
    history = [
        {"step": 0, "hard_objective": 0.8, "hard_feasible": True, "smooth_objective": 0.7},
        {
            "step": 1,
            "hard_objective": 0.7,
            "hard_feasible": True,
            "smooth_objective": 0.65,
            "step_taken": False,  # a skipped step (non-finite gradient) stays counted
        },
        {"step": 2, "hard_objective": 0.6, "hard_feasible": False, "smooth_objective": None},
    ]
    at = graded.Progress(
        2,
        z,
        opt,
        jnp.array([0.0, 1.5]),
        history,
        [(0.8, 0, np.asarray(z))],
        9.8e5,
        9590,
        (goal, goal.__class__(**{**goal.__dict__, "weight": 1.0})),
    )
    # before the first feasible iterate there is no best yet
    graded.save_checkpoint(
        tmp_path, graded.Progress(1, z, opt, jnp.zeros(2), history[:1], [], 9.8e5, 9590, at.goals)
    )
    assert graded.load_checkpoint(tmp_path).best == []
    graded.save_checkpoint(tmp_path, at)
    back = graded.load_checkpoint(tmp_path)
    assert (back.step, back.k_uniform, back.search_steps) == (2, 9.8e5, 9590)
    assert back.history == history and back.goals == at.goals
    np.testing.assert_array_equal(back.z, np.asarray(z))
    np.testing.assert_array_equal(back.lam, [0.0, 1.5])
    assert back.best[0][:2] == (0.8, 0) and np.array_equal(back.best[0][2], np.asarray(z))
    np.testing.assert_array_equal(np.asarray(back.opt_state.nu), np.asarray(opt.nu))
    # a uniform run's checkpoint is not a graded one's
    z2 = np.array([[0.3, -1.2]])
    o2 = optax.scale_by_adam().init(jnp.asarray(z2[0]))
    store.save_checkpoint(
        tmp_path, loop.State(1, z2, np.array([2.0]), o2, z2, np.array([1.0]), [], z2)
    )
    with pytest.raises(ValueError, match="not a graded run's checkpoint"):
        graded.load_checkpoint(tmp_path)


def test_run_json_carries_its_format_and_resume_refuses_another(tmp_path):
    assert store.run_format({"format": store.RUN_FORMAT}) == store.RUN_FORMAT
    assert store.run_format({"refs": [1.0] * 7}) == 1  # written before the key existed
    assert store.run_format({"layout": "graded"}) == 1
    assert store.run_format({"refs": [1.0] * 5}) == 0  # an older optimiser's
    store.check_run_format({"format": store.RUN_FORMAT}, tmp_path)
    with pytest.raises(ValueError, match=r"run.json is format 0, this optimiser reads format 1"):
        store.check_run_format({"refs": [1.0] * 5}, tmp_path)
    with pytest.raises(ValueError, match="format 2"):
        store.check_run_format({"format": 2}, tmp_path)
