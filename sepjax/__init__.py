"""sepjax: differentiable simulation of a sub-vehicle's launch from a UUV's tube."""

import jax

jax.config.update("jax_enable_x64", True)

__version__ = "0.1.0"
