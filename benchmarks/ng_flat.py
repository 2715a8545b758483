"""MAXQ versus flat Q-learning on the NG level: primitive steps until the greedy policy converges.

The task, "identify and leave", its rewards, NG's state and the MAXQ hierarchy are
:mod:`usarteam.control.ng_task` (its module docstring says them whole): Dietterich's Taxi built
from the real NG pieces of the controller.

Flat Q (``FlatQLearner``) sees the same information without the decomposition: (tagged, D_E to
V, D_E to E, front class, back blocked, front unvisited, step-along-D_E unvisited towards V and
towards E, bonus available, facing V, at E).

Measurement. Per seed: one scene, one training episode stream (the k-th training episode is
the same for both learners) and a fixed set of held-out evaluation episodes. Every
``eval_every`` primitives the greedy policy (MAXQ: a second agent on the same tables with
``training = False``, running its own stack; flat: argmax of Q) runs every evaluation episode
with no learning. The reference is the mean return of a planner on those episodes: follow D_E
exactly (forward if it is ahead, backward if behind, else rotate the short way towards the
nearer of the two; next to V turn the short way to face it), Tag when facing V, ESS at E.
*Reach*: primitives at the first evaluation whose mean return is within ``tolerance`` x
|reference| of the reference (or above it); *held*: from which evaluation on every later one
is. Both learners: gamma 0.9, alpha 0.5 x 0.99998^t (floor 0.005), epsilon 0.1.

Run: ``.venv/bin/python benchmarks/ng_flat.py`` (5 seeds, 300,000 primitives per learner;
``--quick``: 2 seeds, 60,000).
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from usarteam.control.ng_task import (
    ACTIONS,
    Episode,
    IdentifyAndLeave,
    NGState,
    SceneMap,
    TaskConfig,
    build_maxq,
    episode_stream,
    maxq_tables,
    ng_keys,
    planner_action,
)
from usarteam.maxq import (
    AgentConfig,
    Constant,
    EpsilonGreedy,
    ExponentialDecay,
    FlatQConfig,
    FlatQLearner,
    Hierarchy,
    MaxQAgent,
    MaxQTables,
    Schedule,
)
from usarteam.maxq.schedules import argmax_first


@dataclass(frozen=True)
class LearnConfig:
    """Learning and evaluation protocol, the same for both learners."""

    gamma: float = 0.9
    """Discount per primitive."""
    learning_rate: Schedule = field(default_factory=lambda: ExponentialDecay(0.5, 0.99998, 0.005))
    """alpha at the learner's number of updates so far (= primitives trained)."""
    epsilon: float = 0.1
    """Constant epsilon of epsilon-greedy exploration (MAXQ: in every subtask)."""
    primitives: int = 300_000
    """Training budget in primitives per learner and seed."""
    eval_every: int = 5_000
    """Primitives between greedy evaluations."""
    eval_episodes: int = 20
    """Held-out evaluation episodes."""


class GreedyPolicy:
    """A fixed policy run on evaluation episodes: ``begin`` per episode, then ``act`` and
    ``after`` (the outcome) per primitive. The base class is the planner."""

    def begin(self) -> None:
        """A new episode starts."""

    def act(self, s: NGState) -> int:
        """The action in ``s``."""
        return planner_action(s)

    def after(self, s: NGState, terminated: bool) -> None:
        """The state the last action led to."""


class FlatGreedy(GreedyPolicy):
    """argmax_a Q(s, a) of a :class:`FlatQLearner` (first on ties; unseen states read 0 and
    are not added to the table)."""

    def __init__(self, learner: FlatQLearner) -> None:
        self.learner = learner

    def act(self, s: NGState) -> int:
        row = self.learner.q.get(s.flat_key())
        return argmax_first(row) if row is not None else 0


class MaxQGreedy(GreedyPolicy):
    """The greedy policy as a MAXQ agent executes it: its own stack over the learner's tables,
    ``training = False`` (greedy choices, no table updates)."""

    def __init__(self, hierarchy: Hierarchy, tables: MaxQTables) -> None:
        self.agent = MaxQAgent(hierarchy, AgentConfig(), np.random.default_rng(0), tables=tables)
        self.agent.training = False

    def begin(self) -> None:
        self.agent.reset()

    def act(self, s: NGState) -> int:
        return int(self.agent.act(s).action)

    def after(self, s: NGState, terminated: bool) -> None:
        self.agent.observe(0.0, s, 1.0, terminated=terminated)


