"""Parameter-shared Brax PPO on the swap task, against the potential-field baseline.

    python benchmarks/bench_swarm_ppo.py [--seeds 0 1 2] [--steps 20000000]
        [--drones 8] [--episodes 64] [--set KEY=VALUE] [--net KEY=VALUE]
        [--stage STEPS:LR] [--select N] [--save DIR] [--restore DIR]

Every drone is a batch row of one shared policy (``quadjax.envs.swarm_brax``). After
training, the deterministic policy and the baseline fly the same ``--episodes`` swap
episodes (``quadjax.tasks.swarm.rollout``): success (no collision, every drone within
10 cm of its target and slower than 0.1 m/s at the end), the share of episodes with a
collision, the median final distance to the target over every drone, and the smallest
separation. ``--select N`` keeps the best of N checkpoints, scored on other episodes
(seed 2024). Prints the wall-clock of each run with a NumPy reference.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import jax
import numpy as np


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--steps", type=int, default=20_000_000)
    ap.add_argument("--drones", type=int, default=8)
    ap.add_argument("--worlds", type=int, default=64)
    ap.add_argument("--episodes", type=int, default=64)
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--action-mode", default="thrust_torque")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a swap task option, e.g. reward.w_progress=20 (repeatable)",
    )
    ap.add_argument(
        "--net",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an argument of Brax's make_ppo_networks, e.g. distribution_type=normal",
    )
    ap.add_argument(
        "--stage",
        metavar="STEPS:LR",
        help="then train STEPS more drone-steps from the result at learning rate LR",
    )
    ap.add_argument(
        "--select",
        type=int,
        default=0,
        metavar="N",
        help="keep the best of N checkpoints of the (last) training, scored on "
        "--select-episodes other swap episodes",
    )
    ap.add_argument("--select-episodes", type=int, default=64)
    ap.add_argument(
        "--restore",
        metavar="DIR",
        help="start each seed from DIR/seed_S.pkl (a --save of an earlier run)",
    )
    ap.add_argument("--save", metavar="DIR", help="write each seed's policy to DIR/seed_S.pkl")
    args = ap.parse_args()
    stage = None
    if args.stage:
        steps, _, lr = args.stage.partition(":")
        stage = (int(float(steps)), float(lr))
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_apg_gradients import numpy_reference

    from quadjax.optional import require

    ppo = require("brax.training.agents.ppo.train", "this benchmark")
    networks = require("brax.training.agents.ppo.networks", "this benchmark")
    from quadjax.envs.swarm_brax import SwarmRowsEnv, wrap_swarm_for_training
    from quadjax.tasks import swarm

    print(f"NumPy reference: {numpy_reference():.2f} s")
    options = dict(
        task="swap",
        num_drones=args.drones,
        episode_seconds=6.0,
        plant={"control_dt": 0.02, "substeps": 4, "action_mode": args.action_mode},
    )
    for item in args.set:
        key, _, value = item.partition("=")
        section, _, name = key.rpartition(".")
        target = options.setdefault(section, {}) if section else options
        target[name] = yaml_value(value)
    env = SwarmRowsEnv(**options)
    cfg, params = env.config, env.params
    keys = jax.random.split(jax.random.PRNGKey(1000), args.episodes)

    def evaluate(act, cfg=cfg):
        out = jax.jit(jax.vmap(lambda k: swarm.rollout(k, params, cfg, act)))(keys)
        return swap_summary(out)

    base_cfg = baseline_task(cfg)
    base = evaluate(lambda obs, s: swarm.baseline_actions(s, base_cfg), base_cfg)
    print(f"baseline: {base}")

    net_options = {}
    for item in args.net:
        key, _, value = item.partition("=")
        net_options[key] = yaml_value(value)

    def make_net(*a, **k):
        return networks.make_ppo_networks(
            *a,
            policy_hidden_layer_sizes=(64, 64),
            value_hidden_layer_sizes=(64, 64),
            **net_options,
            **k,
        )

    def train(seed, steps, lr, restore, checkpoints=0):
        kept = []

        def keep(_step, _make_policy, p):
            kept.append(jax.device_get(p))

        make_policy, ppo_params, _ = ppo.train(
            environment=env,
            num_timesteps=steps,
            episode_length=env.episode_length,
            num_envs=args.worlds * args.drones,
            batch_size=args.worlds * args.drones,
            num_minibatches=8,
            unroll_length=20,
            num_updates_per_batch=4,
            learning_rate=lr,
            entropy_cost=1e-3,
            discounting=0.99,
            reward_scaling=0.1,
            normalize_observations=True,
            max_grad_norm=1.0,
            num_evals=max(checkpoints, 1) + 1,
            run_evals=False,
            policy_params_fn=keep,
            num_eval_envs=args.worlds * args.drones,
            network_factory=make_net,
            wrap_env_fn=wrap_swarm_for_training,
            seed=seed,
            restore_params=restore,
        )
        if checkpoints:
            ppo_params = select(make_policy, kept[1:])
        return make_policy, ppo_params

    select_keys = jax.random.split(jax.random.PRNGKey(2024), args.select_episodes)

    def select(make_policy, candidates):
        """The candidate that flies the selection episodes best: success, then fewer
        collisions, then a smaller median error (one compiled evaluation for all)."""

        @jax.jit
        def fly(p):
            policy = make_policy(p, deterministic=True)
            act = lambda obs, s: policy(obs, jax.random.PRNGKey(7))[0]  # noqa: E731
            return jax.vmap(lambda k: swarm.rollout(k, params, cfg, act))(select_keys)

        scores = []
        for i, p in enumerate(candidates):
            res = swap_summary(fly(p))
            scores.append((res["success"], -res["collided"], -res["median_error_cm"]))
            print(f"  checkpoint {i + 1}/{len(candidates)}: {res}")
        best = max(range(len(candidates)), key=lambda i: scores[i])
        print(f"  selected checkpoint {best + 1}")
        return candidates[best]

    for seed in args.seeds:
        t0 = time.perf_counter()
        first = 0 if stage else args.select
        restore = load_policy(Path(args.restore) / f"seed_{seed}.pkl") if args.restore else None
        make_policy, ppo_params = train(seed, args.steps, args.lr, restore, first)
        if stage is not None:  # from the first's weights and normaliser, at another rate
            make_policy, ppo_params = train(seed, stage[0], stage[1], ppo_params, args.select)
        wall = time.perf_counter() - t0
        policy = make_policy(ppo_params, deterministic=True)
        key = jax.random.PRNGKey(7)
        res = evaluate(lambda obs, s, policy=policy, key=key: policy(obs, key)[0])
        total = args.steps + (stage[0] if stage else 0)
        print(f"seed {seed}: {wall:.1f} s, {total:,} drone-steps: {res}")
        if args.save:
            save_policy(Path(args.save) / f"seed_{seed}.pkl", ppo_params)
    print(f"NumPy reference at the end: {numpy_reference():.2f} s")
    return 0


def save_policy(path: Path, ppo_params) -> None:
    """Pickle ``(normaliser, policy, value)`` parameters; refuses to overwrite a file."""
    import pickle

    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "xb") as f:
        pickle.dump(jax.device_get(ppo_params), f)


def load_policy(path: Path):
    """The parameters :func:`save_policy` wrote."""
    import pickle

    with open(path, "rb") as f:
        return pickle.load(f)


def swap_summary(out) -> dict:
    """The figures of :func:`quadjax.tasks.swarm.rollout`'s episodes that the tables give."""
    return {
        "success": float(np.mean(out["success"])),
        "collided": float(np.mean(out["collided"])),
        "median_error_cm": 100 * float(np.median(out["final_pos_error"])),
        "error_quartiles_cm": [
            round(100 * float(q), 1) for q in np.quantile(out["final_pos_error"], [0.25, 0.75])
        ],
        "ended_early": float(np.mean(out["terminated"])),
        "min_separation_m": float(np.min(out["min_separation"])),
    }


def baseline_task(cfg):
    """The task the baseline flies: it commands rotor speeds, so thrust-torque actions on
    the same episodes."""
    return dataclasses.replace(
        cfg, plant=dataclasses.replace(cfg.plant, action_mode="thrust_torque")
    )


def yaml_value(text: str):
    """A ``--set`` value as YAML reads it (numbers, booleans, strings)."""
    from ruamel.yaml import YAML

    return YAML(typ="safe").load(text)


if __name__ == "__main__":
    raise SystemExit(main())
