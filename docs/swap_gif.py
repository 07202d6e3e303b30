"""Draw docs/img/swap.gif: 8 Crazyflies swap places across a 1 m circle, flown by the
potential-field baseline (quadjax.controllers.avoidance) through the swap task.

    python docs/swap_gif.py
"""

from pathlib import Path

import jax

import quadjax as qj
from quadjax.render import save_gif
from quadjax.tasks import swarm

params = qj.load_params("crazyflie_x")
config = swarm.SwarmTaskConfig(task="swap", num_drones=8, episode_seconds=5.0)
obs, state = swarm.reset(jax.random.PRNGKey(0), params, config)


def body(state, key):
    out = swarm.step(key, state, swarm.baseline_actions(state, config), config)
    return out.state, (out.state.x, out.metrics["min_separation"], out.metrics["collisions"])


keys = jax.random.split(jax.random.PRNGKey(1), config.episode_steps)
last, (xs, sep, hits) = jax.jit(lambda s: jax.lax.scan(body, s, keys))(state)
print(f"smallest separation {float(sep[-1]):.3f} m, collisions {int(hits[-1])}")
out = Path(__file__).parent / "img" / "swap.gif"
save_gif(xs, params, out, ref=state.targets, dt=config.plant.control_dt, fps=10)
print(f"wrote {out} ({out.stat().st_size / 1e3:.0f} kB)")