def greedy_outcomes(
    env: IdentifyAndLeave, episodes: list[Episode], policy: GreedyPolicy
) -> list[tuple[float, bool]]:
    """Per episode, the undiscounted return of ``policy`` and whether it tagged V and left by
    E (nothing learns)."""
    out = []
    for ep in episodes:
        s = env.reset(ep)
        policy.begin()
        total = 0.0
        while True:
            r, s, term, trunc = env.step(policy.act(s))
            policy.after(s, term)
            total += r
            if term or trunc:
                break
        out.append((total, bool(term and s.tagged)))
    return out


def run_greedy(env: IdentifyAndLeave, episodes: list[Episode], policy: GreedyPolicy) -> list[float]:
    """Undiscounted return of ``policy`` on each episode (nothing learns)."""
    return [r for r, _ in greedy_outcomes(env, episodes, policy)]


# ---------------------------------------------------------------------------- MAXQ


# ---------------------------------------------------------------------------- runs


@dataclass
class Curve:
    """One learner's run on one seed."""

    name: str
    evals: list[tuple[int, float]] = field(default_factory=list)
    """(primitives trained, mean greedy return) per evaluation, from 0."""
    learn_s: float = 0.0
    """Seconds inside the learner's own calls (act, observe, reset at a cut)."""
    updates: int = 0
    """Primitive transitions learned from."""
    keys: int = 0
    """Distinct state keys of the learner's table (MAXQ: NG's shared one; flat: Q's)."""

    def steps_to(self, bar: float) -> int | None:
        """Primitives at the first evaluation at or above ``bar`` (``None``: never)."""
        for n, v in self.evals:
            if v >= bar:
                return n
        return None

    def held_from(self, bar: float) -> int | None:
        """Primitives at the first evaluation from which every later one is at or above
        ``bar`` (``None``: the last one is below)."""
        out = None
        for n, v in reversed(self.evals):
            if v < bar:
                break
            out = n
        return out

    @property
    def final(self) -> float:
        """Mean greedy return at the last evaluation."""
        return self.evals[-1][1]

    @property
    def us_per_update(self) -> float:
        """Microseconds of the learner's own calls per primitive learned from."""
        return 1e6 * self.learn_s / max(1, self.updates)


class Learner:
    """What the training loop drives: exploring choices, updates, a cut, a greedy view."""

    name = ""

    def act(self, s: NGState) -> int:
        raise NotImplementedError

    def observe(self, r: float, s: NGState, terminated: bool) -> None:
        raise NotImplementedError

    def cut(self) -> None:
        """The episode was cut at the cap (not a terminal state)."""

    def greedy(self) -> GreedyPolicy:
        raise NotImplementedError

    def keys(self) -> int:
        raise NotImplementedError


class MaxQLearner(Learner):
    """MAXQ-Q with :func:`build_maxq` and the shared NG tables of :func:`maxq_tables`."""

    name = "MAXQ-Q"

    def __init__(self, learn: LearnConfig, rng: np.random.Generator, one_cell: bool = True) -> None:
        self.hierarchy = build_maxq(one_cell)
        cfg = AgentConfig(
            gamma=learn.gamma,
            learning_rate=learn.learning_rate,
            exploration=EpsilonGreedy(Constant(learn.epsilon)),
        )
        self.agent = MaxQAgent(self.hierarchy, cfg, rng, tables=maxq_tables(self.hierarchy))
        self._greedy = MaxQGreedy(self.hierarchy, self.agent.tables)

    def act(self, s: NGState) -> int:
        return int(self.agent.act(s).action)

    def observe(self, r: float, s: NGState, terminated: bool) -> None:
        self.agent.observe(r, s, 1.0, terminated=terminated)

    def cut(self) -> None:
        self.agent.reset()

    def greedy(self) -> GreedyPolicy:
        return self._greedy

    def keys(self) -> int:
        return ng_keys(self.agent)


class FlatLearner(Learner):
    """Flat Q-learning over the 7 actions on :meth:`NGState.flat_key`."""

    name = "flat Q"

    def __init__(self, learn: LearnConfig, rng: np.random.Generator) -> None:
        cfg = FlatQConfig(
            gamma=learn.gamma,
            learning_rate=learn.learning_rate,
            exploration=EpsilonGreedy(Constant(learn.epsilon)),
        )
        self.q = FlatQLearner(len(ACTIONS), cfg, rng)
        self._key: tuple[int, ...] = ()
        self._a = 0
        self._greedy = FlatGreedy(self.q)

    def act(self, s: NGState) -> int:
        self._key = s.flat_key()
        self._a = self.q.act(self._key)
        return self._a

    def observe(self, r: float, s: NGState, terminated: bool) -> None:
        self.q.observe(self._key, self._a, r, s.flat_key(), terminated)

    def greedy(self) -> GreedyPolicy:
        return self._greedy

    def keys(self) -> int:
        return len(self.q.q)


