"""Pose tracking of a team of robots from odometry, compass and visibility (paper Alg. 2).

::

    [x_i(k)] = f([x_i(k-1)], [u_i(k-1)])                 # predict: interval motion model
    for every pair (i, j):  seen     -> the model's "holds" contraction
                            not seen -> the model's "fails" contraction

:class:`Team` composes small pieces: a :class:`~visloc.estimate.motion.MotionModel`, an
observation model (a :class:`~visloc.core.separators.Separator`; the paper's is
:class:`~visloc.core.separators.Occlusion`), and an update schedule
(:mod:`visloc.estimate.update`: ``"sweeps"``, the default, or the paper's sequential
``"paper"`` pass). It calls only the model's contractors and never looks inside it.

Faults (the fixpoint update; docs/faults.md): readings may be missing (``-1``); with
``outliers=q`` up to ``q`` wrong pair results per robot and step are tolerated (a pair
whose two readings are wrong counts once: docs/faults.md); a robot whose box
empties anyway is *flagged*, re-initialised to global uncertainty and re-localizes from its
team-mates' readings while its own readings contract no trusted box; every step of this is
an :class:`~visloc.estimate.events.Event` in :attr:`Team.events`.

Landmarks (DESIGN section 10; ``landmarks=``): ``m`` fixed subjects with known boxes, after
the ``n`` robots (subjects ``n .. n + m - 1``). They move by zero (their boxes are not
predicted, nor touched by the map's priors: a landmark may stand on a wall), they are seen
(the readings' columns ``n .. n + m - 1``), they see nothing (no rows), and every pair
condition applies to a robot-landmark pair unchanged. A landmark's box is its stated box for
the whole run: a pair's result is applied to the robot only (sound: the landmark's truth is
in its box by assumption, and a contraction of a box that holds the truth keeps it; the
survey box is already as tight as the readings could make it in practice). So a landmark is
never emptied, flagged, re-initialised or re-localized; a robot whose box a landmark
sighting empties is flagged as usual.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from visloc.core.boxes import check_boxes
from visloc.core.compiled.sweeps import combine_latest
from visloc.core.interval import boxes_around, iadd, intersect, is_empty, width
from visloc.core.priors import AllPriors, Prior, Region
from visloc.core.separators import All, MeasuredBearing, MeasuredRange, Separator
from visloc.estimate import motion, robust, update
from visloc.estimate.events import Event, Inconsistency
from visloc.estimate.horizons import Horizon, HorizonMemory
from visloc.estimate.horizons import warm_up as warm_up_horizons
from visloc.estimate.motion import MotionModel, check_headings, check_vector
from visloc.estimate.names import MODES, mode_name
from visloc.estimate.relocalize import Paving
from visloc.estimate.smoothing import Window

__all__ = ["Team", "Event", "Inconsistency", "MODES"]


class Team:
    """The boxes of ``n`` robots and the estimator that tracks them.

    Parameters
    ----------
    boxes : ``(n, 2, 2)`` initial boxes (each must contain the robot's true position).
    inner, outer : ``(m, 2, 2)`` segments of ``E-`` and ``E+`` (or pass ``model``).
    model : a :class:`~visloc.core.separators.Separator` (default: occlusion by the map).
    mode : ``"sweeps"`` (default) or ``"paper"`` (``"fixpoint"``: the former name of
        ``"sweeps"``).
    distance_error : relative odometry bound ``e`` (default 0.01, ±1 %).
    distance_absolute_error : absolute odometry bound ``a`` in metres per step (default 0;
        :class:`~visloc.estimate.motion.MotionModel`).
    displacement_error : direction-free displacement bound ``b`` in metres per step and axis
        (default 0): the true displacement is in ``[d] (cos [θ], sin [θ]) + [-b, b]²``
        (:class:`~visloc.estimate.motion.MotionModel`).
    heading_error : compass bound ``h`` in radians (default 1°).
    max_sweeps, tol : fixpoint stopping rule (sweeps; bound change in metres).
    prior : a :class:`~visloc.core.priors.Prior` (e.g. ``Region(bounds) & FreeSpace(rings)``)
        applied after every prediction and inside every update; ``None``: none (the paper).
    window : fixed-lag smoothing over the last ``window`` steps (0: off;
        :mod:`visloc.estimate.smoothing`); ``Team.window.smoothed`` holds the lagged boxes.
    outliers : ``q``, the wrong pair results tolerated per robot and step (0: the paper).
        Sound while, at each step, at most ``q`` of each robot's applied pairs (one per
        team-mate, with one or both of its readings) hold a wrong reading; sweeps mode only.
    region : ``[xmin, ymin, xmax, ymax]`` the robots never leave: the global uncertainty a
        flagged robot is re-initialised to (contracted by ``prior``); default: the
        ``Region`` of ``prior``, if any; without one a flagged robot keeps its predicted box.
    clear_after : consecutive consistent steps after which a flagged robot is cleared
        (trusted again) if its box is no wider than every trusted robot's, or, with
        ``outliers >= 1``, was rebuilt from global uncertainty since its flag
        (:meth:`_clear`).
    paving_cells : a re-initialised robot re-localizes on a ``paving_cells`` x
        ``paving_cells`` grid of cells over the global box (:mod:`visloc.estimate.relocalize`).
    history : with ``outliers = q >= 1``, also flag (as a suspect, box kept) a robot whose
        companion box, tracked with ``q - 1`` tolerated wrong readings per step, empties: a
        faster kidnap detector (:meth:`_history`). A heuristic, but sound: a suspect's box
        is unchanged and only its readings stop contracting trusted boxes.
    landmarks : ``(m, 2, 2)`` boxes of fixed subjects (module docstring; default none).
        The readings of :meth:`update` are then ``(n, n + m)``; fixpoint mode without a
        window only.
    horizons : :class:`~visloc.estimate.horizons.Horizon` bounds on the chord of ``H``
        consecutive steps (default none): each prediction is also intersected with the
        robot's box of ``H`` steps ago plus the move of those steps
        (:mod:`visloc.estimate.horizons`).

    Examples
    --------
    Two robots with a wall ``x = 3`` up to ``y = 0.9`` between them: each moves 1 m along
    ``x`` (the boxes grow by the motion bounds), then they see each other, over the wall.

    >>> boxes = np.array([[[0.0, 1.0], [0.0, 1.0]], [[4.0, 5.0], [0.0, 1.0]]])
    >>> wall = np.array([[[3.0, -5.0], [3.0, 0.9]]])
    >>> team = Team(boxes, wall, wall)
    >>> team.predict([1.0, 1.0], [0.0, 0.0]).round(3)
    array([[[ 0.99 ,  2.01 ],
            [-0.018,  1.018]],
    <BLANKLINE>
           [[ 4.99 ,  6.01 ],
            [-0.018,  1.018]]])
    >>> team.update([[False, True], [True, False]])  # no inconsistency
    []
    >>> team.boxes.round(3)
    array([[[0.99 , 2.01 ],
            [0.781, 1.018]],
    <BLANKLINE>
           [[4.99 , 6.01 ],
            [0.542, 1.018]]])
    """

    def __init__(self, boxes, inner=None, outer=None, *, model: Separator | None = None,
                 mode: str = "sweeps", distance_error: float = 0.01,
                 heading_error: float = math.radians(1.0), max_sweeps: int = 50,
                 tol: float = 1e-6, prior: Prior | None = None, window: int = 0,
                 outliers: int = 0, region=None, clear_after: int = 10,
                 paving_cells: int = 24, history: bool = True,
                 distance_absolute_error: float = 0.0, landmarks=None,
                 displacement_error: float = 0.0, horizons=()) -> None:
        boxes = check_boxes(boxes, "boxes", finite=True)
        if boxes.ndim != 3:
            raise ValueError(f"boxes: expected shape (n, 2, 2), got {boxes.shape}")
        mode = mode_name(mode)
        self._robots = len(boxes)
        fixed = _landmark_boxes(landmarks)
        if len(fixed):
            if mode != "sweeps":
                raise ValueError("landmarks: the paper's sequential pass has no landmarks; "
                                 "use mode 'sweeps'")
            if window:
                raise ValueError("landmarks: not supported with a smoothing window (window=0)")
            boxes = np.concatenate([boxes, fixed])
        self._landmarks = fixed
        if model is None:
            if inner is None or outer is None:
                raise ValueError("give inner and outer segments, or a model")
            model = All.occlusion(inner, outer)
        elif not isinstance(model, Separator):
            model = All([model])
        self.model = model
        self.mode = mode
        self.motion = MotionModel(distance_error, heading_error, distance_absolute_error,
                                  displacement_error)
        self.horizons = tuple(horizons)
        if not all(isinstance(h, Horizon) for h in self.horizons):
            raise ValueError(f"horizons: expected visloc.estimate.horizons.Horizon objects, got "
                             f"{horizons!r}")
        self._memory = (HorizonMemory(self.horizons, heading_error, self._robots)
                        if self.horizons else None)
        self.max_sweeps = int(max_sweeps)
        self.tol = float(tol)
        if prior is not None and not isinstance(prior, Prior):
            raise ValueError(f"prior: expected a visloc.core.priors.Prior, got {prior!r}")
        self.prior = prior
        if not isinstance(outliers, (int, np.integer)) or outliers < 0:
            raise ValueError(f"outliers: expected an integer >= 0, got {outliers!r}")
        if outliers and mode == "paper":
            raise ValueError("outliers: the paper's sequential pass does not tolerate wrong "
                             "readings; use mode 'sweeps'")
        if not isinstance(clear_after, (int, np.integer)) or clear_after < 1:
            raise ValueError(f"clear_after: expected an integer >= 1, got {clear_after!r}")
        self.outliers = int(outliers)
        self.clear_after = int(clear_after)
        self.paving_cells = int(paving_cells)
        self._reset = _global_box(region, prior)  # (2, 2) or None
        self.window = Window(window, tol=tol) if window else None
        self._delta: np.ndarray | None = None  # displacement of the last prediction
        # displacement since the window's last step (the sum of every prediction's since
        # then: a dropped frame is two moves between updates); None: no move since
        self._moved: np.ndarray | None = None
        self._boxes = boxes
        N = self.subjects
        #: the landmarks (fixed subjects); None without any, so that nothing changes then
        self._fixed = None if not len(fixed) else np.arange(N) >= self._robots
        if model.compiled:  # compile the kernels it uses here, not in the first timed step
            from visloc.core.warmup import groups_for, warm_up

            warm_up(groups_for(mode, self.outliers, prior is not None, N * (N - 1) // 2))
        motion.warm_up()
        if self._memory is not None:
            warm_up_horizons()
        if self.outliers:
            robust.warm_up()
        self.step = 0
        self.sweeps = 0  # sweeps used by the last fixpoint update
        #: every event so far (:mod:`visloc.estimate.events`), in order
        self.events: list[Event] = []
        self._flagged = np.zeros(N, dtype=bool)
        self._streak = np.zeros(N, dtype=np.int64)  # consistent steps while flagged
        # flagged robots re-initialised since their flag: their boxes are rebuilt from
        # global uncertainty by sound contractions only (``_clear``)
        self._rebuilt = np.zeros(N, dtype=bool)
        self._pavings: dict[int, Paving] = {}  # flagged robots' cells (relocalize.Paving)
        self._fresh = np.zeros(N, dtype=bool)  # robots re-initialised in this step
        #: the camera axes (n + m, 2) of a directional model: unknown before the first move
        #: (a landmark's stay unknown: it sees nothing)
        self._axes = np.tile([-math.inf, math.inf], (N, 1))
        # the occluding segment last found per ordered pair (update.contract_to_fixpoint's
        # hints; shared
        # with the companion boxes': hints change the speed only)
        self._hints = np.full((N * N, 2), -1, dtype=np.int64)
        self._measuring: dict[tuple[str, ...], Separator] = {}  # model + measured conditions
        #: the tight companion boxes of the history detector (``_history``), q >= 1 only
        self._shadow = boxes.copy() if self.outliers and history else None

    @classmethod
    def around(cls, positions, half_width: float = 0.5, **kwargs) -> Team:
        """A team whose initial boxes are ``position ± half_width`` (paper: ±50 cm)."""
        return cls(boxes_around(np.asarray(positions, dtype=np.float64), half_width), **kwargs)

    @property
    def n(self) -> int:
        """The number of robots."""
        return self._robots

    @property
    def subjects(self) -> int:
        """``n + m``: the robots, then the landmarks."""
        return len(self._boxes)

    @property
    def boxes(self) -> np.ndarray:
        """Current boxes of the robots ``(n, 2, 2)`` (a copy)."""
        return self._boxes[:self._robots].copy()

    @property
    def landmarks(self) -> np.ndarray:
        """The landmarks' boxes ``(m, 2, 2)`` (a copy; ``(0, 2, 2)`` without any)."""
        return self._landmarks.copy()

    @property
    def flagged(self) -> np.ndarray:
        """``(n,)`` bool: the robots currently flagged as suspect (a copy)."""
        return self._flagged[:self._robots].copy()

    @property
    def inconsistencies(self) -> list[Event]:
        """:attr:`events` (the name used by visloc 0.1)."""
        return self.events

    @property
    def global_box(self) -> np.ndarray | None:
        """The box a flagged robot is re-initialised to (``None``: no region known)."""
        return None if self._reset is None else self._reset.copy()

    @property
    def distance_error(self) -> float:
        return self.motion.distance_error

    @property
    def distance_absolute_error(self) -> float:
        return self.motion.distance_absolute_error

    @property
    def displacement_error(self) -> float:
        return self.motion.displacement_error

    @property
    def heading_error(self) -> float:
        return self.motion.heading_error

    # ----------------------------------------------------------------------- prediction
    def predict(self, distances, headings, axes=None) -> np.ndarray:
        """Interval motion step ``[x] + [d] (cos [θ], sin [θ])`` (Algorithm 2, line 2).

        ``distances`` ``(n,)``: measured distances ``d~ >= 0``; ``headings`` ``(n,)``: measured
        headings ``θ~`` (radians), or ``(n, 2)`` intervals ``[lo, hi]`` holding the direction
        of each step's chord up to the compass error (``[θ] = [lo - h, hi + h]``, DESIGN
        section 10). ``axes`` ``(n, 2)`` (optional): intervals holding each robot's heading
        when the next :meth:`update`'s readings are taken (its camera axis, before the
        field of view's mount), compass error included; default: ``[θ]``. Landmarks do not
        move. Returns the predicted boxes. Its events (a box the
        priors or a paving's prediction empty, the re-initialisation that follows) go to
        :attr:`events` only: a step's events are ``events[len_before_predict:]``, not just
        what :meth:`update` returns.
        """
        d = check_vector("distances", distances, self.n)
        th = check_headings(headings, self.n)
        self._delta = self.motion.displacement(d, th)
        if self.window is not None:
            self._moved = self._delta if self._moved is None else iadd(self._moved,
                                                                        self._delta)
        # the cameras face the headings of this step's move (a field of view's, a measured
        # bearing's axes)
        axes = self.model.axes(self.motion.headings(th) if axes is None else
                               _intervals(check_headings(axes, self.n, "axes")))
        n = self.n
        before = self._boxes[:n].copy() if self._memory is not None else None
        if self._fixed is None:
            self._axes = axes
            self._boxes = iadd(self._boxes, self._delta)
            if self._shadow is not None:
                self._shadow = iadd(self._shadow, self._delta)
        else:  # the robots move, the landmarks do not (their boxes are left as they are)
            self._axes = np.concatenate([axes, self._axes[n:]])
            self._boxes[:n] = iadd(self._boxes[:n], self._delta)
            if self._shadow is not None:
                self._shadow[:n] = iadd(self._shadow[:n], self._delta)
        self.step += 1
        self._fresh = np.zeros(self.subjects, dtype=bool)  # re-initialised in this step
        events = self._bound_by_horizons(before, d, th)
        events += self._move_pavings()
        if self.prior is not None:  # the map's priors hold for robots, not for landmarks
            self._boxes, found = update.apply_prior(
                self._boxes, self.prior, self.step,
                only=None if self._fixed is None else ~self._fixed)
            events += found
        if self.mode == "sweeps":
            events += self._flag([e.robot for e in events])
        self.events.extend(events)
        return self.boxes

    def _bound_by_horizons(self, before, d, th) -> list[Event]:
        """The robots' predicted boxes intersected with their horizons' bounds
        (:mod:`visloc.estimate.horizons`); an empty intersection is an ``"inconsistent"``
        event (cause ``"horizon"``: the box is left as predicted)."""
        if self._memory is None:
            return []
        n = self.n
        self._boxes[:n], dead = self._memory.predict(before, self._boxes[:n], d,
                                                     _intervals(th))
        return [Event(self.step, int(r), (int(r), int(r)), False, "horizon")
                for r in np.flatnonzero(dead)]

    # ----------------------------------------------------------------------- update
    def update(self, visibility, bearings=None, ranges=None) -> list[Event]:
        """Contract all boxes with an ``(n, n)`` visibility matrix (``[i, j]``: i about j):
        booleans (True = i sees j) or integers 1 (seen), 0 (not seen), -1 (no reading).
        With ``m`` landmarks it is ``(n, n + m)``: the robots about the robots, then about
        the landmarks (which see nothing; a result is applied to the robot only).

        ``bearings``, ``ranges`` (optional, sweeps mode): a detection's measured bearing
        and range, ``(n, n + m, 2)`` ``[lo, hi]`` (``[i, j]``: robot i's measurement of j;
        radians from i's camera axis, the heading of the last :meth:`predict` plus the
        field of view's mount; metres), NaN for no measurement; only where ``[i, j]`` is
        seen. Each adds its per-reading condition to the model for this update
        (:class:`~visloc.core.separators.MeasuredBearing`, ``MeasuredRange``): "seen" then
        also proves the bearing in that cone and the distance in that ring. A pair's two
        ranges are intersected (both hold).

        A missing reading concludes nothing; a pair is applied with the reading it has (both
        equal, or one missing). A pair whose two readings differ holds one wrong reading and
        which one is unknown: it is set aside (an ``"asymmetric"`` event), and it does not use
        up the tolerated ``outliers``. With a directional model (a field of view) readings are
        ordered: both readings of a pair are applied, each with its observer's camera axis
        (the heading of the last :meth:`predict`), and a flagged robot re-localizes from the
        fixpoint alone (no paving). Returns this update's events (also appended to
        :attr:`events`).
        """
        vis = self._readings(visibility)
        model = self.model
        if bearings is not None or ranges is not None:
            if self.mode == "paper":
                raise ValueError("bearings, ranges: the paper's sequential pass takes no "
                                 "measured bearing or range; use mode 'sweeps'")
            model, readings = self._measured_readings(vis, bearings, ranges)
        elif self.model.directional:
            readings = update.ordered_readings(vis, self._axes)
        else:
            readings = update.pair_readings(vis)
        if self.mode == "paper":
            events = self._paper_update(vis)
        else:
            events = self._sweeps_update(readings, model)
        if self.window is not None:
            events += self._smooth(readings)
        self.events.extend(events)
        return events

    def _readings(self, visibility) -> np.ndarray:
        """The ``(n + m, n + m)`` int8 reading matrix of :meth:`update`'s ``(n, n + m)``
        visibility: the landmarks' rows are "no reading" (they see nothing)."""
        if self._fixed is None:
            return update.readings_matrix(visibility, self.n)
        vis = update.readings_matrix(visibility, self.n, cols=self.subjects)
        return _with_landmark_rows(vis, self.subjects, -1)

    def _paper_update(self, vis: np.ndarray) -> list[Event]:
        """The paper's sequential pass over every ordered pair with a reading."""
        I, J = np.nonzero(~np.eye(self.n, dtype=bool) & (vis >= 0))
        self._boxes, events = update.sequential(self._boxes, I, J, vis[I, J] == 1, self.model,
                                                step=self.step, prior=self.prior,
                                                axes=self._axes)
        return events

    def _measured_readings(self, vis: np.ndarray, bearings, ranges):
        """The model with the measured conditions given (:meth:`update`) and the readings
        ordered (an asymmetric pair of a symmetric model set aside, as without them), with
        their per-reading parameters."""
        given = {"bearing": bearings, "range": ranges}
        names = tuple(k for k, v in given.items() if v is not None)
        arrays = {k: _measurements(k, given[k], vis, self.n, self.subjects) for k in names}
        if names not in self._measuring:
            parts = self.model.parts or (self.model,)
            cam = next((p for p in parts if p.directional), None)
            new = {"bearing": lambda: MeasuredBearing(getattr(cam, "mount", 0.0)),
                   "range": MeasuredRange}
            self._measuring[names] = All([self.model] + [
                new[k]() for k in names if k not in self.model.per_reading])
        model = self._measuring[names]
        if self.model.directional:
            readings = update.ordered_readings(vis, self._axes)
        else:  # symmetric: a pair whose readings differ is set aside, as without them
            pairs = update.pair_readings(vis)
            vis = vis.copy()
            a = pairs.asymmetric
            vis[a[:, 0], a[:, 1]] = vis[a[:, 1], a[:, 0]] = -1
            readings = replace(update.ordered_readings(vis, self._axes), asymmetric=a)
        I, J = readings.I, readings.J
        measured = {}
        if "bearing" in arrays:  # i's about j, then j's about i
            measured["bearing"] = np.concatenate([arrays["bearing"][I, J],
                                                  arrays["bearing"][J, I]], axis=1)
        if "range" in arrays:  # both readings' rings hold: their intersection
            r1, r2 = arrays["range"][I, J], arrays["range"][J, I]
            measured["range"] = np.column_stack([np.fmax(r1[:, 0], r2[:, 0]),
                                                 np.fmin(r1[:, 1], r2[:, 1])])
        return model, replace(readings, measured=measured)

    def _sweeps_update(self, readings: update.Readings,
                         model: Separator | None = None) -> list[Event]:
        """The fixpoint with fault recovery (:func:`~visloc.estimate.update.guarded`), then
        the flagged robots' pavings, then the flags that can be cleared; ``model``: the
        model of this update (default: :attr:`model`)."""
        events = [Event(self.step, int(i), (int(i), int(j)), bool(s), kind="asymmetric")
                  for i, j, s in readings.asymmetric]
        p = len(readings.I)
        latest = None if self._shadow is None else (np.empty((p, 2, 2)), np.empty((p, 2, 2)))
        self._boxes, found, self.sweeps, self._flagged = update.guarded(
            self._boxes, readings, self.model if model is None else model, step=self.step,
            tol=self.tol,
            max_sweeps=self.max_sweeps, prior=self.prior, outliers=self.outliers,
            flagged=self._flagged, reset=self._resets(), fresh=self._fresh,
            hints=self._hints, latest=latest, fixed=self._fixed)
        for e in found:
            if e.kind == "reinitialised":
                self._restart(e.robot)
        found += self._relocalize(readings)
        found += self._history(readings, latest)
        return events + found + self._clear({e.robot for e in found})

    def _history(self, readings: update.Readings, latest) -> list[Event]:
        """The history detector (``outliers = q >= 1``): suspect the trusted robots whose
        companion box empties.

        Each robot keeps a companion box ``S``: it moves with the robot's odometry, is
        intersected with the robot's box, and at every step is combined with the robot's
        pair contractions of this step's update (``latest``: each pair's last result in the
        fixpoint, trusted pairs only) tolerating ``q - 1`` wrong readings, in one compiled
        pass (:func:`visloc.core.compiled.sweeps.combine_latest`): no contraction of its
        own. While
        no robot has more than ``q - 1`` wrong readings at a step since the companions were reset,
        every ``S`` contains its truth (each result holds its robot's truth when the reading
        is right, the boxes holding theirs; by induction over steps); so an empty ``S`` proves
        a robot with ``q`` wrong readings at some step, or a wrong box (a kidnapped robot,
        odometry beyond its bound). It is tighter than the box (``q - 1`` instead of ``q``,
        and its history), so it empties sooner. The robot is flagged as a suspect: its
        readings stop contracting trusted boxes, its box is kept (not re-initialised: a robot
        with ``q`` wrong readings at a step is within the guarantee, its box holds its truth)
        and is re-initialised as usual if it empties; it is cleared as usual. Its companion
        restarts from its box. On clean data it never fires (no wrong reading: every ``S``
        holds its truth).
        """
        if self._shadow is None:
            return []
        B, f = self._boxes, self._flagged | self._fresh
        if self._fixed is not None:  # no companion for a landmark: its pairs are left out
            f = f | self._fixed
        I, J = readings.I, readings.J
        self._shadow, blame = combine_latest(self._shadow, B, f, I, J, *latest,
                                             self.outliers - 1)
        struck = np.flatnonzero(blame >= 0)
        events = [Event(self.step, int(r), (int(I[k]), int(J[k])), bool(readings.seen[k]),
                        cause="history") for r, k in zip(struck, blame[struck], strict=True)]
        self._flagged[struck] = True  # suspect: its readings no longer contract trusted boxes
        self._streak[struck] = 0
        self._rebuilt[struck] = False  # its box is kept: it may be the wrong one
        self._shadow[struck] = self._boxes[struck]
        return events

    # ----------------------------------------------------------------------- smoothing
    def _smooth(self, readings: update.Readings) -> list[Event]:
        """The fixed-lag window (:mod:`visloc.estimate.smoothing`) after this update: a new
        window step moved by every prediction since the last one, or, with no prediction
        since, one more update of that step; an inconsistent window is reported
        (``robot = -1``, ``cause="window"``)."""
        self._boxes, ok = self.window.push(self.step, self._boxes, self._moved, readings,
                                           self._recontract, self.prior)
        self._moved = None
        return [] if ok else [Event(self.step, -1, (-1, -1), False, cause="window")]

    def _recontract(self, boxes: np.ndarray, readings: update.Readings):
        """A window step's readings applied again to ``boxes`` (a flagged robot's readings
        to its own box only); returns ``(boxes, consistent)``."""
        f = self._flagged
        I, J = readings.I, readings.J
        out, found, _ = update.contract_to_fixpoint(boxes, I, J, readings.seen, self.model,
                                                    step=self.step,
                                        tol=self.tol, max_sweeps=self.max_sweeps,
                                        prior=self.prior, outliers=self.outliers,
                                        apply=(f[I] | ~f[J], f[J] | ~f[I]),
                                        axes=readings.axes, back=readings.back)
        return out, not found

    # ----------------------------------------------------------------------- faults
    def _resets(self) -> np.ndarray | None:
        return None if self._reset is None else np.broadcast_to(self._reset,
                                                                (self.subjects, 2, 2))

    def _flag(self, robots) -> list[Event]:
        """Flag ``robots`` and re-initialise their boxes and pavings (when a region is
        known); returns the ``"reinitialised"`` events."""
        out: list[Event] = []
        for r in sorted(set(robots)):
            self._flagged[r] = True
            self._streak[r] = 0
            if self._memory is not None and r < self.n:  # its past boxes may be wrong
                self._memory.forget(r, self.step)
            if self._reset is not None:
                self._boxes[r] = self._reset
                self._restart(r)
                out.append(Event(self.step, r, (r, r), False, kind="reinitialised"))
        return out

    def _restart(self, r: int) -> None:
        """Robot ``r`` was re-initialised: a new paving, and its past boxes in the window
        forgotten (they were wrong, or may be)."""
        if not self.model.directional:  # (a paving's readings are not oriented)
            self._pavings[r] = Paving(self._reset, self.paving_cells, self.prior)
        self._fresh[r] = True  # this step's readings of r are the suspects: from the next on
        self._rebuilt[r] = True
        if self.window is not None:
            for s in self.window.steps:
                s.boxes[r] = self._reset
            if self.window.anchor is not None:
                self.window.anchor[r] = self._reset

    def _move_pavings(self) -> list[Event]:
        """Predict the pavings (cell + displacement, priors); box ∩= hull. An emptied
        paving is an ``"inconsistent"`` event (``cause="prior"``)."""
        out: list[Event] = []
        for r, pav in self._pavings.items():
            pav.predict(self._delta[r], self.prior)
            h = pav.hull()
            if is_empty(h):
                out.append(Event(self.step, r, (r, r), False, "prior"))
            else:
                self._boxes[r] = intersect(self._boxes[r], h)
        return out

    def _relocalize(self, readings: update.Readings) -> list[Event]:
        """Contract each flagged robot's paving by its readings with its team-mates' boxes;
        box ∩= hull. A paving left empty is inconsistent: the robot is re-initialised."""
        out: list[Event] = []
        if not self._pavings:
            return out
        I, J = readings.I, readings.J
        limit = 2 * self._trusted_width()
        for r, pav in list(self._pavings.items()):
            if self._fresh[r]:
                continue
            mine = (I == r) | (J == r)
            partners = np.where(I == r, J, I)
            mine &= ~self._flagged[partners]  # flagged team-mates' boxes teach little
            h = pav.update(self._boxes[r], self._boxes[partners[mine]], readings.seen[mine],
                           self.model, self.outliers)
            cut = intersect(self._boxes[r], h)
            if is_empty(cut):
                out.append(Event(self.step, r, (r, r), False))
                out += self._flag([r])
                continue
            self._boxes[r] = cut
            if np.all(width(cut) <= limit):  # one box does as well from now on
                del self._pavings[r]
        return out

    def _trusted_width(self) -> np.ndarray:
        """The widest box, per axis, of the trusted robots not re-localizing on a paving
        (``inf`` when there are none)."""
        trusted = ~self._flagged
        trusted[list(self._pavings)] = False
        if self._fixed is not None:  # the robots' boxes, not the landmarks'
            trusted &= ~self._fixed
        return width(self._boxes[trusted]).max(axis=0) if trusted.any() else np.full(2, np.inf)

    def _clear(self, inconsistent: set[int]) -> list[Event]:
        """Count the consistent steps of flagged robots and clear (trust again) those
        consistent for ``clear_after`` steps in a row whose box is no wider, per axis, than
        every trusted robot's box (not on a paving), or, with ``outliers >= 1``, was rebuilt:
        re-initialised to global uncertainty since the flag, then only contracted soundly,
        so it holds the truth whenever the assumptions have held since, however wide it is
        (and the team-mates tolerate one wrong partner). A rebuilt robot keeps its paving
        until its box is narrow (:meth:`_relocalize`). With ``outliers = 0`` nothing
        protects the team from wrong readings, and the width rule alone was measured to
        keep more boxes right (docs/faults.md)."""
        if not self._flagged.any():  # nothing to count or clear
            self._streak[:] = 0
            return []
        bad = np.zeros(self.subjects, dtype=bool)
        bad[list(inconsistent)] = True
        self._streak = np.where(self._flagged & ~bad, self._streak + 1, 0)
        narrow = np.all(width(self._boxes) <= self._trusted_width(), axis=1)
        rebuilt = self._rebuilt & (self.outliers > 0)
        ok = self._flagged & (self._streak >= self.clear_after) & (rebuilt | narrow)
        ok &= ~is_empty(self._boxes)
        self._flagged[ok] = False
        self._streak[ok] = 0
        for r in np.flatnonzero(ok & ~rebuilt):
            self._pavings.pop(int(r), None)
        self._rebuilt[ok] = False
        return [Event(self.step, int(r), (int(r), int(r)), False, kind="cleared")
                for r in np.flatnonzero(ok)]


