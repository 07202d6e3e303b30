"""A swarm sharded over two processes with jax.distributed equals the one-process step.

Two local CPU processes form one mesh (JAX's gloo CPU collectives): the worlds are
sharded over the two processes' devices, each process checks its shards against the
whole batch stepped alone, and a sum over every world (a cross-process reduction)
against the same sum computed alone. The same code runs on a multi-host GPU cluster
with ``jax.distributed.initialize()`` reading the cluster's environment (no gloo line).
"""

import os
import socket
import subprocess
import sys

CHILD = r"""
import sys, numpy as np
pid, port = int(sys.argv[1]), sys.argv[2]
import jax
jax.config.update("jax_cpu_collectives_implementation", "gloo")
jax.distributed.initialize(f"127.0.0.1:{port}", num_processes=2, process_id=pid)
import jax.numpy as jnp
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P
from quadjax import swarm
from quadjax.dynamics import hover_omega, hover_state
from quadjax.params import load_params
p = load_params("crazyflie_x")
W, n = 8, 4
rng = np.random.default_rng(0)
pos = rng.uniform(-0.2, 0.2, (W, n, 3)) + np.array([0, 0, 1.0])
x_np = np.asarray(jax.vmap(jax.vmap(lambda c: hover_state(p, c)))(jnp.asarray(pos, jnp.float32)))
u_np = np.broadcast_to(np.asarray(hover_omega(p)), (W, n, 4)).copy()
cfg = swarm.SwarmConfig(contact=True, downwash=True)
mesh = Mesh(np.array(jax.devices()), ("worlds",))
sh = NamedSharding(mesh, P("worlds"))
x = jax.make_array_from_callback(x_np.shape, sh, lambda i: x_np[i])
u = jax.make_array_from_callback(u_np.shape, sh, lambda i: u_np[i])
step = jax.jit(lambda x, u: swarm.step(x, u, p, 0.005, cfg))
out = step(x, u)
replicated = NamedSharding(mesh, P())
vz_sum = lambda x, u: jnp.sum(swarm.step(x, u, p, 0.005, cfg)[..., 9])
total = jax.jit(vz_sum, out_shardings=replicated)(x, u)  # an all-reduce over processes
want = np.asarray(swarm.step(jnp.asarray(x_np), jnp.asarray(u_np), p, 0.005, cfg))
for shard in out.addressable_shards:
    np.testing.assert_allclose(np.asarray(shard.data), want[shard.index], rtol=1e-6, atol=1e-7)
np.testing.assert_allclose(float(total), want[..., 9].sum(), rtol=1e-5, atol=1e-6)
print("DIST-OK", pid, jax.process_count(), len(jax.devices()), len(out.addressable_shards))
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_processes_step_one_sharded_swarm(tmp_path):
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    port = str(_free_port())
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "TF_CPP_MIN_LOG_LEVEL": "3"}
    procs = [
        subprocess.Popen(
            [sys.executable, str(script), str(pid), port],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=env,
        )
        for pid in (0, 1)
    ]
    outs = [p.communicate(timeout=300)[0] for p in procs]
    for pid, (proc, out) in enumerate(zip(procs, outs, strict=True)):
        assert proc.returncode == 0, out[-3000:]
        assert f"DIST-OK {pid} 2 2 1" in out, out[-3000:]
