import jax
import pytest

jax.config.update("jax_enable_x64", True)

from sepjax.config import Config  # noqa: E402


def make_params(*overrides, **kw):
    """Params from the default config with ``section.key=value`` overrides."""
    return Config.load(None, list(overrides)).params(**kw)[0]


@pytest.fixture(scope="session")
def hard_params():
    return make_params('sim.contact="hard"', "sim.duration=1.2")
