"""Benchmark of the MAXQ semi-autonomous controller against its peers, on unseen scenes.

For each team size (5, 10, 15, 20 by default) and several seeds, a fresh layout of the paper's
study scene (``study-N`` with a seed the shipped model never trained on: training draws its
layouts from ``generate_scene(544, 10, seed=...)`` of the training seed) is explored by

- ``maxq-semi``: the shipped model, learning online, with the scripted operator serving help
  requests (``usarteam.operators.scripted``);
- ``maxq-auto``: the same with nobody at the console (requests time out);
- ``untrained``: the same hierarchy with zero tables, no learning (the ablation);
- ``frontier``: nearest-frontier exploration (Yamauchi 1997).

It prints one row per (size, controller): coverage, victims found, false tags, collisions,
exploration time, help requests, operator control time, primitives, and the controller's own
cost per decision (wall time inside ``act`` / ``observe`` divided by decisions; ``no-cam``
without the camera frames it renders and the victim detection it runs on them). Finally MAXQ
versus a flat Q-learner on the NG level: primitive steps until the navigation reward converges.

Run: ``.venv/bin/python benchmarks/controller.py`` (``--quick`` for 1 seed, sizes 5 and 10).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from usarteam.control.frontier import NearestFrontierExplorer
from usarteam.control.mission import MissionConfig, run_mission
from usarteam.control.semi import SemiAutonomousController, SemiConfig
from usarteam.experiments.metrics import coverage_pct, match_tags, victims_found_pct
from usarteam.scene import builtin_scene


@dataclass
class Row:
    controller: str
    robots: int
    coverage: list[float]
    victims: list[float]
    false_tags: list[int]
    collisions: list[int]
    time_s: list[float]
    help: list[int]
    op_time_s: list[float]
    primitives: list[int]
    us_per_decision: list[float]


class _Timed:
    """Wraps a controller to time its act / observe calls."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.seconds = 0.0
        self.decisions = 0

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def _timed(ctrl: Any) -> tuple[Any, dict[str, float]]:
    stats = {"s": 0.0, "n": 0}
    act, observe = ctrl.act, ctrl.observe

    def timed_act(robot: int, view: Any) -> Any:
        t = time.perf_counter()
        out = act(robot, view)
        stats["s"] += time.perf_counter() - t
        stats["n"] += 1
        return out

    def timed_observe(*a: Any) -> Any:
        t = time.perf_counter()
        out = observe(*a)
        stats["s"] += time.perf_counter() - t
        return out

    ctrl.act = timed_act
    ctrl.observe = timed_observe
    return ctrl, stats


def _operator() -> Any:
    try:
        from usarteam.operators.scripted import ScriptedOperator
    except ImportError:
        return None
    return ScriptedOperator()


def run_one(name: str, scene: Any, n: int, seed: int, max_time_s: float) -> dict[str, Any]:
    operator = None
    if name == "frontier":
        ctrl: Any = NearestFrontierExplorer()
    elif name == "untrained":
        ctrl = SemiAutonomousController(SemiConfig(learn_online=False), tables=None)
    else:
        ctrl = SemiAutonomousController(SemiConfig())
        if name == "maxq-semi":
            operator = _operator()
    ctrl, stats = _timed(ctrl)
    out = run_mission(
        scene,
        n,
        ctrl,
        seed=seed,
        operator=operator,
        config=MissionConfig(max_time_s=max_time_s, record_trails=False),
    )
    tags = out.world.tags
    found, false_tags = match_tags(scene, tags)
    help_n = sum(getattr(ctrl, "help_counts", {}).values())
    return {
        "coverage": coverage_pct(scene, out.team_map.merged),
        "victims": victims_found_pct(scene, found),
        "false_tags": false_tags,
        "collisions": int(out.world.collisions.sum()),
        "time_s": float(out.time_s),
        "help": int(help_n),
        "op_time_s": float(out.console.log.control_time_s(out.time_s)),
        "primitives": int(out.primitives),
        "us_per_decision": 1e6 * stats["s"] / max(1, stats["n"]),
        "us_no_camera": 1e6
        * (stats["s"] - float(getattr(ctrl, "camera_s", 0.0)))
        / max(1, stats["n"]),
        "ended_by": out.ended_by,
    }


