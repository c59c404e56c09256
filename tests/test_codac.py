"""Codac (optional oracle): C_V from a point is sound and at least as tight as CtcVisible.

Codac runs in a subprocess (``codac_oracle.py``): importing it switches the FPU to
round-upward for the whole process. The subprocess also runs visloc under that rounding mode,
which must stay sound (sums then widen by one ulp).
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from oracle import crossing_matrix, sample_box

from visloc import contract_visible, is_empty

pytestmark = pytest.mark.skipif(importlib.util.find_spec("codac") is None,
                                reason="codac (optional test oracle) is not installed")


def _hex(a):
    return np.vectorize(lambda v: float(v).hex(), otypes=[object])(np.asarray(a)).tolist()


def _unhex(x):
    return None if x is None else np.vectorize(float.fromhex)(np.array(x, dtype=object))


def _cases(rng, k):
    cases = []
    for _ in range(k):
        c = rng.uniform(0, 10, 2)
        w = rng.uniform(0.1, 2.0, 2)
        cases.append({"a": rng.uniform(0, 10, 2), "X": np.stack([c - w, c + w], -1),
                      "segs": rng.uniform(0, 10, (int(rng.integers(1, 6)), 2, 2))})
    return cases


def _inside(b, P):
    return ((b[0, 0] <= P[:, 0]) & (P[:, 0] <= b[0, 1])
            & (b[1, 0] <= P[:, 1]) & (P[:, 1] <= b[1, 1]))


def test_contract_visible_from_a_point_vs_codac():
    rng = np.random.default_rng(0)
    cases = _cases(rng, 200)
    proc = subprocess.run([sys.executable, str(Path(__file__).with_name("codac_oracle.py"))],
                          input=json.dumps([{k: _hex(v) for k, v in c.items()} for c in cases]),
                          capture_output=True, text=True, check=True)
    res = json.loads(proc.stdout)
    assert res["rounds_to_nearest"] is False  # codac did switch the rounding mode
    tighter = 0
    for case, theirs, ours_up in zip(cases, res["codac"], res["visloc"], strict=True):
        a, X, segs = case["a"], case["X"], case["segs"]
        theirs, ours_up = _unhex(theirs), _unhex(ours_up)
        ours = contract_visible(X, np.stack([a, a], -1), segs)[0]
        P = sample_box(rng, X, 80)
        sees = ~crossing_matrix(P, a[None], segs)[:, 0]
        for box in (ours, ours_up):
            if sees.any():  # sound, in both rounding modes
                assert box is not None and not is_empty(box)
                assert _inside(box, P[sees]).all()
        if ours_up is not None and not is_empty(ours):  # round-up result encloses ours
            up = ours_up
            assert np.all(up[:, 0] <= ours[:, 0]) and np.all(up[:, 1] >= ours[:, 1])
        if theirs is None:
            assert is_empty(ours) or not sees.any()
            continue
        if is_empty(ours):
            tighter += 1
            continue
        assert np.all(ours[:, 0] >= theirs[:, 0] - 1e-9), (case, ours, theirs)
        assert np.all(ours[:, 1] <= theirs[:, 1] + 1e-9), (case, ours, theirs)
        tighter += bool(np.any(np.abs(ours - theirs) > 1e-9))
    print(f"\nvisloc strictly tighter than Codac's CtcVisible in {tighter}/{len(cases)} cases")
