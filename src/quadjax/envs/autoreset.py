"""The one auto-reset of quadjax: where an episode ended, the next one's first step.

Every adapter and trainer that restarts episodes calls :func:`auto_reset`: the
Gymnasium and SB3 vector envs (through :meth:`~quadjax.envs.QuadEnv.step_autoreset_batch`),
gymnax (:meth:`~quadjax.envs.gymnax_env.QuadjaxGymnaxEnv.step`), Brax training
(:class:`~quadjax.envs.brax_env.AutoResetWrapper`) and the APG and BPTT trainers. Its two
modes, as Gymnasium names them, are a matter of which mask it is given: the episodes
that ended on this step (same step), or those that ended on the previous one (next
step, :meth:`~quadjax.envs.QuadEnv.step_autoreset_batch`).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import jax
import jax.numpy as jnp

__all__ = ["auto_reset", "where_rows"]


def where_rows(mask, a, b):
    """Per-row select over pytrees with a leading batch axis: ``a`` where ``mask``, else ``b``.

    ``mask`` is a scalar (one drone) or has the leading axis.
    """

    def pick(x, y):
        return jnp.where(mask.reshape(mask.shape + (1,) * (x.ndim - mask.ndim)), x, y)

    return jax.tree_util.tree_map(pick, a, b)


def auto_reset(done, stepped, fresh, keys=None, max_resets: int | None = None):
    """``stepped`` with the rows where ``done`` replaced by a fresh start.

    Args:
        done: where an episode needs its next start: a bool per row (leading axis), or
            one bool (one drone).
        stepped: the pytree after the step, e.g. ``(obs, state)``.
        fresh: the starts: either ready ones (a pytree shaped like ``stepped``, e.g.
            drawn once per training window), or a function ``draw(key) -> start`` of
            ONE drone, called with ``keys`` (one per row).
        keys: the key of each row's next start, when ``fresh`` is a function.
        max_resets: with a function and rows, starts drawn per batch (default: a 16th
            of the rows, rounded up). Starts are drawn only for the rows that need one,
            that many at a time: none on a step where no episode ends, and each row's
            start depends only on its key, so the result is that of drawing for all.
    """
    if not callable(fresh):
        return where_rows(done, fresh, stepped)
    if jnp.ndim(done) == 0:  # one drone: draw only if its episode ended
        return jax.lax.cond(done, lambda: fresh(keys), lambda: stepped)
    n = done.shape[0]
    k = min(max_resets or math.ceil(n / 16), n)
    draw: Callable = jax.vmap(fresh)

    def more(carry):
        return jnp.any(carry[0])

    def next_few(carry):  # the first k rows still waiting for a start
        waiting, out = carry
        rows = jnp.nonzero(waiting, size=k, fill_value=n)[0]  # n: no row (dropped)
        new = draw(keys[jnp.minimum(rows, n - 1)])
        out = jax.tree.map(lambda x, y: x.at[rows].set(y, mode="drop"), out, new)
        return waiting.at[rows].set(False, mode="drop"), out

    return jax.lax.while_loop(more, next_few, (done, stepped))[1]