def _landmark_boxes(landmarks) -> np.ndarray:
    """The ``landmarks`` of :class:`Team` as ``(m, 2, 2)`` (``(0, 2, 2)`` for None)."""
    if landmarks is None:
        return np.zeros((0, 2, 2))
    b = check_boxes(landmarks, "landmarks", finite=True)
    if b.size == 0:
        return np.zeros((0, 2, 2))
    if b.ndim != 3:
        raise ValueError(f"landmarks: expected shape (m, 2, 2), got {b.shape}")
    return b.copy()


def _intervals(headings: np.ndarray) -> np.ndarray:
    """Headings ``(n,)`` as intervals ``[θ, θ]`` ``(n, 2)``; intervals as they are."""
    return headings if headings.ndim == 2 else np.stack([headings, headings], axis=-1)


def _with_landmark_rows(a: np.ndarray, subjects: int, fill) -> np.ndarray:
    """An ``(n, n + m, ...)`` array of the robots' rows, completed to ``(n + m, n + m, ...)``
    with the landmarks' rows of ``fill`` (the diagonal of an int8 reading matrix 1)."""
    out = np.full((subjects,) + a.shape[1:], fill, dtype=a.dtype)
    out[:len(a)] = a
    if a.ndim == 2:
        idx = np.arange(len(a), subjects)
        out[idx, idx] = 1
    return out


