"""CFD tables: polynomial fits of the UUV's coefficients, the sub-vehicle's c_n(α) table."""

import json
import tomllib
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import SHORT, make_params

from sepjax import hydro
from sepjax.commands import cli
from sepjax.integrate import simulate

DATA = Path(__file__).resolve().parent.parent / "data"


def _write(path, alpha_deg, cols, header=None):
    header = header or ["alpha_deg", *cols]
    rows = [",".join(header)]
    for i, a in enumerate(alpha_deg):
        rows.append(",".join([repr(float(a)), *(repr(float(cols[c][i])) for c in cols)]))
    path.write_text("\n".join(rows) + "\n")
    return path


TRUE = {"cl": [0.01, 1.9, -0.4, 2.5], "cd": [0.06975, 0.02, 1.5, -0.3], "cm": [0.0, 1.2, 0.1, -0.8]}


def _table(tmp_path, noise=0.0, n=41, seed=0):
    a = np.linspace(-20, 20, n)
    rng = np.random.default_rng(seed)
    cols = {
        c: np.polynomial.polynomial.polyval(np.radians(a), TRUE[c]) + noise * rng.normal(size=n)
        for c in TRUE
    }
    return _write(tmp_path / "cfd.csv", a, cols)


def test_fit_recovers_a_noiseless_cubic_exactly(tmp_path):
    f = hydro.fit(_table(tmp_path), 3)
    for c in TRUE:
        np.testing.assert_allclose(f[c], TRUE[c], rtol=0, atol=1e-10)
        assert f["rms"][c] < 1e-12


def test_fit_of_a_noisy_table_is_within_its_noise(tmp_path):
    sigma = 0.01
    f = hydro.fit(_table(tmp_path, noise=sigma, n=201), 3)
    a = np.radians(np.linspace(-20, 20, 500))
    for c in TRUE:
        err = np.polynomial.polynomial.polyval(a, f[c]) - np.polynomial.polynomial.polyval(
            a, TRUE[c]
        )
        assert np.max(np.abs(err)) < sigma  # the fit's error is a fraction of the noise
        assert f["rms"][c] == pytest.approx(sigma, rel=0.2)


