"""Policy-gradient norm and variance through the simulator against the window length.

    python benchmarks/bench_apg_gradients.py [--config hover_apg] [--run RUN]
        [--horizons 4 8 16 32 64 128] [--batches 8] [--envs 64] [--png PATH]
    python benchmarks/bench_apg_gradients.py --method bptt [--run RUN] [--discounts 1.0 0.98]

For each horizon H, the analytic gradient of the window's return with respect to the
policy weights. ``--method shac`` (default): the SHAC window's reward-to-go with no
value bootstrap (the target critic is zeroed, so this is plain backpropagation through
time) and episode ends cutting the gradient. ``--method bptt``: the shipped BPTT
trainer's window loss with its remedies on (the smooth cost, drones that fly far out
frozen, the per-step discount: once with each of ``--discounts``), and the same
gradients after the trainer's global-norm clip. Both use ``--batches`` independent
batches of ``--envs`` drones from the task's initial distribution. Prints per H: the
mean gradient norm, the relative variance ``E|g - mean g|^2 / |mean g|^2`` (how many
batches one step needs for a usable direction), the fraction of non-finite gradients and
the seconds per gradient (compile excluded), next to a NumPy reference (a fixed matrix
workload). ``--run`` uses a trained policy (APG or Brax checkpoint) instead of the
untrained initialisation. Writes a log-log plot (default docs/img/apg_gradients.png).
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def numpy_reference() -> float:
    """Seconds of a fixed NumPy workload (200 x 256x256 matmuls): the machine's pace."""
    rng = np.random.default_rng(0)
    a = rng.standard_normal((256, 256))
    t = time.perf_counter()
    for _ in range(200):
        a = np.tanh(a @ a.T / 256.0)
    return time.perf_counter() - t


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default="hover_apg")
    ap.add_argument("--method", choices=["shac", "bptt"], default="shac")
    ap.add_argument("--discounts", type=float, nargs="+", default=[1.0, 0.98])
    ap.add_argument("--run", help="a trained run whose policy to differentiate")
    ap.add_argument("--horizons", type=int, nargs="+", default=[4, 8, 16, 32, 64, 128])
    ap.add_argument("--batches", type=int, default=8)
    ap.add_argument("--envs", type=int, default=64)
    ap.add_argument("--png")
    args = ap.parse_args()
    if args.method == "bptt":
        return bptt_main(args)
    args.png = args.png or str(ROOT / "docs" / "img" / "apg_gradients.png")

    import jax
    import jax.numpy as jnp

    from quadjax.training import apg
    from quadjax.training.config import load_config, make_env
    from quadjax.training.policy import brax_networks

    ref = numpy_reference()
    rows = []
    for h in args.horizons:
        cfg = load_config(
            args.config,
            [f"apg.horizon={h}", f"apg.num_envs={args.envs}", "apg.critic_minibatches=1"],
        )
        env = make_env(cfg)
        nets = brax_networks(env.observation_size, env.action_size, cfg.network.model_dump())
        fns = apg._Functions(env, nets, cfg.apg, apg._plan(cfg.apg))
        st = jax.jit(fns.init)(jax.random.PRNGKey(0))
        if args.run:
            norm, policy = trained_policy(args.run)
            st = st._replace(norm=norm, policy=policy)
        zero = jax.tree_util.tree_map(jnp.zeros_like, st.target_value)
        st = st._replace(target_value=zero)

        @jax.jit
        def grad(key, st=st, fns=fns):
            k_start, k_fresh, k_roll = jax.random.split(key, 3)
            obs, env_state = fns.reset_all(k_start)
            s = st._replace(obs=obs, env=env_state)
            g = jax.grad(fns.rollout, has_aux=True)(s.policy, s, k_roll, fns.reset_all(k_fresh))[0]
            return jnp.concatenate([x.ravel() for x in jax.tree_util.tree_leaves(g)])

        gs, dt = sample_gradients(grad, args.batches)
        norm, rel_var, bad = gradient_stats(gs)
        rows.append((h, norm, rel_var, bad, dt))
        print(
            f"H={h:4d}  |grad| {norm:10.4g}  rel. variance {rel_var:10.4g}  "
            f"non-finite {bad:.2f}  {dt * 1e3:7.1f} ms/gradient",
            flush=True,
        )
    print(f"NumPy reference: {ref:.2f} s (same run)")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h = [r[0] for r in rows]
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.4))
    ax[0].loglog(h, [r[1] for r in rows], "o-")
    ax[0].set(xlabel="window length H (control steps)", ylabel="mean |gradient|")
    ax[1].loglog(h, [r[2] for r in rows], "o-", color="C1")
    ax[1].set(xlabel="window length H (control steps)", ylabel="relative variance")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
    what = "trained" if args.run else "untrained"
    fig.suptitle(f"Policy gradient through the simulator ({args.config}, {what} policy)")
    fig.tight_layout()
    Path(args.png).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.png, dpi=110)
    print(f"wrote {args.png}")
    return 0