def _measurements(name: str, values, vis: np.ndarray, n: int,
                  subjects: int | None = None) -> np.ndarray:
    """Checked ``(n, n + m, 2)`` ``[lo, hi]`` measurements (:meth:`Team.update`), NaN: none,
    as ``(n + m, n + m, 2)`` (the landmarks' rows NaN); ValueError naming the entry
    otherwise."""
    N = n if subjects is None else subjects
    a = np.asarray(values, dtype=np.float64)
    if a.shape != (n, N, 2):
        raise ValueError(f"{name}s: expected an ({n}, {N}, 2) array of [lo, hi], got shape "
                         f"{a.shape}")
    if N != n:
        a = _with_landmark_rows(a, N, np.nan)
    nan = np.isnan(a)
    bad = (nan[..., 0] != nan[..., 1]) | np.isinf(a).any(axis=-1)
    bad |= ~nan[..., 0] & ~(a[..., 0] <= a[..., 1])
    if name == "range":
        bad |= ~nan[..., 1] & ~(a[..., 1] >= 0)
    if name == "bearing":
        bad |= ~nan[..., 0] & ~(np.abs(a).max(axis=-1) <= 4 * math.pi)
    if bad.any():
        i, j = (int(v) for v in np.argwhere(bad)[0])
        raise ValueError(f"{name}s[{i}, {j}]: expected [lo, hi] with lo <= hi (both NaN: no "
                         f"measurement), got {a[i, j].tolist()}")
    extra = ~nan[..., 0] & (vis != 1)
    if extra.any():
        i, j = (int(v) for v in np.argwhere(extra)[0])
        raise ValueError(f"{name}s[{i}, {j}]: a measurement needs a seen reading "
                         f"(visibility[{i}, {j}] is {int(vis[i, j])})")
    return a


def _global_box(region, prior: Prior | None) -> np.ndarray | None:
    """The region box (``region``, else the ``Region`` of ``prior``) contracted by ``prior``,
    as ``(2, 2)``, or ``None`` when no region is known."""
    if region is None:
        parts = prior.priors if isinstance(prior, AllPriors) else [prior]
        found = [p for p in parts if isinstance(p, Region)]
        if not found:
            return None
        box = found[0].box.copy()
    else:
        box = Region(region).box.copy()
    if prior is not None:
        contracted = prior.contract(box)
        if not is_empty(contracted):
            box = contracted
    return box
