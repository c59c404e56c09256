"""Fault injection: what real sensors do, applied to the readings the simulator returns.

The simulator's truth (positions, true visibility, true distances) is left as it is, for the
metrics; only the readings fed to the estimator are corrupted (docs/faults.md):

- ``flip_rate`` P: each unordered pair's reading is wrong with probability P, in both
  directions (i and j both report the opposite of the truth);
- ``flips_per_step`` K: exactly K distinct random pairs are wrong at each step (both
  directions; together with ``flip_rate``, a pair drawn by either is wrong);
- ``miss_rate`` P: each ordered reading (i about j) is absent (``-1``) with probability P;
- ``odometry_fault`` F with ``odometry_rate`` R: with probability R per robot and step the
  measured distance is ``d (1 ± e) ± F``, F metres beyond the declared bound ``e``;
- ``kidnap``: at one step one robot is moved ``metres`` in a random direction to an
  admissible position, and its odometry does not tell.

Randomness: one stream per fault kind, spawned from ``SeedSequence(seed)`` after the
simulator's three streams, so a faulty run has the same trajectories as the clean run of
the same seed (until a kidnap) and each fault kind draws the same numbers whatever the others.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from visloc.sim.simulator import Measurement, Simulator

__all__ = ["Kidnap", "Faults", "FaultInjector", "parse_kidnap", "parse_odometry_fault"]


@dataclass(frozen=True)
class Kidnap:
    """Move robot ``robot`` by ``metres`` at step ``step`` (after that step's motion)."""

    step: int
    robot: int = 0
    metres: float = 2.0

    def __post_init__(self) -> None:
        if not isinstance(self.step, (int, np.integer)) or self.step < 1:
            raise ValueError(f"kidnap: expected a step >= 1, got {self.step!r}")
        if not isinstance(self.robot, (int, np.integer)) or self.robot < 0:
            raise ValueError(f"kidnap: expected a robot index >= 0, got {self.robot!r}")
        if not (self.metres > 0 and math.isfinite(self.metres)):
            raise ValueError(f"kidnap: expected a finite distance > 0 metres, got "
                             f"{self.metres!r}")


def parse_kidnap(text: str) -> Kidnap:
    """``STEP[:ROBOT[:METRES]]`` (defaults: robot 0, 2 m) as a :class:`Kidnap`."""
    parts = text.split(":")
    if not 1 <= len(parts) <= 3 or any(not p.strip() for p in parts):
        raise ValueError(f"kidnap: expected STEP[:ROBOT[:METRES]], got {text!r}")
    try:
        step = int(parts[0])
        robot = int(parts[1]) if len(parts) > 1 else 0
        metres = float(parts[2]) if len(parts) > 2 else 2.0
    except ValueError:
        raise ValueError(f"kidnap: expected STEP[:ROBOT[:METRES]] (integers, then metres), "
                         f"got {text!r}") from None
    return Kidnap(step, robot, metres)


def parse_odometry_fault(text: str) -> tuple[float, float]:
    """``F[:RATE]`` (metres beyond the bound; probability per robot and step, default 0.01)."""
    parts = text.split(":")
    try:
        if len(parts) > 2:
            raise ValueError
        f = float(parts[0])
        rate = float(parts[1]) if len(parts) > 1 else 0.01
    except ValueError:
        raise ValueError(f"odometry fault: expected F[:RATE] (metres, probability), got "
                         f"{text!r}") from None
    return f, rate


def _probability(name: str, p: float) -> None:
    if not (isinstance(p, (int, float, np.floating)) and 0.0 <= p <= 1.0):
        raise ValueError(f"{name}: expected a probability in [0, 1], got {p!r}")


@dataclass(frozen=True)
class Faults:
    """The faults of a run (all off by default); see the module docstring."""

    flip_rate: float = 0.0
    flips_per_step: int = 0
    miss_rate: float = 0.0
    odometry_fault: float = 0.0
    odometry_rate: float = 0.01
    kidnap: Kidnap | None = None

    def __post_init__(self) -> None:
        _probability("flip_rate", self.flip_rate)
        _probability("miss_rate", self.miss_rate)
        _probability("odometry_rate", self.odometry_rate)
        if not isinstance(self.flips_per_step, (int, np.integer)) or self.flips_per_step < 0:
            raise ValueError(f"flips_per_step: expected an integer >= 0, got "
                             f"{self.flips_per_step!r}")
        if not (self.odometry_fault >= 0 and math.isfinite(self.odometry_fault)):
            raise ValueError(f"odometry_fault: expected a finite distance >= 0 metres, got "
                             f"{self.odometry_fault!r}")

    @property
    def any(self) -> bool:
        """Whether any fault is on."""
        return bool(self.flip_rate or self.flips_per_step or self.miss_rate
                    or (self.odometry_fault and self.odometry_rate) or self.kidnap)

    def to_dict(self) -> dict:
        """The settings as plain data (recorded in run summaries)."""
        return asdict(self)


@dataclass
class FaultInjector:
    """Applies :class:`Faults` to one run's simulator readings; ``counts`` says how many
    faults were injected so far (wrong pairs, missing ordered readings, faulty distances,
    kidnaps)."""

    faults: Faults
    sim: Simulator
    seed: int | None = 0
    counts: dict = field(default_factory=lambda: dict(flipped_pairs=0, missing_readings=0,
                                                      odometry_faults=0, kidnaps=0))

    def __post_init__(self) -> None:
        n = self.sim.n
        pairs = n * (n - 1) // 2
        f = self.faults
        if f.flips_per_step > pairs:
            raise ValueError(f"flips_per_step: {f.flips_per_step} is more than the {pairs} "
                             f"pairs of {n} robots")
        if f.kidnap is not None and f.kidnap.robot >= n:
            raise ValueError(f"kidnap: robot {f.kidnap.robot} does not exist (robots 0.."
                             f"{n - 1})")
        streams = np.random.SeedSequence(self.seed).spawn(4)[3].spawn(4)
        self._rng_flip, self._rng_miss, self._rng_odo, self._rng_kid = (
            np.random.default_rng(s) for s in streams)
        self._I, self._J = np.triu_indices(n, 1)

    def move(self, step: int) -> bool:
        """The kidnap, if it is due at ``step``: moves the robot in ``sim.positions``."""
        k = self.faults.kidnap
        if k is None or k.step != step:
            return False
        p = self.sim.positions[k.robot]
        angles = self._rng_kid.uniform(-math.pi, math.pi, 360)
        cand = p + k.metres * np.column_stack([np.cos(angles), np.sin(angles)])
        ok = np.flatnonzero(self.sim.admissible(cand))
        if len(ok) == 0:
            raise ValueError(f"kidnap: no admissible position {k.metres} m from robot "
                             f"{k.robot} at step {step}")
        pos = self.sim.positions.copy()
        pos[k.robot] = cand[ok[0]]
        self.sim.positions = pos
        self.counts["kidnaps"] += 1
        return True

    def readings(self, visibility: np.ndarray) -> np.ndarray:
        """The readings fed to the estimator from the true ``(n, n)`` visibility: bool, or
        int8 (1 seen, 0 not seen, -1 no reading) when readings may be missing."""
        f = self.faults
        vis = np.array(visibility, dtype=bool)
        I, J = self._I, self._J
        wrong = np.zeros(len(I), dtype=bool)
        if f.flip_rate:
            wrong |= self._rng_flip.random(len(I)) < f.flip_rate
        if f.flips_per_step:
            wrong[self._rng_flip.choice(len(I), f.flips_per_step, replace=False)] = True
        if wrong.any():
            vis[I[wrong], J[wrong]] = ~vis[I[wrong], J[wrong]]
            vis[J[wrong], I[wrong]] = ~vis[J[wrong], I[wrong]]
            self.counts["flipped_pairs"] += int(wrong.sum())
        if not f.miss_rate:
            return vis
        out = vis.astype(np.int8)
        missing = self._rng_miss.random(vis.shape) < f.miss_rate
        np.fill_diagonal(missing, False)
        out[missing] = -1
        self.counts["missing_readings"] += int(missing.sum())
        return out

    def odometry(self, m: Measurement) -> Measurement:
        """``m`` with some measured distances ``F`` beyond the bound (truth kept)."""
        f = self.faults
        if not (f.odometry_fault and f.odometry_rate):
            return m
        n = len(m.distances)
        hit = self._rng_odo.random(n) < f.odometry_rate
        sign = self._rng_odo.choice([-1.0, 1.0], n)
        if not hit.any():
            return m
        d, e, F = m.true_distances, self.sim.distance_error, f.odometry_fault
        sign = np.where(d * (1 - e) - F < 0, 1.0, sign)  # a distance cannot be negative
        dm = m.distances.copy()
        dm[hit] = (d * (1 + sign * e) + sign * F)[hit]
        self.counts["odometry_faults"] += int(hit.sum())
        return Measurement(distances=dm, headings=m.headings, true_distances=m.true_distances,
                           true_headings=m.true_headings)