def train(
    learner: Learner,
    scene: SceneMap,
    learn: LearnConfig,
    train_seed: int,
    eval_eps: list[Episode],
    progress: Callable[[int], None] | None = None,
) -> Curve:
    """Train ``learner`` for ``learn.primitives`` primitives on the episode stream of
    ``train_seed``, evaluating its greedy policy every ``learn.eval_every`` primitives."""
    env = IdentifyAndLeave(scene)
    eval_env = IdentifyAndLeave(scene)
    stream = episode_stream(scene, train_seed)
    curve = Curve(learner.name)
    policy = learner.greedy()
    curve.evals.append((0, float(np.mean(run_greedy(eval_env, eval_eps, policy)))))
    s = env.reset(next(stream))
    clock = time.perf_counter
    act, observe, step = learner.act, learner.observe, env.step
    learn_s = 0.0
    for n in range(1, learn.primitives + 1):
        t0 = clock()
        a = act(s)
        t1 = clock()
        r, s, term, trunc = step(a)
        t2 = clock()
        observe(r, s, term)
        if trunc:
            learner.cut()
        learn_s += (t1 - t0) + (clock() - t2)
        if term or trunc:
            s = env.reset(next(stream))
        if n % learn.eval_every == 0:
            curve.evals.append((n, float(np.mean(run_greedy(eval_env, eval_eps, policy)))))
            if progress is not None:
                progress(learn.eval_every)
    curve.learn_s = learn_s
    curve.updates = learn.primitives
    curve.keys = learner.keys()
    return curve


@dataclass
class SeedResult:
    """Both learners on one seed, against the planner's reference."""

    seed: int
    reference: float
    """Mean planner return on the evaluation episodes."""
    maxq: Curve
    flat: Curve

    def bar(self, tolerance: float) -> float:
        """The return an evaluation must reach: ``tolerance`` x |reference| below it."""
        return self.reference - tolerance * abs(self.reference)


def run_seed(
    seed: int,
    task: TaskConfig,
    learn: LearnConfig,
    progress: Callable[[int], None] | None = None,
    one_cell: bool = True,
) -> SeedResult:
    """One scene, one training stream, one evaluation set, both learners (see module doc).

    ``one_cell``: MAXQ's NG navigates one cell per call (``False``: to the target).
    """
    scene_seed, train_seed, eval_seed, maxq_seed, flat_seed = np.random.SeedSequence(
        seed
    ).generate_state(5)
    scene = SceneMap(int(scene_seed), task)
    eval_rng = np.random.default_rng(int(eval_seed))
    eval_eps = [scene.draw(eval_rng) for _ in range(learn.eval_episodes)]
    reference = float(np.mean(run_greedy(IdentifyAndLeave(scene), eval_eps, GreedyPolicy())))
    maxq = train(
        MaxQLearner(learn, np.random.default_rng(int(maxq_seed)), one_cell),
        scene,
        learn,
        int(train_seed),
        eval_eps,
        progress,
    )
    flat = train(
        FlatLearner(learn, np.random.default_rng(int(flat_seed))),
        scene,
        learn,
        int(train_seed),
        eval_eps,
        progress,
    )
    return SeedResult(seed, reference, maxq, flat)


def _fmt_steps(n: float | None) -> str:
    return "miss" if n is None or n == float("inf") else f"{n:,.0f}"


def _median_steps(values: list[int | None]) -> float | None:
    """Median over seeds, a miss counting as infinitely many steps."""
    inf = float("inf")
    m = float(statistics.median(inf if v is None else v for v in values))
    return None if m == inf else m


def _ratio(m: float | None, f: float | None) -> str:
    if m is None or f is None or f == 0:
        return "n/a"
    return f"{m / f:.2f}"


