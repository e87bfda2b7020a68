"""The curated public API of ``import sepjax``."""

from importlib import metadata

import sepjax


def test_every_public_name_resolves_and_the_version_is_the_installed_one():
    assert all(hasattr(sepjax, name) for name in sepjax.__all__)
    assert sepjax.__version__ == metadata.version("sepjax")
    assert sepjax.simulate is sepjax.integrate.simulate and sepjax.Params is sepjax.params.Params


def test_a_run_through_the_top_level_names(tmp_path):
    params, _ = sepjax.load(None, ["sim.duration=0.05", "launch.time=0.02"])
    assert isinstance(params, sepjax.Params)
    result = sepjax.simulate(params)
    assert isinstance(result, sepjax.Result) and isinstance(result.metrics, sepjax.Metrics)
    assert sepjax.summary(result.metrics, params)["contact"] == "hard"
