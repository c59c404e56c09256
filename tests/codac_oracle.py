"""Run in a subprocess by test_codac.py: importing codac switches the FPU to round-upward,
which must not leak into the other tests. Reads cases as JSON on stdin, prints JSON results:
Codac's CtcVisible box and visloc's contract_visible box (computed under Codac's rounding).
Floats travel as ``float.hex`` strings: decimal conversion is not exact under round-upward."""

import json
import sys

import codac
import numpy as np

from visloc import contract_visible, is_empty
from visloc.core.interval import rounds_to_nearest


def box_or_none(b):
    return None if is_empty(b) else [[float(v).hex() for v in row] for row in np.asarray(b)]


def unhex(x):
    return np.vectorize(float.fromhex)(np.array(x, dtype=object)).astype(float)


def main() -> None:
    cases = json.load(sys.stdin)
    out = {"rounds_to_nearest": rounds_to_nearest(), "codac": [], "visloc": []}
    for case in cases:
        a = unhex(case["a"])
        X = unhex(case["X"])
        segs = unhex(case["segs"])
        segments = [codac.Segment(codac.IntervalVector(list(map(float, s[0]))),
                                  codac.IntervalVector(list(map(float, s[1])))) for s in segs]
        ctc = codac.CtcVisible(codac.IntervalVector(list(map(float, a))), segments)
        r = ctc.contract(codac.IntervalVector([[X[0, 0], X[0, 1]], [X[1, 0], X[1, 1]]]))
        out["codac"].append(None if r.is_empty() else
                            [[float(r[k].lb()).hex(), float(r[k].ub()).hex()] for k in (0, 1)])
        point = np.stack([a, a], -1)
        out["visloc"].append(box_or_none(contract_visible(X, point, segs)[0]))
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
