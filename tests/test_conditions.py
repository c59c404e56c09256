"""Every condition kind of the table (:data:`visloc.core.conditions.KINDS`), tested the same
way: a new kind gets these tests by being a row there and having its oracle here.

For each kind and each of its example parameter rows: sampled soundness against the exact
oracle (random boxes, points in them, a true heading in the compass interval; the condition
decided exactly at each pair of points; every pair consistent with the reading survives),
for the condition alone, its complement ``~c``, and its union ``c | d`` and intersection
``c & d`` with the next kind of the table; the compiled path (one call for a conjunction of
built-ins) equals the Python path (the parts one by one, in turn or hulled); and the
simulated sensor's test of the kind agrees with the oracle.
"""

from __future__ import annotations

import math
from fractions import Fraction
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from oracle import crosses, sample_box

from visloc.core.conditions import KINDS as _KINDS
from visloc.core.conditions import ConditionSpec

#: The table as the library defines it (a snapshot: a kind registered later at run time,
#: e.g. by the docs' example, is not the library's).
KINDS = dict(_KINDS)
MARGIN = 1e-7  # samples this close (rad) to a cone's edge are ambiguous in floats: skipped
WALL = np.array([[[0.0, -1.5], [0.5, 1.5]]])
MAP = SimpleNamespace(inner=WALL, outer=WALL, name="wall")


def _occlusion(p, q, heading, prm):
    return not crosses(p, q, WALL[0, 0], WALL[0, 1]), True


def _max_range(p, q, heading, prm):
    d2 = sum((Fraction(float(a)) - Fraction(float(b))) ** 2 for a, b in zip(p, q, strict=True))
    return d2 <= Fraction(prm["r"]) ** 2, True


def _fov(p, q, heading, prm):
    d = q - p
    if math.hypot(d[0], d[1]) < 1e-9:
        return True, False
    axis = heading + math.radians(prm.get("mount", 0.0))
    rel = (math.atan2(d[1], d[0]) - axis + math.pi) % (2 * math.pi) - math.pi
    half = math.radians(prm["degrees"]) / 2
    return abs(rel) <= half, abs(abs(rel) - half) > MARGIN


def _zone(p, q, heading, prm):
    """Inside the cone of ``degrees`` about the axis and within ``r`` (a guaranteed detection
    zone: its "not seen" contraction must keep every pair outside it)."""
    cone, ok = _fov(p, q, heading, prm)
    near, _ = _max_range(p, q, heading, prm)
    d = math.hypot(*(q - p))
    return cone and near, (ok or not near) and abs(d - prm["r"]) > 1e-9


def _bearing(p, q, heading, prm):
    """The bearing of ``q − p`` within ``[lo, hi]`` of the axis (heading + mount), modulo 2π."""
    d = q - p
    if math.hypot(d[0], d[1]) < 1e-9:
        return True, False
    axis = heading + math.radians(prm.get("mount", 0.0))
    rel = (math.atan2(d[1], d[0]) - axis - prm["lo"]) % (2 * math.pi)
    width = prm["hi"] - prm["lo"]
    near = min(abs(rel - width), rel, 2 * math.pi - rel)
    return rel <= width, near > MARGIN


def _ring(p, q, heading, prm):
    d2 = sum((Fraction(float(a)) - Fraction(float(b))) ** 2 for a, b in zip(p, q, strict=True))
    lo = max(prm["lo"], 0.0)
    return Fraction(lo) ** 2 <= d2 <= Fraction(prm["hi"]) ** 2, True


#: kind -> (example parameter rows, the exact oracle ``(p, q, heading, params) ->
#: (holds, decidable)``). A per-reading kind's rows hold its reading's parameters too
#: (``lo``, ``hi``: :attr:`visloc.core.conditions.Kind.reading`).
ORACLES = {
    "occlusion": ([{}], _occlusion),
    "max_range": ([{"r": 0.7}, {"r": 2.5}], _max_range),
    "fov": ([{"degrees": 60}, {"degrees": 250}, {"degrees": 90, "mount": 40}], _fov),
    "detection_zone": ([{"degrees": 40, "r": 1.5}, {"degrees": 360, "r": 0.8},
                        {"degrees": 200, "r": 3.0, "mount": -30}], _zone),
    "bearing": ([{"lo": -0.3, "hi": 0.2}, {"lo": 2.5, "hi": 3.6}, {"lo": -2.0, "hi": 2.1},
                 {"lo": 0.4, "hi": 0.5, "mount": 40}], _bearing),
    "range": ([{"lo": 0.5, "hi": 1.5}, {"lo": 0.0, "hi": 2.0}, {"lo": 2.0, "hi": 2.2}], _ring),
}

CASES = [(kind, prm) for kind in KINDS for prm in ORACLES.get(kind, ([{}], None))[0]]
FORMS = ["plain", "not", "or", "and"]


def _partner(kind: str) -> str:
    names = list(KINDS)
    return names[(names.index(kind) + 1) % len(names)]


def _atom(kind: str, prm: dict):
    """The separator of a row, its oracle, and its per-reading parameters (name -> (1, 2))."""
    reading = KINDS[kind].reading
    spec = {k: v for k, v in prm.items() if k not in reading}
    sep = ConditionSpec.make(kind, **spec).separator(MAP)
    truth = ORACLES[kind][1]
    params = {kind: np.array([[prm[k] for k in reading]])} if reading else {}
    return sep, (lambda p, q, th: truth(p, q, th, prm)), params