def report(results: list[SeedResult], tolerance: float) -> str:
    """The table for one tolerance: per seed and the median over seeds."""
    head = (
        f"{'seed':>5} {'reference':>9} {'untrained':>9} {'MAXQ reach':>10} {'flat reach':>10} "
        f"{'ratio':>5} {'MAXQ held':>9} {'flat held':>9} {'MAXQ final':>10} "
        f"{'flat final':>10} {'NG keys':>7} {'flat keys':>9}"
    )
    lines = [head, "-" * len(head)]
    cols: dict[str, list[int | None]] = {"mr": [], "fr": [], "mh": [], "fh": []}
    for res in results:
        bar = res.bar(tolerance)
        mr, fr = res.maxq.steps_to(bar), res.flat.steps_to(bar)
        mh, fh = res.maxq.held_from(bar), res.flat.held_from(bar)
        for k, v in zip(cols, (mr, fr, mh, fh), strict=True):
            cols[k].append(v)
        lines.append(
            f"{res.seed:>5} {res.reference:>9.1f} {res.maxq.evals[0][1]:>9.1f} "
            f"{_fmt_steps(mr):>10} {_fmt_steps(fr):>10} "
            f"{_ratio(mr, fr):>5} {_fmt_steps(mh):>9} {_fmt_steps(fh):>9} "
            f"{res.maxq.final:>10.1f} {res.flat.final:>10.1f} {res.maxq.keys:>7} "
            f"{res.flat.keys:>9}"
        )
    med = {k: _median_steps(v) for k, v in cols.items()}
    lines.append("-" * len(head))
    lines.append(
        f"{'med':>5} {statistics.median(r.reference for r in results):>9.1f} {'':>9} "
        f"{_fmt_steps(med['mr']):>10} {_fmt_steps(med['fr']):>10} "
        f"{_ratio(med['mr'], med['fr']):>5} {_fmt_steps(med['mh']):>9} "
        f"{_fmt_steps(med['fh']):>9} "
        f"{statistics.median(r.maxq.final for r in results):>10.1f} "
        f"{statistics.median(r.flat.final for r in results):>10.1f}"
    )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5, help="number of seeds (scenes)")
    ap.add_argument("--first-seed", type=int, default=0, help="first seed")
    ap.add_argument(
        "--primitives", type=int, default=LearnConfig.primitives, help="budget per learner"
    )
    ap.add_argument("--eval-every", type=int, default=LearnConfig.eval_every)
    ap.add_argument("--eval-episodes", type=int, default=LearnConfig.eval_episodes)
    ap.add_argument(
        "--tolerance",
        type=float,
        nargs="+",
        default=[0.05, 0.10],
        help="fractions of |reference| (one table each)",
    )
    ap.add_argument(
        "--ng-to-target",
        action="store_true",
        help="ablation: MAXQ's NG runs to its target (Taxi's Navigate) instead of one cell",
    )
    ap.add_argument("--quick", action="store_true", help="2 seeds, 60,000 primitives")
    args = ap.parse_args(argv)
    if args.quick:
        args.seeds, args.primitives = 2, 60_000
    learn = replace(
        LearnConfig(),
        primitives=args.primitives,
        eval_every=args.eval_every,
        eval_episodes=args.eval_episodes,
    )
    task = TaskConfig()
    from rich.progress import Progress

    t0 = time.perf_counter()
    results = []
    with Progress(transient=True) as bar:
        job = bar.add_task(
            "training", total=2 * args.seeds * (learn.primitives // learn.eval_every)
        )
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            results.append(
                run_seed(seed, task, learn, lambda n: bar.advance(job, 1), not args.ng_to_target)
            )
    wall = time.perf_counter() - t0
    print(
        f"identify-and-leave: seeds {args.first_seed}..{args.first_seed + args.seeds - 1}, "
        f"{learn.primitives:,} primitives per learner; greedy evaluation every "
        f"{learn.eval_every:,} primitives on {learn.eval_episodes} held-out episodes "
        f"(cap {task.episode_cap}); gamma {learn.gamma}, alpha {learn.learning_rate}, "
        f"epsilon {learn.epsilon} (both learners); MAXQ's NG "
        f"{'runs to its target' if args.ng_to_target else 'navigates one cell per call'}"
    )
    print(
        "reference: mean return of the D_E-following planner; reach: primitives at the first "
        "evaluation within the tolerance of it; held: from which evaluation on every later "
        "one stays within it; final: mean greedy return at the end; untrained: the greedy "
        "return of zero tables (the same for both)"
    )
    for tol in args.tolerance:
        print(f"\ntolerance {tol:g} x |reference|")
        print(report(results, tol))
    us_m = statistics.median(r.maxq.us_per_update for r in results)
    us_f = statistics.median(r.flat.us_per_update for r in results)
    print(
        f"\ntime per update (the learner's own act + observe, median over seeds): "
        f"MAXQ-Q {us_m:.1f} us, flat Q {us_f:.1f} us"
    )
    print(f"wall time {wall:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
