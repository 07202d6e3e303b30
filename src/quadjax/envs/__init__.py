"""Learning tasks built on the core simulator.

``quadjax.envs.hover`` holds the hover task as pure JAX functions. Framework wrappers
(Brax, Gymnasium, stable-baselines3) import their frameworks lazily, so this package needs
only JAX.
"""

from quadjax.envs import hover

__all__ = ["hover"]