def _partner_row(kind: str, prm: dict) -> tuple[str, dict]:
    """The next kind of the table and its first example row (the same camera mount)."""
    other = _partner(kind)
    row = dict(ORACLES[other][0][0])
    if "mount" in prm and "mount" in [p.name for p in KINDS[other].params]:
        row["mount"] = prm["mount"]
    return other, row


def _expression(kind: str, prm: dict, form: str):
    sep, truth, params = _atom(kind, prm)
    if form == "plain":
        return sep, truth, params
    if form == "not":
        return ~sep, lambda p, q, th: (not truth(p, q, th)[0], truth(p, q, th)[1]), params
    sep2, truth2, params2 = _atom(*_partner_row(kind, prm))

    def both(p, q, th):
        (a, ok_a), (b, ok_b) = truth(p, q, th), truth2(p, q, th)
        return (a or b) if form == "or" else (a and b), ok_a and ok_b
    return (sep | sep2) if form == "or" else (sep & sep2), both, {**params, **params2}


def test_every_kind_has_its_oracle():
    assert set(ORACLES) == set(KINDS), "a new condition kind needs its oracle in ORACLES"
    for kind, (examples, _) in ORACLES.items():
        for prm in examples:  # the examples are valid rows
            ConditionSpec.make(kind, **{k: v for k, v in prm.items()
                                        if k not in KINDS[kind].reading})


def _box(c, w):
    return np.array([[c[0] - w[0], c[0] + w[0]], [c[1] - w[1], c[1] + w[1]]], dtype=float)


def _inside(box, p):
    return box[0, 0] <= p[0] <= box[0, 1] and box[1, 0] <= p[1] <= box[1, 1]


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("kind, prm", CASES, ids=[f"{k}{p}" for k, p in CASES])
@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=4, max_size=4),
       st.lists(st.floats(0.05, 2.0), min_size=4, max_size=4),
       st.floats(-4, 4), st.floats(0, 0.1), st.integers(0, 2**32 - 1))
def test_every_consistent_sample_survives(kind, prm, form, c, w, h, herr, seed):
    sep, truth, params = _expression(kind, prm, form)
    X, Y = _box(c[:2], w[:2]), _box(c[2:], w[2:])
    rng = np.random.default_rng(seed)
    P, Q = sample_box(rng, X, 8), sample_box(rng, Y, 8)
    # the observers' camera axes: the compass interval, turned by the camera's mount
    kw = {"axes": sep.axes(np.array([[h - herr, h + herr]]))} if sep.directional else {}
    if params:
        kw["params"] = params
    out = {s: sep.contract(X[None], Y[None], np.array([s]), **kw) for s in (True, False)}
    for p in P:
        for q in Q:
            holds, ok = truth(p, q, h - herr + rng.uniform() * 2 * herr)
            if ok:
                R1, R2 = out[holds]
                assert _inside(R1[0], p) and _inside(R2[0], q), (kind, prm, form, X, Y, p, q)


@pytest.mark.parametrize("kind, prm", CASES, ids=[f"{k}{p}" for k, p in CASES])
def test_the_compiled_path_equals_the_python_path(kind, prm):
    """A conjunction of this kind with the next one: one compiled call, and the Python
    path (the parts one by one: in turn when seen, hulled when not), the same floats."""
    from visloc.core.separators import All

    other, row = _partner_row(kind, prm)
    atoms = sorted([(kind, prm), (other, row)], key=lambda a: list(KINDS).index(a[0]))
    built = [_atom(k, r) for k, r in atoms]
    seps = [a[0] for a in built]
    params = {k: v for a in built for k, v in a[2].items()}
    model = All(seps)
    if not all(s.compiled for s in seps):
        pytest.skip("a kind written in Python has no compiled path")
    assert model.compiled
    rng = np.random.default_rng(3)
    for _ in range(60):
        X = _box(rng.uniform(-3, 3, 2), rng.uniform(0.05, 2, 2))[None]
        Y = _box(rng.uniform(-3, 3, 2), rng.uniform(0.05, 2, 2))[None]
        h = rng.uniform(-4, 4)
        axes = np.array([[h - 0.02, h + 0.02]])
        for seen in (True, False):
            s = np.array([seen])
            kw = {"axes": axes} if model.directional else {}
            got = model.contract(X, Y, s, **kw, params=params or None)
            want = model._one_way(X, Y, s, axes if model.directional else None,
                                  model._params_spec(1, params or None))
            assert all(np.array_equal(g, v) for g, v in zip(got, want, strict=True)), (
                kind, prm, seen, X, Y)


#: The kinds a simulated sensor decides (a per-reading condition is measured from the truth,
#: so it always holds: tests/test_measured.py runs simulations with them).
SENSED = [(k, p) for k, p in CASES if not KINDS[k].reading]


@pytest.mark.parametrize("kind, prm", SENSED, ids=[f"{k}{p}" for k, p in SENSED])
def test_the_simulated_sensor_agrees_with_the_oracle(kind, prm):
    rng = np.random.default_rng(5)
    pos = rng.uniform(-3, 3, (12, 2))
    headings = rng.uniform(-4, 4, 12)
    d = pos[None, :, :] - pos[:, None, :]
    clear = np.array([[not crosses(a, b, WALL[0, 0], WALL[0, 1]) for b in pos] for a in pos])
    got = ConditionSpec.make(kind, **prm).sense(d, headings, clear)
    truth = ORACLES[kind][1]
    for i in range(12):
        for j in range(12):
            if i != j:
                want, ok = truth(pos[i], pos[j], headings[i], prm)
                assert not ok or got[i, j] == want, (kind, prm, i, j)
