"""Study designs: the list of trials of each experiment, all drawn from one root seed.

Three experiments, each a frozen config and a function that turns it into a :class:`Design`
(the trials, in the order the participants would run them, and a fingerprint of the whole):

* **ratio** (paper section 5.1, Table 2, Figs. 7-9): ``N`` simulated participants x
  {semi, teleop} x team sizes. Counterbalanced as in the paper: half of the participants run
  their semi-autonomous block first, the other half their teleoperation block first (with an
  odd ``N`` the semi-first group has one more; who is in which group is drawn). Within
  each mode block the order of the team sizes is a fresh random permutation per participant
  and per mode (e.g. 5-20-15-10, then 15-20-5-10). ``order`` is the trial's position in the
  participant's whole sequence (0..7 for four sizes), and the operator's parameters in that
  trial are ``profile.at_trial(order)`` (the population model decides what practice does).
* **baseline** (section 5.3, Table 3): the 96 m2 highly cluttered scene with 1 and 4 robots.
  The autonomous modes (``direction``, ``frontier``, ``coordinated``) run once per scene seed;
  the modes with a person (``semi``: MAXQ with its participant serving help requests, and
  ``teleop``) run once per participant (13 by default) and team size, participant ``p`` on
  scene seed ``p mod n_scene_seeds``, mode and size order counterbalanced as in the ratio
  study.
* **scale** (beyond the paper): 5 to 100 robots per operator, semi vs teleop vs auto, in
  scenes grown with the team so that the area per robot stays near the study's.

**Layouts.** In the paper every participant saw the same scene for a given team size. By
default the designs do the same (``layouts="shared"``): one layout per scene, its seed drawn
from the root seed (so never the built-ins' default layouts the controller was developed on,
and a new ``--seed`` gives new layouts). ``layouts="per-participant"`` draws a fresh layout
for every participant and team size instead (the same one in both of the participant's
modes, so the mode comparison stays paired).

**Seeds.** ``numpy.random.SeedSequence(seed)`` is spawned into independent streams for the
population, the layouts, the orders and the trials; a trial's mission seed is the
``SeedSequence`` child at (participant, mode, size) and does not depend on the order it runs
in, the worker count or the backend. Same seed, same study.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal

import numpy as np

from usarteam.scene import BUILTIN_SCENES, builtin_scene, generate_scene
from usarteam.scene.types import Scene

__all__ = [
    "EXPERIMENTS",
    "STUDY_AREA_PER_ROBOT_M2",
    "BaselineConfig",
    "Design",
    "RatioConfig",
    "ScaleConfig",
    "TrialSpec",
    "baseline_design",
    "design_for",
    "experiment_scene",
    "ratio_design",
    "scale_design",
    "scene_name_for_size",
]

EXPERIMENTS = ("ratio", "baseline", "scale")
"""Experiments ``usarteam experiment`` runs."""

STUDY_SCENES_M2 = {5: 288.0, 10: 544.0, 15: 944.0, 20: 1184.0}
"""The paper's study scene areas per team size (section 5.1)."""

STUDY_AREA_PER_ROBOT_M2 = float(np.mean([a / n for n, a in STUDY_SCENES_M2.items()]))
"""Mean scene area per robot of the paper's four study scenes (about 58.5 m2): the scenes of
team sizes without a study scene are grown to keep it."""

STUDY_CLUTTER = (0.60, 0.75)
"""Rubble fraction of each sub-scene in the study scenes (section 5.1)."""

STUDY_VICTIMS = (1, 4)
"""Victims per sub-scene in the study scenes (section 5.1)."""

PERSON_MODES = frozenset({"semi", "teleop"})
"""Modes with a (simulated) person at the console: they run once per participant."""

Layouts = Literal["shared", "per-participant"]


