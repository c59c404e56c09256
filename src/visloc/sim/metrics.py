"""What a run is judged by: containment, widths and the paper's success rule.

**Success** (the paper's "successful tracking", Section V), read as: a run tracked when

- both final widths are at most :data:`SUCCESS_FINAL_CM` (110 cm: the paper's "final
  incertitude around 100 cm (or smaller)", the initial boxes being 100 cm wide), **or**
- the average width is at least the final width, both summed over the two axes (the paper's
  second criterion, "the imprecision is maintained and does not increase").

Read this way the paper's own Table I gives exactly the minimal teams the paper states
(8 robots in E3, 12 in E1, 16 in E2).

**Verdict** (:func:`verdict`): the widths alone never make a run "tracked". Where the truth
is known, a run is ``"tracked"`` only when no robot-step was lost (containment 1.0) *and*
the widths rule holds; ``"lost"`` when some robot-step was lost, whatever the widths;
``"not tracked"`` otherwise. Where it is not known (a recorded log without truth) the
verdict is what the data can say: ``"consistent"`` (no box emptied, no robot flagged) or
``"inconsistent"``; the widths rule is then reported on its own (``widths_rule``) and
``success`` is ``None``, unknown.

**Faults** (:func:`fault_metrics`): lost and silently lost robot-steps, the estimator's
events by kind, and for a kidnap the steps to flag and to re-localize (docs/faults.md).
"""

from __future__ import annotations

import numpy as np

__all__ = ["SUCCESS_FINAL_CM", "VERDICTS", "is_success", "verdict", "fault_metrics",
           "kidnap_metrics"]

#: Final-width bound (cm, each axis) of the success rule.
SUCCESS_FINAL_CM = 110.0


def is_success(avg_x: float, avg_y: float, final_x: float, final_y: float) -> bool:
    """The success rule (module docstring): finals <= 110 cm, or average >= final."""
    if final_x <= SUCCESS_FINAL_CM and final_y <= SUCCESS_FINAL_CM:
        return True
    return avg_x + avg_y >= final_x + final_y


#: The verdicts of :func:`verdict`: with the truth known, then without it.
VERDICTS = ("tracked", "lost", "not tracked", "consistent", "inconsistent")


def verdict(widths_rule: bool, lost_robot_steps: int | None, inconsistencies: int,
            flagged_robot_steps: int) -> str:
    """The run's verdict (module docstring): ``lost_robot_steps`` is ``None`` when the truth
    is unknown. ``"tracked"`` needs the truth inside its box at every robot-step *and*
    ``widths_rule`` (:func:`is_success`)."""
    if lost_robot_steps is not None:
        if lost_robot_steps:
            return "lost"
        return "tracked" if widths_rule else "not tracked"
    return "inconsistent" if inconsistencies or flagged_robot_steps else "consistent"


# ----------------------------------------------------------------------------- faults

def fault_metrics(contained: np.ndarray, flagged: np.ndarray | None, events: list,
                  faults: dict | None = None) -> dict:
    """What a run with faults is judged by (keys of the run summary):

    - ``lost_robot_steps``: robot-steps (steps 0..K) with the truth outside its box;
    - ``unflagged_lost_robot_steps``: those where the robot was not flagged as suspect (the
      silent failures);
    - ``events``: the estimator's events counted by kind
      (:data:`visloc.estimate.events.KINDS`);
    - ``suspected``: of the ``"inconsistent"`` events, those of the history detector
      (``cause="history"``: a robot suspected, its box kept, not emptied; the others are the
      summary's ``empty_boxes``);
    - for a kidnap of robot ``r`` at step ``s`` (``faults["kidnap"]``): ``steps_to_flag``,
      the steps from ``s`` until ``r`` is flagged (``None``: never); ``steps_to_contain``,
      from ``s`` until ``r``'s box contains its truth and does so to the end (a box
      re-initialised to global uncertainty does at once); ``steps_to_relocalize``, until
      moreover ``r`` is no longer flagged (the estimator trusts it again; ``None``: not by
      the end);
      ``kidnap_others_lost_robot_steps``, lost robot-steps of the other robots from ``s`` on.

    ``contained`` and ``flagged`` are ``(K+1, n)`` bool; without truth (``contained`` empty)
    the counts are ``None``.
    """
    from visloc.estimate.events import KINDS

    kinds = {k: 0 for k in KINDS}
    for e in events:
        kind = getattr(e, "kind", "inconsistent")
        kinds[kind] = kinds.get(kind, 0) + 1
    contained = np.asarray(contained, dtype=bool)
    if flagged is None or np.shape(flagged) != contained.shape:
        flagged = np.zeros(contained.shape, dtype=bool)
    out: dict = {"lost_robot_steps": None, "unflagged_lost_robot_steps": None}
    if contained.size:
        lost = ~contained
        out = {"lost_robot_steps": int(lost.sum()),
               "unflagged_lost_robot_steps": int((lost & ~flagged).sum())}
    out["events"] = kinds
    out["suspected"] = sum(getattr(e, "kind", "inconsistent") == "inconsistent"
                           and getattr(e, "cause", "reading") == "history" for e in events)
    kidnap = (faults or {}).get("kidnap")
    if kidnap is not None and contained.size:
        s, r = int(kidnap["step"]), int(kidnap["robot"])
        out.update(kidnap_metrics(contained, flagged, s, r))
    return out


def kidnap_metrics(contained: np.ndarray, flagged: np.ndarray, step: int, robot: int) -> dict:
    """``steps_to_flag``, ``steps_to_contain``, ``steps_to_relocalize`` and
    ``kidnap_others_lost_robot_steps`` of robot ``robot`` kidnapped at ``step`` (see
    :func:`fault_metrics`)."""
    after_f = flagged[step:, robot]
    to_flag = int(np.argmax(after_f)) if after_f.any() else None
    inside = contained[step:, robot]
    others = np.delete(contained[step:], robot, axis=1)
    return {"steps_to_flag": to_flag, "steps_to_contain": _holds_from(inside),
            "steps_to_relocalize": _holds_from(inside & ~flagged[step:, robot]),
            "kidnap_others_lost_robot_steps": int((~others).sum())}


def _holds_from(good: np.ndarray) -> int | None:
    """The first index from which ``good`` holds to the end (``None``: not at the end)."""
    bad = np.flatnonzero(~good)
    if len(bad) == 0:
        return 0
    if bad[-1] == len(good) - 1:
        return None
    return int(bad[-1] + 1)
