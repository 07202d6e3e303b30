"""Draw docs/img/quadjax.png: drones recovering to a hover target and one tracking the
figure-eight, all flown by quadjax with the geometric controller.

    python docs/figure.py
"""

import jax
import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import quadjax as qj
from quadjax.controllers import geometric_control
from quadjax.envs import QuadEnv
from quadjax.tasks.track import figure_eight, reference

params = qj.load_params("crazyflie_x")
env = QuadEnv("hover", p_at_target=0.0, max_tilt_deg=60.0)
_, states = env.reset_batch(jax.random.PRNGKey(4), 12)
dt = 0.002


def fly(x, ref_fn, steps):
    def body(x, t):
        p, v, a = ref_fn(t * dt)
        u = jax.vmap(lambda x: geometric_control(x, params, p, v, a))(x)
        x = jax.vmap(lambda x, u: qj.step(x, u, params, dt))(x, u)
        return x, x[:, :3]

    return np.asarray(jax.lax.scan(body, x, jnp.arange(steps))[1])


zero = jnp.zeros(3)
hover = fly(states.x, lambda t: (zero, zero, zero), 1500)
ref = figure_eight(center=(0.0, 0.0, 1.0))
track_x0 = qj.hover_state(params, reference(ref, 0.0)[0])[None]
track = fly(track_x0, lambda t: reference(ref, t), 6000)[1500:]  # after the first 3 s

fig = plt.figure(figsize=(9, 4.2))
ax = fig.add_subplot(1, 2, 1, projection="3d")
for k in range(hover.shape[1]):
    ax.plot(*hover[:, k].T, lw=1.0)
    ax.scatter(*hover[0, k], s=10, c="k")
ax.scatter(0, 0, 0, marker="*", s=120, c="r")
ax.set_title("12 recoveries to a hover target (3 s)")
ax = fig.add_subplot(1, 2, 2, projection="3d")
ts = np.linspace(0, 6, 300)
r = np.asarray(jax.vmap(lambda t: reference(ref, t)[0])(ts))
ax.plot(*r.T, "r--", lw=1.0, label="reference")
ax.plot(*track[:, 0].T, lw=1.2, label="flown")
ax.set_zlim(0.8, 1.2)
ax.set_title("figure-eight tracking (3-12 s)")
ax.legend(fontsize=8)
for a in fig.axes:
    a.set_xlabel("x (m)")
    a.set_ylabel("y (m)")
    a.set_zlabel("z (m)")
fig.tight_layout()
fig.savefig("docs/img/quadjax.png", dpi=80)
print("wrote docs/img/quadjax.png")
