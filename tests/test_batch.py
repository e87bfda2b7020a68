"""Batch API: vmap equals a loop, sharding equals one device, a broken sample is flagged."""

import os
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest
from conftest import SHORT, make_params

from sepjax import batch, integrate
from sepjax import metrics as mx
from sepjax.params import common_slots


@pytest.fixture(scope="module")
def family():
    ks = (2.5e5, 5e5, 1e6)
    ns = (10, 15, 20)
    # three counts in one batch: every layout built for the 20 slots of the largest
    return common_slots(
        [
            make_params(
                *SHORT, 'sim.contact="hard"', f"gaskets.stiffness={k}", f"gaskets.count={n}"
            )
            for k, n in zip(ks, ns)
        ]
    )


@pytest.mark.slow
def test_a_batch_equals_a_loop_of_single_runs(family):
    res = batch.evaluate(batch.stack(family), chunk=2)  # two chunks, the last one padded
    assert res.ok.all()
    for i, p in enumerate(family):
        single = integrate.simulate(p).metrics
        for name, a, b in zip(single._fields, single, res.sample(i)):
            np.testing.assert_allclose(b, np.asarray(a), rtol=1e-12, atol=1e-12, err_msg=name)


@pytest.mark.slow
def test_a_broken_sample_is_flagged_and_the_others_are_intact(family):
    # A NaN stiffness skips validation (as inside jit) and poisons that rollout alone.
    # (5e9 N/m, far past the RK4 bound, used to blow up too; on the calibrated
    # geometry the first stiff contact throws the body clear and it stays finite.)
    def stiff(path, x):
        return np.nan if [k.name for k in path[-2:]] == ["gaskets", "stiffness"] else x

    broken = jax.tree_util.tree_map_with_path(stiff, family[1])
    # chunk 2, as the other batch tests: one compiled program serves them all
    res = batch.evaluate(batch.stack([family[0], broken, family[2]]), chunk=2)
    assert list(res.status) == [mx.OK, mx.NONFINITE, mx.OK]
    good = batch.evaluate(batch.stack([family[0], family[2]]), chunk=2)
    for name, a, b in zip(res.metrics._fields, res.metrics, good.metrics):
        np.testing.assert_array_equal(np.asarray(a)[[0, 2]], np.asarray(b), err_msg=name)


def test_samples_that_differ_in_a_static_setting_are_refused(family):
    other = make_params(*SHORT, 'sim.contact="smooth"')
    with pytest.raises(ValueError, match="static setting"):
        batch.stack([family[0], other])


SHARDED = textwrap.dedent("""
    import jax, numpy as np
    jax.config.update("jax_enable_x64", True)
    from sepjax import batch
    from sepjax.case import prepare
    from sepjax.config import Config
    ps = [prepare(Config.load(None, [*{short!r}, 'sim.contact="hard"', f"gaskets.stiffness={{k}}"]))[0]
          for k in (2e5, 4e5, 8e5)]
    assert len(jax.devices()) == 2
    b = batch.stack(ps)
    two = batch.evaluate(b, chunk=4)
    one = batch.evaluate(b, chunk=4, devices=jax.devices()[:1])
    for name, a, c in zip(two.metrics._fields, two.metrics, one.metrics):
        np.testing.assert_allclose(a, c, rtol=1e-12, atol=1e-12, err_msg=name)
    print("SHARDED-OK", len(ps))

    # spread: 3 rows over 2 devices, padded and cut back along out_axis; a
    # reduction (out_axis None) of rows that do not divide is left whole.
    import jax.numpy as jnp
    seen = []
    def traced(f):
        g = jax.jit(f)
        def call(*a):
            seen.append(a[0].sharding.spec)
            return g(*a)
        return call
    x, y = np.arange(3.0), 2.0
    got = batch.spread(traced(lambda x, y: (x * y, x + y)), (x, y), (True, False))
    np.testing.assert_array_equal(got[0], x * y)
    np.testing.assert_array_equal(got[1], x + y)
    two = batch.spread(traced(lambda x, y: jnp.stack([x, x + y])), (x, y), (True, False), out_axis=1)
    np.testing.assert_array_equal(two, np.stack([x, x + y]))
    total = traced(lambda x, y: jnp.sum(x) * y)
    assert float(batch.spread(total, (x, y), (True, False), out_axis=None)) == 6.0
    assert float(batch.spread(total, (np.arange(4.0), y), (True, False), out_axis=None)) == 12.0
    assert [tuple(s) for s in seen] == [("batch",), ("batch",), (), ("batch",)], seen
    # one chosen device that is not the default one is used, not skipped
    placed, plus = [], jax.jit(lambda x: x + 1.0)
    def where(x):
        placed.append(x.devices())
        return plus(x)
    out = batch.spread(where, (x,), (True,), devices=jax.devices()[1:])
    np.testing.assert_array_equal(out, x + 1.0)
    assert placed == [{{jax.devices()[1]}}], placed
    print("SPREAD-OK")
""")


@pytest.mark.slow
def test_sharded_over_two_host_devices_equals_one_device():
    """batch.evaluate, and batch.spread for any jitted batch."""
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    code = SHARDED.format(short=SHORT)
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert "SHARDED-OK 3" in out.stdout and "SPREAD-OK" in out.stdout
