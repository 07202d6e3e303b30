"""Brax's own APG (``brax.training.agents.apg.train``) on the quadjax hover task.

    python benchmarks/bench_brax_apg.py [--updates 300] [--envs 256] [--horizon 32]
        [--episodes 1000] [--set KEY=VALUE ...]

Truncated backpropagation through time over ``horizon``-step windows, no value function:
the baseline the quadjax APG trainer (``trainer: apg``) was built to beat. Trains from
the ``hover_apg`` config's env (``--set env.options.X=...`` changes it), then flies the
final policy (the mean action) and the geometric controller on the same evaluation
episodes, and prints wall-clock (compilation included), success and crash rates.
"""

import argparse
import functools
import sys
import time


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--updates", type=int, default=300)
    ap.add_argument("--envs", type=int, default=256)
    ap.add_argument("--horizon", type=int, default=32)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    args = ap.parse_args()
    t0 = time.time()

    import jax
    from brax.training.agents.apg import networks as apg_networks
    from brax.training.agents.apg import train as brax_apg

    import quadjax.envs.brax_env as brax_env
    from quadjax.training.config import load_config, make_env
    from quadjax.training.evaluation import baseline_action, evaluate, summarize

    cfg = load_config("hover_apg", args.overrides)
    quad = make_env(cfg)
    env = brax_env.QuadjaxBraxEnv(cfg.task, config=quad.config, params=cfg.env.params)
    factory = functools.partial(
        apg_networks.make_apg_networks, hidden_layer_sizes=tuple(cfg.network.policy_hidden)
    )
    make_policy, params, _ = brax_apg.train(
        environment=env,
        episode_length=env.episode_length,
        policy_updates=args.updates,
        horizon_length=args.horizon,
        num_envs=args.envs,
        learning_rate=args.lr,
        max_gradient_norm=1.0,
        normalize_observations=True,
        network_factory=factory,
        seed=cfg.seed,
        num_evals=2,
        num_eval_envs=16,
    )
    wall = time.time() - t0
    policy = make_policy(params, deterministic=True)
    key = jax.random.PRNGKey(0)

    def act(obs, state):
        return policy(obs, key)[0]

    mine = summarize(evaluate(quad, act, args.episodes, 12345), cfg.task)
    base = summarize(evaluate(quad, baseline_action(quad), args.episodes, 12345), cfg.task)
    steps = args.updates * args.envs * args.horizon
    print(
        f"Brax APG: {args.updates} updates x {args.envs} envs x {args.horizon} steps "
        f"({steps:,} env steps) in {wall:.1f} s (start-up and compilation included): "
        f"success {mine['success_rate']:.3f}, crash {mine['crash_rate']:.3f}; geometric "
        f"{base['success_rate']:.3f} / {base['crash_rate']:.3f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
