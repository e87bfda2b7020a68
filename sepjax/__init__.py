"""sepjax: differentiable simulation of a sub-vehicle's launch from a UUV's tube.

Importing sepjax changes no JAX setting. It computes in float64: enable it
with ``jax.config.update("jax_enable_x64", True)`` (or JAX_ENABLE_X64=1)
before building parameters; the ``sepjax`` and ``python -m optimize``
commands do this themselves.
"""

from importlib import metadata as _metadata

# The version is declared once, in pyproject.toml; an uninstalled checkout has none.
try:
    __version__ = _metadata.version("sepjax")
except _metadata.PackageNotFoundError:  # pragma: no cover
    __version__ = "0+unknown"

# The public API: a config, its Params, one run, a batch, and their result types.
# (The commands live in sepjax.commands.cli and python -m optimize.)
from sepjax.batch import BatchResult, evaluate, stack  # noqa: E402
from sepjax.case import load, prepare  # noqa: E402
from sepjax.config import Config, ConfigError  # noqa: E402
from sepjax.integrate import Result, rollout, simulate  # noqa: E402
from sepjax.metrics import Metrics, summary  # noqa: E402
from sepjax.params import Params  # noqa: E402

__all__ = [
    "__version__",
    "BatchResult",
    "Config",
    "ConfigError",
    "Metrics",
    "Params",
    "Result",
    "evaluate",
    "load",
    "prepare",
    "rollout",
    "simulate",
    "stack",
    "summary",
]