def trained_policy(run):
    """``(normaliser, policy)`` of a run's (or checkpoint's) policy, Brax PPO's layout."""
    from quadjax.training.checkpoint import read_file, read_meta, resolve_checkpoint
    from quadjax.training.policy import brax_from_bytes

    ckpt = resolve_checkpoint(run)
    norm, policy, _ = brax_from_bytes(read_meta(ckpt), read_file(ckpt, "policy.msgpack"))
    return norm, policy


def sample_gradients(grad, batches: int):
    """``grad(key)`` on ``batches`` keys, stacked, and seconds per call (compile excluded)."""
    import jax

    keys = jax.random.split(jax.random.PRNGKey(1), batches)
    grad(keys[0]).block_until_ready()  # compile
    t = time.perf_counter()
    gs = np.stack([np.asarray(grad(k)) for k in keys])
    return gs, (time.perf_counter() - t) / batches


def gradient_stats(gs: np.ndarray):
    """Mean norm and relative variance of the finite rows of ``gs``, non-finite share."""
    finite = np.all(np.isfinite(gs), axis=1)
    g = gs[finite]
    if not len(g):
        return float("nan"), float("nan"), 1.0
    mean = g.mean(axis=0)
    norm = float(np.mean(np.linalg.norm(g, axis=1)))
    rel_var = float(np.mean(np.sum((g - mean) ** 2, axis=1)) / max(np.sum(mean**2), 1e-30))
    return norm, rel_var, float(1 - finite.mean())


def bptt_main(args) -> int:
    """The BPTT trainer's window gradient against H, for each discount: with the remedies."""
    import jax
    import jax.numpy as jnp

    from quadjax.training.apg import _training_env
    from quadjax.training.bptt import BPTTFunctions
    from quadjax.training.config import load_config, make_env
    from quadjax.training.policy import brax_networks

    png = args.png or str(ROOT / "docs" / "img" / "apg_gradients_bptt.png")
    ref = numpy_reference()
    rows = {}
    for disc in args.discounts:
        for h in args.horizons:
            over = [f"apg.horizon={h}", f"apg.num_envs={args.envs}", f"apg.discounting={disc}"]
            cfg = load_config(args.config, ["apg.method=bptt", *over])
            env = make_env(cfg)
            nets = brax_networks(env.observation_size, env.action_size, cfg.network.model_dump())
            fns = BPTTFunctions(_training_env(env, cfg.apg), nets, cfg.apg, 1, 1)
            st = fns.start(jax.random.PRNGKey(0))
            if args.run:
                norm, policy = trained_policy(args.run)
                st = st._replace(norm=norm, policy=policy)

            @jax.jit
            def grad(key, st=st, fns=fns):
                k_start, k_roll = jax.random.split(key)
                obs, env_state = fns._draw(k_start)
                s = st._replace(obs=obs[0], env=jax.tree_util.tree_map(lambda x: x[0], env_state))
                g = jax.grad(fns.window_loss, has_aux=True)(s.policy, s, k_roll)[0]
                return jnp.concatenate([x.ravel() for x in jax.tree_util.tree_leaves(g)])

            gs, dt = sample_gradients(grad, args.batches)
            clip = cfg.apg.max_grad_norm
            zeroed = np.where(np.isfinite(gs), gs, 0.0)  # as the trainer: zero_nans, then clip
            gn = np.linalg.norm(zeroed, axis=1, keepdims=True)
            clipped = zeroed * np.minimum(1.0, clip / gn)
            norm, rel_var, bad = gradient_stats(gs)
            _, rel_var_clip, _ = gradient_stats(clipped)
            rows.setdefault(disc, []).append((h, norm, rel_var, rel_var_clip, bad, dt))
            print(
                f"discount {disc:.3f} H={h:4d}  |grad| {norm:10.4g}  rel. variance "
                f"{rel_var:10.4g}  clipped to {clip:g}: {rel_var_clip:10.4g}  "
                f"non-finite {bad:.2f}  {dt * 1e3:7.1f} ms/gradient",
                flush=True,
            )
    print(f"NumPy reference: {ref:.2f} s (same run)")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(9, 3.4))
    for i, (disc, rs) in enumerate(rows.items()):
        h = [r[0] for r in rs]
        ax[0].loglog(h, [r[1] for r in rs], "o-", color=f"C{i}", label=f"discount {disc:g}")
        ax[1].loglog(h, [r[2] for r in rs], "o-", color=f"C{i}", label=f"discount {disc:g}")
        ax[1].loglog(h, [r[3] for r in rs], "s--", color=f"C{i}", label=f"{disc:g}, clipped")
    ax[0].set(xlabel="window length H (control steps)", ylabel="mean |gradient|")
    ax[1].set(xlabel="window length H (control steps)", ylabel="relative variance")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7)
    what = "trained" if args.run else "untrained"
    fig.suptitle(f"BPTT window gradient with the remedies on ({args.config}, {what} policy)")
    fig.tight_layout()
    Path(png).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    print(f"wrote {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