class _NavTask:
    """NG's problem on its own: drive one robot to a target cell along D_E on a known map.

    The map is a generated scene's ground truth; each episode starts at a random free cell,
    the target is a random free cell 8-20 cells of path away, D_E is the first step of the
    shortest path (recomputed every step), the reward is :func:`ng_reward` (with the progress
    shaping) and an episode ends at the target or after 80 primitives.
    """

    def __init__(self, seed: int) -> None:
        from usarteam.control.features import _Graph
        from usarteam.scene import generate_scene
        from usarteam.scene.cells import CellClass

        scene = generate_scene(288.0, 5, seed=seed)
        self.terrain = np.asarray(scene.terrain)
        self.free = (self.terrain == CellClass.OPEN) | (self.terrain == CellClass.CLIMBABLE)
        self.free &= np.asarray(scene.accessible)
        cost = np.where(self.terrain == CellClass.CLIMBABLE, 2.0, 1.0)
        self.cost = cost
        self.graph = _Graph(*self.terrain.shape).build(self.free, cost)
        self.cells = np.flatnonzero(self.free)
        self.rng = np.random.default_rng(seed)
        self.w = self.terrain.shape[1]
        self.visited = np.zeros_like(self.free)

    def new_episode(self) -> None:
        from scipy.sparse.csgraph import dijkstra

        while True:
            start = int(self.rng.choice(self.cells))
            d = dijkstra(self.graph, indices=int(start))
            ok = self.cells[(d[self.cells] >= 8) & (d[self.cells] <= 20)]
            if ok.size:
                break
        self.target = int(self.rng.choice(ok))
        self.to_target = dijkstra(self.graph, indices=self.target)
        self.r, self.c = divmod(start, self.w)
        self.h = int(self.rng.integers(8))
        self.steps = 0
        self.visited[:] = False
        self.visited[self.r, self.c] = True
        self.bonus = np.zeros_like(self.free)

    def desired(self) -> int:
        from usarteam.scene.cells import HEADING_DELTAS

        best, best_h = self.to_target[self.r * self.w + self.c], -1
        for h, (dr, dc) in enumerate(HEADING_DELTAS):
            r, c = self.r + int(dr), self.c + int(dc)
            if not (0 <= r < self.free.shape[0] and 0 <= c < self.w) or not self.free[r, c]:
                continue
            if dr and dc and not (self.free[self.r, c] and self.free[r, self.c]):
                continue
            v = self.to_target[r * self.w + c]
            if v < best - 1e-9:
                best, best_h = v, h
        return best_h

    def key(self) -> tuple[int, ...]:
        from usarteam.control.features import local_cells

        loc = local_cells(self.terrain, np.zeros_like(self.free), self.r, self.c, self.h)
        d = self.desired()
        rel = (d - self.h) % 8 if d >= 0 else 0
        fr, fc = self._ahead(1)
        fvis = int(self._inside(fr, fc) and not self.visited[fr, fc])
        return (rel, loc[0], int(loc[4] == 2), fvis, int(not self.bonus[self.r, self.c]))

    def _inside(self, r: int, c: int) -> bool:
        return 0 <= r < self.free.shape[0] and 0 <= c < self.w

    def _ahead(self, sign: int) -> tuple[int, int]:
        from usarteam.scene.cells import HEADING_DELTAS

        dr, dc = HEADING_DELTAS[self.h if sign > 0 else (self.h + 4) % 8]
        return self.r + int(dr), self.c + int(dc)

    def step(self, action: int) -> tuple[float, bool]:
        from usarteam.control.rewards import heading_error, ng_reward
        from usarteam.world.types import Primitive

        prims = [
            Primitive.ROTATE_LEFT,
            Primitive.ROTATE_RIGHT,
            Primitive.FORWARD,
            Primitive.BACKWARD,
            Primitive.STANDBY,
        ]
        p = prims[action]
        d = self.desired()
        h0 = self.h
        fr, fc = self._ahead(1)
        blocked = not (self._inside(fr, fc) and self.free[fr, fc])
        bonus_used = bool(self.bonus[self.r, self.c])
        self.steps += 1
        if p == Primitive.STANDBY:
            return -1.0, self.steps >= 80
        if p in (Primitive.ROTATE_LEFT, Primitive.ROTATE_RIGHT):
            self.h = (self.h + (1 if p == Primitive.ROTATE_LEFT else -1)) % 8
            nr, nc = self._ahead(1)
            faced = self._inside(nr, nc) and self.free[nr, nc] and not self.visited[nr, nc]
            turn = heading_error(h0, d) - heading_error(self.h, d) if d >= 0 else 0
            r = ng_reward(
                p,
                heading_after=self.h,
                desired_direction=d if d >= 0 else None,
                collided=False,
                front_blocked_before=blocked,
                entered_unvisited=False,
                moved_in_desired_direction=False,
                faced_unvisited=bool(faced),
                bonus_used=bonus_used,
                turn_progress_steps=turn,
            )
            if r > -1 + turn and not bonus_used:
                self.bonus[self.r, self.c] = True
            return r, self.steps >= 80
        tr, tc = self._ahead(1 if p == Primitive.FORWARD else -1)
        move_dir = h0 if p == Primitive.FORWARD else (h0 + 4) % 8
        ok = self._inside(tr, tc) and self.free[tr, tc]
        if ok and tr != self.r and tc != self.c:
            ok = bool(self.free[self.r, tc] and self.free[tr, self.c])
        if not ok:
            r = ng_reward(
                p,
                heading_after=self.h,
                desired_direction=d if d >= 0 else None,
                collided=True,
                front_blocked_before=blocked,
                entered_unvisited=False,
                moved_in_desired_direction=move_dir == d,
                faced_unvisited=False,
                bonus_used=bonus_used,
            )
            return r, self.steps >= 80
        prog = 0.0
        if move_dir == d:
            length = 1.4142135623730951 if (tr != self.r and tc != self.c) else 1.0
            prog = length * 0.5 * (self.cost[self.r, self.c] + self.cost[tr, tc])
        unvisited = not self.visited[tr, tc]
        r = ng_reward(
            p,
            heading_after=self.h,
            desired_direction=d if d >= 0 else None,
            collided=False,
            front_blocked_before=blocked,
            entered_unvisited=unvisited,
            moved_in_desired_direction=move_dir == d,
            faced_unvisited=False,
            bonus_used=bonus_used,
            path_progress_cells=prog,
        )
        self.r, self.c = tr, tc
        self.visited[tr, tc] = True
        done = self.r * self.w + self.c == self.target or self.steps >= 80
        return r, done