def scene_name_for_size(robots: int) -> str:
    """The scene a team of ``robots`` explores: the paper's ``study-N`` built-in where there
    is one (5, 10, 15, 20), else ``grown-N``: ``N`` sub-scenes in ``N x 58.5 m2`` (the study
    scenes' area per robot, :data:`STUDY_AREA_PER_ROBOT_M2`) with the study's clutter and
    victims."""
    name = f"study-{robots}"
    return name if name in BUILTIN_SCENES else f"grown-{robots}"


@lru_cache(maxsize=8)
def experiment_scene(name: str, seed: int | None) -> Scene:
    """The scene of a trial (cached per process: scenes are frozen and trials reuse them).

    Args:
        name: A built-in scene name or ``grown-N`` (see :func:`scene_name_for_size`).
        seed: Layout seed (``None``: the built-in's default layout).

    Raises:
        ValueError: Unknown name.
    """
    if name in BUILTIN_SCENES:
        return builtin_scene(name, seed)
    if name.startswith("grown-") and name[6:].isdigit() and int(name[6:]) >= 1:
        n = int(name[6:])
        scene = generate_scene(
            STUDY_AREA_PER_ROBOT_M2 * n,
            n,
            STUDY_CLUTTER,
            STUDY_VICTIMS,
            0 if seed is None else int(seed),
            name=name,
        )
        return scene
    raise ValueError(
        f"unknown experiment scene {name!r}; expected a built-in ({', '.join(BUILTIN_SCENES)}) "
        "or grown-N"
    )


@dataclass(frozen=True)
class TrialSpec:
    """One trial to run: everything a worker needs, nothing it has to look up."""

    experiment: str
    """``"ratio"``, ``"baseline"`` or ``"scale"``."""
    key: str
    """Unique within the experiment, e.g. ``"P07/teleop/10"`` or ``"direction/4/s2"``."""
    mode: str
    """A mode of :data:`usarteam.experiments.trial.MODES`."""
    robots: int
    """Team size."""
    scene: str
    """Scene name (see :func:`experiment_scene`)."""
    scene_seed: int | None
    """Layout seed."""
    seed: int
    """The mission's one seed."""
    order: int = -1
    """Position in the participant's sequence (0-based); -1 for modes with nobody at the
    console."""
    participant: str | None = None
    """Participant id (``"P01"``...), ``None`` for autonomous modes."""
    profile: Any = None
    """The participant's drawn profile (``ParticipantProfile``; the trial uses
    ``profile.at_trial(order)``), ``None`` for autonomous modes."""
    max_time_s: float = 7200.0
    """Simulated time after which the mission is cut off."""

    def cost(self) -> float:
        """A rough relative cost, to start the longest trials first (load balance only: it
        never changes a result)."""
        return self.robots * (4.0 if self.mode == "teleop" else 1.0)


@dataclass(frozen=True)
class Design:
    """The trials of one experiment and the fingerprint of its configuration."""

    experiment: str
    """Experiment name."""
    config: dict[str, Any]
    """The experiment's configuration (``asdict`` of its config)."""
    trials: tuple[TrialSpec, ...]
    """Every trial, participants' trials in their running order."""
    fingerprint: str = field(default="")
    """Digest of the configuration, the trial list (keys, seeds, scenes, profiles), the
    package version and the mission code and model (:func:`code_digest`): records with
    another fingerprint are never mixed with these."""

    def __post_init__(self) -> None:
        keys = [t.key for t in self.trials]
        if len(set(keys)) != len(keys):
            dup = next(k for k in keys if keys.count(k) > 1)
            raise ValueError(f"{self.experiment}: duplicate trial key {dup!r}")
        if not self.fingerprint:
            object.__setattr__(self, "fingerprint", _fingerprint(self))


# ---------------------------------------------------------------------------- configs


def _check_sizes(sizes: Sequence[int], what: str) -> None:
    if not sizes:
        raise ValueError(f"{what}: at least one team size is needed")
    bad = [s for s in sizes if isinstance(s, bool) or not isinstance(s, int) or s < 1]
    if bad:
        raise ValueError(f"{what}: team sizes must be positive integers, got {bad[0]!r}")
    if len(set(sizes)) != len(sizes):
        raise ValueError(f"{what}: team sizes must be distinct, got {list(sizes)}")