def test_fit_hydro_prints_toml_lines_and_json_and_plots(tmp_path, capsys):
    path = _table(tmp_path)
    assert cli.main(["fit-hydro", str(path), "--out", str(tmp_path / "fig")]) == 0
    toml = tomllib.loads(capsys.readouterr().out)
    np.testing.assert_allclose(toml["uuv"]["cl"], TRUE["cl"], atol=1e-10)
    assert (tmp_path / "fig" / "hydro_fit.png").stat().st_size > 0
    assert cli.main(["fit-hydro", str(path), "--json", "--degree", "2"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"cl", "cd", "cm", "rms"} and len(out["cl"]) == 3


@pytest.mark.parametrize(
    "text, needle",
    [
        ("alpha_deg,cl,cd\n0,1,2\n", "row 1 (header): missing column(s) cm"),
        ("alpha_deg,cl,cd,cm\n0,1,2,3\n2,1,x,3\n", "row 3: cd = 'x' is not a number"),
        (
            "alpha_deg,cl,cd,cm\n0,1,2,3\n2,1,2,3\n",
            "only 2 data rows; a degree-3 fit needs at least 4",
        ),
        (
            "alpha_deg,cl,cd,cm\n0,1,2,3\n2,1,2,3\n0,1,2,3\n4,1,2,3\n",
            "row 4: alpha_deg = 0 is repeated",
        ),
    ],
)
def test_bad_tables_get_one_line_naming_the_file_and_row(tmp_path, capsys, text, needle):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    assert cli.main(["fit-hydro", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert str(path) in err and needle in err and "\n" not in err


@pytest.mark.slow
def test_monotone_cubic_is_c1_monotone_and_differentiable():
    a = np.array([-30.0, -10.0, 0.0, 5.0, 20.0, 40.0])
    cn = np.array([-1.0, -0.5, 0.0, 0.05, 0.9, 1.0])  # monotone data
    t = hydro.CnTable(np.radians(a), cn, hydro.pchip_slopes(np.radians(a), cn))
    x = np.radians(np.linspace(-30, 40, 4001))
    y = np.asarray(t(jnp.asarray(x)))
    assert np.all(np.diff(y) >= -1e-15)  # no overshoot
    np.testing.assert_allclose(np.asarray(t(jnp.asarray(np.radians(a)))), cn, atol=1e-15)
    d = jax.vmap(jax.grad(t))
    for node in np.radians(a[1:-1]):  # the derivative is continuous across every node
        left, right = d(jnp.array([node - 1e-9, node + 1e-9]))
        assert float(left) == pytest.approx(float(right), abs=1e-6)
    h = 1e-6
    x0 = jnp.array(np.radians(12.3))
    assert float(jax.grad(t)(x0)) == pytest.approx(
        float((t(x0 + h) - t(x0 - h)) / (2 * h)), rel=1e-6
    )


@pytest.mark.slow
def test_default_law_as_a_table_reproduces_the_default_rollout(tmp_path):
    a, cn = hydro.default_law_table(1.2, step_deg=0.25)
    path = _write(tmp_path / "cn.csv", a, {"cn": cn})
    for mode in ("hard", "smooth"):  # the law's runs share the other tests' programs
        p = make_params(*SHORT, f'sim.contact="{mode}"')
        q = make_params(*SHORT, f'sim.contact="{mode}"', f'sub.normal_coefficient_table="{path}"')
        ya, yb = np.asarray(simulate(p).trajectory.y), np.asarray(simulate(q).trajectory.y)
        span = np.ptp(ya, axis=0)
        assert np.max(np.abs(ya - yb) / np.where(span > 0, span, 1)) < 1e-6


@pytest.mark.slow
def test_gradients_through_the_table_are_finite_and_match_fd(tmp_path):
    from sepjax import kinematics as kin
    from sepjax.integrate import rollout

    path = tmp_path / "cn.csv"
    path.write_text(open(DATA / "sub_normal_coefficient_synthetic.csv").read())
    p = make_params(
        "sim.duration=1.2", f'sub.normal_coefficient_table="{path}"', 'sim.contact="smooth"'
    )

    def pitch_after_exit(k):
        q = p.replace(gaskets=p.gaskets.replace(stiffness=k))
        return jnp.abs(kin.part(rollout(q).final_state, "eta2"))

    # one compiled program gives the value (for the differences) and the derivative
    value_and_slope = jax.jit(lambda k: jax.jvp(pitch_after_exit, (k,), (jnp.ones(()),)))
    g = float(value_and_slope(5e5)[1])
    f = lambda k: float(value_and_slope(k)[0])  # noqa: E731
    fd = (f(5e5 * (1 + 1e-6)) - f(5e5 * (1 - 1e-6))) / (1e-6 * 1e6)
    assert np.isfinite(g) and g == pytest.approx(fd, rel=1e-4)


@pytest.mark.slow
def test_a_relative_table_path_follows_the_config_and_written_configs_find_it(
    tmp_path, monkeypatch
):
    folder = tmp_path / "case"
    folder.mkdir()
    (folder / "cn.csv").write_text(open(DATA / "sub_normal_coefficient_synthetic.csv").read())
    (folder / "case.toml").write_text(
        '[sub]\nnormal_coefficient_table = "cn.csv"\n[sim]\nduration = 1.1\n'
    )
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "run"
    assert cli.main(["simulate", str(folder / "case.toml"), "--out", str(out)]) == 0
    assert (out / "normal_coefficient.png").stat().st_size > 0
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert cli.main(["simulate", str(out / "config.toml"), "--out", "again", "--no-plots"]) == 0
    a = np.load(out / "trajectory.npz")["q"]
    b = np.load(elsewhere / "again" / "trajectory.npz")["q"]
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
