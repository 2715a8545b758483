"""Train PPO (Stable-Baselines3) on ``usarteam/Rescue-v0`` and compare its coverage with a
random policy's on layouts it never trained on.

Needs the optional ``rl`` extra (``pip install -e ".[rl]"``: stable-baselines3 and torch;
a CPU build of torch is enough). Not part of ``make test``.

Every training episode runs on a fresh layout of the scene family (the env's default:
``reset()`` draws a new layout from the seeded generator, and SB3's vector env resets
without options). Every ``--eval-every`` steps the policy is run on ``--eval-layouts``
fixed layouts (seeds 10_000 + i: the training draw from 2**31 layouts practically never
meets them), stochastically as trained, and the coverage it reaches is logged beside a
uniform random policy's on the same layouts and seeds. The reward is the env's default
(``usarteam.envs.rewards.ExplorationReward``); the curve is written as a PNG.

    python examples/ppo_sb3.py --steps 60000 --out docs/figures/ppo_coverage.png
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import gymnasium
import numpy as np

import usarteam.envs  # noqa: F401  (registers usarteam/Rescue-v0)
from usarteam.envs import GYM_ID

EVAL_LAYOUT_BASE = 10_000


def make_env(scenario: str, max_steps: int) -> gymnasium.Env:
    """One training env: fresh layouts, the default reward."""
    return gymnasium.make(GYM_ID, scenario=scenario, max_steps=max_steps)


def evaluate(policy, scenario: str, max_steps: int, layouts: int, seed: int) -> dict:
    """Mean coverage, return and collisions of ``policy(obs, rng)`` on the eval layouts."""
    env = gymnasium.make(GYM_ID, scenario=scenario, max_steps=max_steps)
    cover, ret, coll = [], [], []
    for i in range(layouts):
        rng = np.random.default_rng(seed + i)
        obs, info = env.reset(seed=seed + i, options={"scene_seed": EVAL_LAYOUT_BASE + i})
        total, n_coll, done = 0.0, 0, False
        while not done:
            obs, rew, term, trunc, info = env.step(policy(obs, rng))
            total += rew
            n_coll += int(info["collided"])
            done = term or trunc
        cover.append(info["coverage"])
        ret.append(total)
        coll.append(n_coll)
    env.close()
    return {
        "coverage": float(np.mean(cover)),
        "coverage_sd": float(np.std(cover)),
        "return": float(np.mean(ret)),
        "collisions": float(np.mean(coll)),
    }


def plot_curve(curve: list[dict], base: dict, args: argparse.Namespace) -> None:
    """Coverage of PPO over training steps beside the random policy's (mean +- sd)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [c["steps"] for c in curve]
    mean = np.array([c["coverage"] for c in curve]) * 100
    sd = np.array([c["coverage_sd"] for c in curve]) * 100
    fig, ax = plt.subplots(figsize=(6.4, 3.8), dpi=110)
    ax.plot(steps, mean, "o-", color="tab:blue", label="PPO (MultiInputPolicy)")
    ax.fill_between(steps, mean - sd, mean + sd, color="tab:blue", alpha=0.2)
    ax.axhline(100 * base["coverage"], color="tab:red", ls="--", label="random policy")
    ax.axhspan(
        100 * (base["coverage"] - base["coverage_sd"]),
        100 * (base["coverage"] + base["coverage_sd"]),
        color="tab:red",
        alpha=0.1,
    )
    ax.set_xlabel("training steps")
    ax.set_ylabel(f"coverage after {args.max_steps} steps (%)")
    ax.set_title(f"PPO on usarteam/Rescue-v0 ({args.scenario}), {args.eval_layouts} unseen layouts")
    ax.legend(loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="cluttered-96")
    ap.add_argument("--steps", type=int, default=60_000, help="PPO training timesteps")
    ap.add_argument("--max-steps", type=int, default=200, help="env steps per episode")
    ap.add_argument("--envs", type=int, default=4, help="parallel training envs")
    ap.add_argument("--eval-every", type=int, default=10_000)
    ap.add_argument("--eval-layouts", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("ppo_coverage.png"), help="curve PNG")
    args = ap.parse_args(argv)
    try:
        import torch
        from stable_baselines3 import PPO
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.env_util import make_vec_env
    except ImportError as exc:
        print(f"examples/ppo_sb3.py needs the rl extra (pip install -e '.[rl]'): {exc}")
        return 2
    torch.set_num_threads(1)

    def random_policy(obs, rng):
        return int(rng.integers(6))

    base = evaluate(random_policy, args.scenario, args.max_steps, args.eval_layouts, args.seed)
    print(
        f"PPO on {args.scenario!r}, {args.envs} envs x {args.max_steps}-step episodes, "
        f"{args.steps} steps; eval on {args.eval_layouts} unseen layouts"
    )
    print(
        f"  random policy: coverage {100 * base['coverage']:5.1f} % "
        f"(sd {100 * base['coverage_sd']:.1f}), return {base['return']:7.2f}, "
        f"collisions {base['collisions']:.1f}"
    )
    curve: list[dict] = []

    vec = make_vec_env(
        lambda: make_env(args.scenario, args.max_steps), n_envs=args.envs, seed=args.seed
    )
    model = PPO(
        "MultiInputPolicy",
        vec,
        n_steps=256,
        batch_size=256,
        n_epochs=10,
        learning_rate=3e-4,
        gamma=0.99,
        ent_coef=0.01,
        seed=args.seed,
        device="cpu",
        verbose=0,
    )

    def ppo_policy(obs, rng):
        act, _ = model.predict(obs, deterministic=False)
        return int(act)

    start = time.process_time()

    def log_eval(steps: int) -> None:
        model.set_random_seed(args.seed + 1)  # the eval's action noise, fixed per point
        res = evaluate(ppo_policy, args.scenario, args.max_steps, args.eval_layouts, args.seed)
        res["steps"] = steps
        res["cpu_s"] = time.process_time() - start
        curve.append(res)
        print(
            f"  step {steps:7d}  coverage {100 * res['coverage']:5.1f} % "
            f"(sd {100 * res['coverage_sd']:.1f})  return {res['return']:7.2f}  "
            f"collisions {res['collisions']:5.1f}  cpu {res['cpu_s']:6.0f} s",
            flush=True,
        )

    class Evaluator(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.next = args.eval_every

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next:
                log_eval(self.num_timesteps)
                self.next += args.eval_every
            return True

    def save() -> None:
        plot_curve(curve, base, args)
        result = {"args": {k: str(v) for k, v in vars(args).items()}, "random": base, "ppo": curve}
        args.out.with_suffix(".json").write_text(json.dumps(result, indent=1), encoding="utf-8")

    log_eval(0)
    save()

    class Saver(Evaluator):
        def _on_step(self) -> bool:
            before = len(curve)
            super()._on_step()
            if len(curve) > before:
                save()  # the curve so far, after every evaluation
            return True

    model.learn(total_timesteps=args.steps, callback=Saver())
    if curve[-1]["steps"] < model.num_timesteps:
        log_eval(model.num_timesteps)
    vec.close()
    save()
    print(f"curve: {args.out} (data {args.out.with_suffix('.json')})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