def _check_common(participants: int, seed: int, what: str) -> None:
    if isinstance(participants, bool) or not isinstance(participants, int) or participants < 1:
        raise ValueError(f"{what}: participants must be a positive integer, got {participants!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"{what}: seed must be a non-negative integer, got {seed!r}")


def _check_layouts(layouts: str, what: str) -> None:
    if layouts not in ("shared", "per-participant"):
        raise ValueError(f"{what}: layouts must be 'shared' or 'per-participant', got {layouts!r}")


@dataclass(frozen=True)
class RatioConfig:
    """The operator-to-robot-ratio study (paper section 5.1)."""

    participants: int = 21
    """Simulated participants (the paper: 21)."""
    sizes: tuple[int, ...] = (5, 10, 15, 20)
    """Team sizes (the paper: 5, 10, 15, 20 in 288 / 544 / 944 / 1184 m2)."""
    modes: tuple[str, ...] = ("semi", "teleop")
    """The two modes every participant runs, one block each."""
    seed: int = 0
    """Root seed of the whole study."""
    layouts: Layouts = "shared"
    """``"shared"``: one layout per team size for everybody (as in the paper);
    ``"per-participant"``: a fresh layout per participant and size."""
    max_time_s: float = 7200.0
    """Simulated-time limit of each mission."""

    def __post_init__(self) -> None:
        _check_common(self.participants, self.seed, "ratio")
        _check_sizes(self.sizes, "ratio")
        _check_layouts(self.layouts, "ratio")
        if len(self.modes) != 2 or len(set(self.modes)) != 2:
            raise ValueError(f"ratio: exactly two distinct modes are needed, got {self.modes}")


@dataclass(frozen=True)
class BaselineConfig:
    """Learning vs non-learning vs teleoperation in a highly cluttered scene (Table 3)."""

    participants: int = 13
    """Simulated participants for the modes with a person (the paper: 13)."""
    sizes: tuple[int, ...] = (1, 4)
    """Team sizes (the paper: 1 and 4)."""
    autonomous_modes: tuple[str, ...] = ("direction", "frontier", "coordinated")
    """Modes with nobody at the console: one trial per scene seed and size."""
    person_modes: tuple[str, ...] = ("semi", "teleop")
    """Modes with a participant at the console: one trial per participant and size."""
    scene: str = "cluttered-96"
    """The scene (the paper: a 96 m2 highly cluttered scene)."""
    scene_seeds: int = 5
    """Layouts of the scene, drawn from the root seed."""
    seed: int = 0
    """Root seed."""
    max_time_s: float = 7200.0
    """Simulated-time limit of each mission."""

    def __post_init__(self) -> None:
        _check_common(self.participants, self.seed, "baseline")
        _check_sizes(self.sizes, "baseline")
        if self.scene_seeds < 1:
            raise ValueError(f"baseline: scene_seeds must be >= 1, got {self.scene_seeds!r}")
        if not self.autonomous_modes and not self.person_modes:
            raise ValueError("baseline: no modes to run")
        wrong = [m for m in self.person_modes if m not in PERSON_MODES]
        if wrong:
            raise ValueError(
                f"baseline: {wrong[0]!r} is not a mode with a person "
                f"({', '.join(sorted(PERSON_MODES))})"
            )


@dataclass(frozen=True)
class ScaleConfig:
    """One operator and 5 to 100 robots: where the operator saturates (fan-out)."""

    participants: int = 1
    """Simulated participants for the modes with a person (each runs every size). One by
    default: the run is bounded by its semi-autonomous 100-robot trial (docs/experiments.md,
    "Cost")."""
    sizes: tuple[int, ...] = (5, 10, 20, 50, 100)
    """Team sizes; scenes are the study's for 5-20 and grown (58.5 m2 per robot) beyond."""
    modes: tuple[str, ...] = ("semi", "teleop", "auto")
    """Modes; ``auto`` (nobody at the console) runs once per size."""
    seed: int = 0
    """Root seed."""
    max_time_s: float = 3600.0
    """Simulated-time limit of each mission: a saturated operator is cut off here (the
    record says ``ended_by: time_limit``), which bounds the run."""

    def __post_init__(self) -> None:
        _check_common(self.participants, self.seed, "scale")
        _check_sizes(self.sizes, "scale")
        if not self.modes or len(set(self.modes)) != len(self.modes):
            raise ValueError(f"scale: distinct modes are needed, got {self.modes}")


# ---------------------------------------------------------------------------- building


def _seed_int(ss: np.random.SeedSequence) -> int:
    return int(ss.generate_state(1, dtype=np.uint32)[0])


def _child(root: np.random.SeedSequence, *path: int) -> np.random.SeedSequence:
    """The ``SeedSequence`` at ``path`` below ``root`` (stable, whatever else is drawn)."""
    return np.random.SeedSequence(root.entropy, spawn_key=(*root.spawn_key, *path))


def _default_sampler() -> Callable[[int, np.random.Generator], list]:
    from usarteam.operators.population import sample_participants

    return sample_participants


def _check_modes(modes: Sequence[str], what: str) -> None:
    from usarteam.experiments.trial import MODES

    missing = [m for m in modes if m not in MODES]
    if missing:
        raise ValueError(
            f"{what}: mode {missing[0]!r} is not available; known modes: {', '.join(MODES)}"
        )


def _participant_blocks(
    n: int, modes: Sequence[str], sizes: Sequence[int], rng: np.random.Generator
) -> list[list[tuple[str, int]]]:
    """Per participant, the ``(mode, size)`` sequence: one block per mode, the block order
    counterbalanced (participants split as evenly as possible into ``len(modes)`` groups, the
    group drawn, group ``g`` running the modes rotated by ``g``: with two modes half start
    with each) and a fresh random size order in every block."""
    k = len(modes)
    groups = rng.permutation(n) % k
    seqs = []
    for p in range(n):
        g = int(groups[p])
        seq: list[tuple[str, int]] = []
        for mode in [*modes[g:], *modes[:g]]:
            for i in rng.permutation(len(sizes)):
                seq.append((mode, int(sizes[i])))
        seqs.append(seq)
    return seqs


def _person_trials(
    experiment: str,
    seqs: list[list[tuple[str, int]]],
    profiles: Sequence[Any],
    sizes: Sequence[int],
    max_time_s: float,
    layout_of: Callable[[int, int, int], tuple[str, int]],
    seed_of: Callable[[int, str, int], int],
) -> list[TrialSpec]:
    """The trials of simulated participants: participant ``p`` runs ``seqs[p]`` in order.

    Args:
        experiment: The experiment's name (part of every trial).
        seqs: Per participant, the ``(mode, robots)`` trials in the order they are run.
        profiles: Per participant, the operator profile.
        sizes: The experiment's team sizes (``s`` below is the index of a size).
        max_time_s: Mission cut-off.
        layout_of: ``(p, s, robots) -> (scene, scene_seed)``.
        seed_of: ``(p, mode, s) -> trial seed``.
    """
    trials = []
    for p, seq in enumerate(seqs):
        pid = f"P{p + 1:02d}"
        for order, (mode, size) in enumerate(seq):
            s = list(sizes).index(size)
            scene, scene_seed = layout_of(p, s, size)
            trials.append(
                TrialSpec(
                    experiment=experiment,
                    key=f"{pid}/{mode}/{size}",
                    mode=mode,
                    robots=size,
                    scene=scene,
                    scene_seed=scene_seed,
                    seed=seed_of(p, mode, s),
                    order=order,
                    participant=pid,
                    profile=profiles[p],
                    max_time_s=max_time_s,
                )
            )
    return trials


def ratio_design(
    config: RatioConfig = RatioConfig(),
    *,
    sampler: Callable[[int, np.random.Generator], list] | None = None,
) -> Design:
    """The ratio study's trials (see the module docstring).

    Args:
        config: The study.
        sampler: ``sample_participants(n, rng)`` (default: the operators' population).

    Raises:
        ValueError: A mode that is not available.
    """
    _check_modes(config.modes, "ratio")
    sampler = sampler or _default_sampler()
    root = np.random.SeedSequence(config.seed)
    pop_ss, layout_ss, order_ss, trial_ss = (_child(root, 0, i) for i in range(4))
    profiles = sampler(config.participants, np.random.default_rng(pop_ss))
    seqs = _participant_blocks(
        config.participants, config.modes, config.sizes, np.random.default_rng(order_ss)
    )
    mode_index = {m: i for i, m in enumerate(config.modes)}

    def layout_of(p: int, s: int, size: int) -> tuple[str, int]:
        layout = _child(layout_ss, s) if config.layouts == "shared" else _child(layout_ss, s, p)
        return scene_name_for_size(size), _seed_int(layout)

    trials = _person_trials(
        "ratio",
        seqs,
        profiles,
        config.sizes,
        config.max_time_s,
        layout_of,
        lambda p, mode, s: _seed_int(_child(trial_ss, p, mode_index[mode], s)),
    )
    return Design("ratio", _config_dict(config), tuple(trials))


def baseline_design(
    config: BaselineConfig = BaselineConfig(),
    *,
    sampler: Callable[[int, np.random.Generator], list] | None = None,
) -> Design:
    """The Table 3 comparison's trials (see the module docstring).

    Raises:
        ValueError: A mode that is not available.
    """
    _check_modes([*config.autonomous_modes, *config.person_modes], "baseline")
    root = np.random.SeedSequence(config.seed)
    pop_ss, layout_ss, order_ss, trial_ss = (_child(root, 1, i) for i in range(4))
    layouts = [_seed_int(_child(layout_ss, k)) for k in range(config.scene_seeds)]
    trials: list[TrialSpec] = []
    for a, mode in enumerate(config.autonomous_modes):
        for s, size in enumerate(config.sizes):
            for k, layout in enumerate(layouts):
                trials.append(
                    TrialSpec(
                        experiment="baseline",
                        key=f"{mode}/{size}/s{k}",
                        mode=mode,
                        robots=size,
                        scene=config.scene,
                        scene_seed=layout,
                        seed=_seed_int(_child(trial_ss, 0, a, s, k)),
                        max_time_s=config.max_time_s,
                    )
                )
    if config.person_modes:
        sampler = sampler or _default_sampler()
        profiles = sampler(config.participants, np.random.default_rng(pop_ss))
        seqs = _participant_blocks(
            config.participants,
            config.person_modes,
            config.sizes,
            np.random.default_rng(order_ss),
        )
        mode_index = {m: i for i, m in enumerate(config.person_modes)}
        trials += _person_trials(
            "baseline",
            seqs,
            profiles,
            config.sizes,
            config.max_time_s,
            lambda p, s, size: (config.scene, layouts[p % config.scene_seeds]),
            lambda p, mode, s: _seed_int(_child(trial_ss, 1, p, mode_index[mode], s)),
        )
    return Design("baseline", _config_dict(config), tuple(trials))


def scale_design(
    config: ScaleConfig = ScaleConfig(),
    *,
    sampler: Callable[[int, np.random.Generator], list] | None = None,
) -> Design:
    """The fan-out experiment's trials: every person mode once per participant and size
    (size order random per participant and mode, mode blocks counterbalanced), ``auto`` and
    other autonomous modes once per size; one layout per size.

    Raises:
        ValueError: A mode that is not available.
    """
    _check_modes(config.modes, "scale")
    root = np.random.SeedSequence(config.seed)
    pop_ss, layout_ss, order_ss, trial_ss = (_child(root, 2, i) for i in range(4))
    layout = {n: _seed_int(_child(layout_ss, s)) for s, n in enumerate(config.sizes)}
    person = [m for m in config.modes if m in PERSON_MODES]
    trials: list[TrialSpec] = []
    for a, mode in enumerate(config.modes):
        if mode in PERSON_MODES:
            continue
        for s, n in enumerate(config.sizes):
            trials.append(
                TrialSpec(
                    experiment="scale",
                    key=f"{mode}/{n}",
                    mode=mode,
                    robots=n,
                    scene=scene_name_for_size(n),
                    scene_seed=layout[n],
                    seed=_seed_int(_child(trial_ss, 0, a, s)),
                    max_time_s=config.max_time_s,
                )
            )
    if person:
        sampler = sampler or _default_sampler()
        profiles = sampler(config.participants, np.random.default_rng(pop_ss))
        seqs = _participant_blocks(
            config.participants, person, config.sizes, np.random.default_rng(order_ss)
        )
        trials += _person_trials(
            "scale",
            seqs,
            profiles,
            config.sizes,
            config.max_time_s,
            lambda p, s, size: (scene_name_for_size(size), layout[size]),
            lambda p, mode, s: _seed_int(_child(trial_ss, 1, p, config.modes.index(mode), s)),
        )
    return Design("scale", _config_dict(config), tuple(trials))


def design_for(
    experiment: str,
    config: RatioConfig | BaselineConfig | ScaleConfig | None = None,
    **kwargs: Any,
) -> Design:
    """The design of ``experiment`` (``"ratio"``, ``"baseline"``, ``"scale"``).

    Raises:
        ValueError: Unknown experiment, or a bad config.
    """
    builders = {
        "ratio": (ratio_design, RatioConfig),
        "baseline": (baseline_design, BaselineConfig),
        "scale": (scale_design, ScaleConfig),
    }
    if experiment not in builders:
        raise ValueError(f"unknown experiment {experiment!r}; expected one of {EXPERIMENTS}")
    build, cls = builders[experiment]
    return build(config if config is not None else cls(), **kwargs)


# ---------------------------------------------------------------------------- fingerprint


def _config_dict(config: Any) -> dict[str, Any]:
    return json.loads(json.dumps(asdict(config)))


def _profile_dict(profile: Any) -> dict[str, Any]:
    if profile is None:
        return {}
    return dict(profile.to_dict())


MISSION_CODE = (
    "scene",
    "world",
    "perception",
    "mapping",
    "maxq",
    "control",
    "operators",
    "data",
    "experiments/trial.py",
    "experiments/metrics.py",
    "experiments/design.py",
    "experiments/records.py",
)
"""Parts of the package whose code or data decide a trial's result: their digest is in the
fingerprint, so results of changed code are never mixed with older ones (the analysis side,
the CLI and the UI are not in it)."""


@lru_cache(maxsize=1)
def code_digest() -> str:
    """Digest of :data:`MISSION_CODE` (source files and the shipped model), 16 hex digits."""
    from importlib import resources

    root = Path(str(resources.files("usarteam")))
    h = hashlib.sha256()
    for part in MISSION_CODE:
        path = root / part
        files = sorted(path.rglob("*")) if path.is_dir() else [path]
        for f in files:
            if (
                f.is_file()
                and f.suffix in (".py", ".json", ".yaml")
                and "__pycache__" not in f.parts
            ):
                h.update(f.relative_to(root).as_posix().encode())
                h.update(b"\0")
                h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _fingerprint(design: Design) -> str:
    from usarteam import __version__

    payload = {
        "experiment": design.experiment,
        "config": design.config,
        "usarteam": __version__,
        "code": code_digest(),
        "trials": [
            [
                t.key,
                t.mode,
                t.robots,
                t.scene,
                t.scene_seed,
                t.seed,
                t.order,
                t.participant,
                t.max_time_s,
                _profile_dict(t.profile),
            ]
            for t in design.trials
        ],
    }
    text = json.dumps(payload, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:24]
