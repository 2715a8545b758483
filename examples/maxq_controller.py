"""The shipped MAXQ controller driving the rescue team through the PettingZoo API.

Any ``usarteam.control.base.TeamController`` can act in the team env: the env's ``sim.view``
is the live ``TeamView`` a controller reads, and ``sim.last_result`` / ``sim.last_terrain`` are
what it observes after each clock advance. Each ``step`` asks the controller for the primitive
of every idle agent (``info["busy"]`` is False) and passes it as the agent's action; busy
agents' actions would be ignored, so none are sent. The MAXQ semi-autonomous controller
(``SemiAutonomousController``, shipped model, no operator: help requests time out) runs next to
the nearest-frontier explorer on the same scene and seed.

    python examples/maxq_controller.py --scenario default --robots 5 --seed 0
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from usarteam.control.base import TeamController
from usarteam.control.frontier import NearestFrontierExplorer
from usarteam.control.semi import SemiAutonomousController
from usarteam.envs import parallel_env, table_reward
from usarteam.maxq.errors import CheckpointError


def drive(controller: TeamController, args: argparse.Namespace) -> dict:
    """One episode of ``controller`` through the PettingZoo API; returns its figures."""
    # The built-in's fixed layout (the experiments'), scored with the paper's reward table.
    env = parallel_env(
        scenario=args.scenario,
        n_robots=args.robots,
        max_cycles=args.steps,
        scene_seed="builtin",
        reward_fn=table_reward,
    )
    _, infos = env.reset(seed=args.seed)
    sim = env.sim
    controller.reset(sim.view, np.random.default_rng(args.seed))
    returns = dict.fromkeys(env.possible_agents, 0.0)
    term: dict = {}
    start = time.process_time()
    while env.agents:
        actions = {}
        for i, agent in enumerate(env.agents):
            if not infos[agent]["busy"]:
                actions[agent] = int(controller.act(i, sim.view).primitive)
        _, rewards, term, _, infos = env.step(actions)
        controller.observe(sim.last_result, sim.last_terrain, sim.view)
        for agent, r in rewards.items():
            returns[agent] += r
    info = infos[env.possible_agents[0]]
    return {
        "ended": "mission over" if any(term.values()) else "step limit",
        "time_s": info["time_s"],
        "coverage": info["coverage"],
        "victims": f"{info['victims_found']}/{len(sim.scene.victims)}",
        "collisions": int(sim.world.collisions.sum()),
        "primitives": int(sim.world.n_steps),
        "return": float(np.mean(list(returns.values()))),
        "cpu_s": time.process_time() - start,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="default", help="built-in name or YAML path")
    parser.add_argument("--robots", type=int, default=5, help="team size")
    parser.add_argument("--steps", type=int, default=4000, help="env steps (max_cycles)")
    parser.add_argument("--seed", type=int, default=0, help="reset seed")
    parser.add_argument(
        "--model", default="shipped", help="'shipped', a model file, or 'none' (zero tables)"
    )
    args = parser.parse_args(argv)
    tables = None if args.model == "none" else args.model
    try:
        maxq = SemiAutonomousController(tables=tables)
    except CheckpointError as exc:
        # A missing or bad model file is one line, not a traceback.
        raise SystemExit(f"error: {exc}; or run with --model none (untrained tables)") from None
    print(f"{args.robots} robots on {args.scenario!r}, seed {args.seed}, through rescue_team_v0")
    print(
        f"  {'controller':18s} {'end':12s} {'time_s':>7s} {'coverage':>9s} {'victims':>8s} "
        f"{'collisions':>10s} {'primitives':>10s} {'return':>8s} {'cpu_s':>6s}"
    )
    for name, ctrl in (
        (f"MAXQ ({args.model})", maxq),
        ("nearest frontier", NearestFrontierExplorer()),
    ):
        r = drive(ctrl, args)
        print(
            f"  {name:18s} {r['ended']:12s} {r['time_s']:7.1f} {100 * r['coverage']:8.1f}% "
            f"{r['victims']:>8s} {r['collisions']:10d} {r['primitives']:10d} "
            f"{r['return']:8.1f} {r['cpu_s']:6.1f}"
        )


if __name__ == "__main__":
    main()