def ng_convergence(seed: int, primitives: int) -> dict[str, Any]:
    """MAXQ (Root -> NG(step) -> primitives, one cell per NG) versus flat Q-learning on the
    same NG state, on :class:`_NavTask`: primitive steps until the reward per primitive
    converges (windows of 500), and the greedy episode length afterwards."""
    from usarteam.control.training import detect_convergence
    from usarteam.maxq import (
        AgentConfig,
        Call,
        Constant,
        EpsilonGreedy,
        FlatQConfig,
        FlatQLearner,
        Hierarchy,
        MaxQAgent,
        Primitive,
        Subtask,
    )

    names = ["RotL", "RotR", "Fwd", "Bwd", "Wait"]
    results: dict[str, Any] = {}
    for kind in ("MAXQ", "flat Q"):
        task = _NavTask(seed)
        rewards: list[float] = []
        lengths: list[int] = []
        if kind == "MAXQ":
            state = {"moves": 0, "done": False}

            def k(s: Any, task: _NavTask = task) -> Any:
                return task.key()

            prims = [Primitive(n, i, abstraction=k) for i, n in enumerate(names)]
            ng = Subtask(
                "NG",
                children=names,
                params=("step",),
                terminal=lambda s, p: s["done"] or s["moves"] % 2 != p["step"],
                abstraction=lambda s, p, task=task: task.key(),
            )
            root = Subtask(
                "Root",
                children=[Call("NG", {"step": 0}), Call("NG", {"step": 1})],
                terminal=lambda s, p: s["done"],
                abstraction=lambda s, p: (),
                available=lambda s, p: [s["moves"] % 2 == 0, s["moves"] % 2 == 1],
            )
            h = Hierarchy("Root", [*prims, ng, root])
            agent = MaxQAgent(
                h,
                AgentConfig(
                    gamma=0.98,
                    learning_rate=Constant(0.2),
                    exploration=EpsilonGreedy(Constant(0.1)),
                ),
                np.random.default_rng(seed),
            )
        else:
            flat = FlatQLearner(
                5,
                FlatQConfig(
                    gamma=0.98,
                    learning_rate=Constant(0.2),
                    exploration=EpsilonGreedy(Constant(0.1)),
                ),
                np.random.default_rng(seed),
            )
        while len(rewards) < primitives:
            task.new_episode()
            steps0 = len(rewards)
            done = False
            if kind == "MAXQ":
                state = {"moves": 0, "done": False}
                agent.reset()
                s = dict(state)
                while not done:
                    a = agent.act(s).action
                    r0, c0 = task.r, task.c
                    rw, done = task.step(int(a))
                    moved = (task.r, task.c) != (r0, c0)
                    s = {"moves": s["moves"] + int(moved), "done": done}
                    agent.observe(rw, s, 1.0, terminated=done)
                    rewards.append(rw)
            else:
                key = task.key()
                while not done:
                    a = flat.act(key)
                    rw, done = task.step(a)
                    nkey = task.key()
                    flat.observe(key, a, rw, nkey, done)
                    key = nkey
                    rewards.append(rw)
            lengths.append(len(rewards) - steps0)
        w = 500
        stream = np.asarray(rewards[:primitives])
        means = np.array([stream[i * w : (i + 1) * w].mean() for i in range(stream.size // w)])
        ends = np.cumsum(lengths)
        roll = np.convolve(np.asarray(lengths, dtype=float), np.ones(50) / 50.0, mode="valid")
        results[kind] = {
            "roll": roll,
            "ends": ends[49:],
            "final_reward_per_primitive": round(float(means[-10:].mean()), 2),
            "final_episode_length": round(float(np.mean(lengths[-100:])), 1),
            "converged_primitives (engine test)": detect_convergence(list(means), w, 0.15),
        }
    # Steps to threshold: primitives until the rolling mean episode length (50 episodes) first
    # falls to 110 % of the better learner's final length (the same bar for both).
    bar = 1.1 * min(r["final_episode_length"] for r in results.values())
    for r in results.values():
        roll, ends = r.pop("roll"), r.pop("ends")
        hit = np.flatnonzero(roll <= bar)
        r["primitives_to_episode_length_bar"] = int(ends[hit[0]]) if hit.size else None
        r["bar_episode_length"] = round(bar, 1)
    return results


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[5, 10, 15, 20])
    ap.add_argument("--seeds", type=int, default=3, help="layouts per size")
    ap.add_argument("--first-seed", type=int, default=9000, help="first layout seed")
    ap.add_argument(
        "--controllers", nargs="+", default=["maxq-semi", "maxq-auto", "untrained", "frontier"]
    )
    ap.add_argument("--max-time", type=float, default=3600.0)
    ap.add_argument("--quick", action="store_true", help="1 seed, sizes 5 and 10")
    ap.add_argument(
        "--ng-primitives", type=int, default=40000, help="NG comparison length (0: skip)"
    )
    args = ap.parse_args()
    if args.quick:
        args.sizes, args.seeds = [5, 10], 1
    rows: list[tuple[str, int, dict[str, float]]] = []
    header = (
        f"{'controller':<11} {'robots':>6} {'cover%':>7} {'victims%':>8} {'false':>5} "
        f"{'coll':>5} {'time_s':>7} {'help':>5} {'op_s':>6} {'prims':>6} {'us/dec':>7} "
        f"{'no-cam':>7}"
    )
    print(header)
    print("-" * len(header))
    for n in args.sizes:
        for name in args.controllers:
            res = [
                run_one(
                    name,
                    builtin_scene(f"study-{n}", seed=args.first_seed + k),
                    n,
                    args.first_seed + k,
                    args.max_time,
                )
                for k in range(args.seeds)
            ]
            mean = {k: float(np.mean([r[k] for r in res])) for k in res[0] if k != "ended_by"}
            low = {k: float(np.min([r[k] for r in res])) for k in ("coverage", "victims")}
            rows.append((name, n, mean))
            print(
                f"{name:<11} {n:>6} {mean['coverage']:>7.1f} {mean['victims']:>8.1f} "
                f"{mean['false_tags']:>5.1f} {mean['collisions']:>5.1f} {mean['time_s']:>7.1f} "
                f"{mean['help']:>5.1f} {mean['op_time_s']:>6.1f} {mean['primitives']:>6.0f} "
                f"{mean['us_per_decision']:>7.0f} {mean['us_no_camera']:>7.0f}   "
                f"(min cover {low['coverage']:.1f}%, "
                f"min victims {low['victims']:.0f}%)",
                flush=True,
            )
    if args.ng_primitives > 0:
        for kind, res in ng_convergence(0, args.ng_primitives).items():
            print(f"NG level, {kind}: {res}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
