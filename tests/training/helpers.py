"""Tiny training configs for the tests (seconds, not minutes)."""

import copy

TINY_ENV = {"episode_seconds": 0.2, "w_pos_fine": 1.0}


def tiny_config(trainer="brax", task="hover", **ppo):
    if trainer == "brax":
        p = dict(
            num_timesteps=400,
            num_envs=8,
            batch_size=8,
            num_minibatches=2,
            unroll_length=5,
            num_evals=3,
            num_eval_envs=8,
        )
    else:
        p = dict(num_timesteps=256, num_envs=8, n_steps=16, batch_size=64, n_epochs=1)
    p.update(ppo)
    return copy.deepcopy(
        {
            "trainer": trainer,
            "task": task,
            "seed": 0,
            "env": {"params": "crazyflie_x", "options": dict(TINY_ENV)},
            "network": {"policy_hidden": [8], "value_hidden": [8]},
            "ppo": p,
            "eval": {"episodes": 8, "seed": 1},
        }
    )
