"""What the estimator reports: readings that contradict the boxes and the map, and what the
estimator did about them (:attr:`visloc.estimate.team.Team.events`).

Kinds (:data:`KINDS`):

- ``"inconsistent"``: a robot's box became empty (``cause="reading"``: its pair
  contractions, relaxed by the tolerated outliers, have no common point; ``cause="prior"``:
  the priors left nothing). The data contradict the model: a wrong reading beyond the
  tolerated number, a faulty odometry, a kidnapped robot, a wrong map. The robot is flagged.
- ``"asymmetric"``: ``i`` sees ``j`` but ``j`` does not see ``i``: one of the two readings is
  wrong (neither is applied, and the pair uses up none of the tolerated outliers).
- ``"reinitialised"``: a flagged robot's box was reset to global uncertainty (the region,
  contracted by the priors).
- ``"cleared"``: a flagged robot stayed consistent long enough, and its box was rebuilt from
  global uncertainty since its flag (however wide it still is) or is no wider than its
  trusted team-mates'; its readings are applied to the others again.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Event", "Inconsistency", "KINDS"]

#: The kinds of :class:`Event`, in the order summaries list them.
KINDS = ("inconsistent", "asymmetric", "reinitialised", "cleared")


@dataclass(frozen=True)
class Event:
    """One event at ``step`` for ``robot``; ``pair`` and ``seen`` name the reading involved
    (``pair == (robot, robot)`` and ``seen=False`` when no single reading is involved).

    Examples
    --------
    >>> e = Event(step=3, robot=1, pair=(1, 2), seen=True)  # robot 1's reading about 2
    >>> e.kind, e.cause
    ('inconsistent', 'reading')
    >>> e.reason
    "step 3: robot 1's box became empty (1 sees 2 contradicts the boxes and the map); robot flagged"
    """

    step: int
    robot: int
    pair: tuple[int, int]
    seen: bool
    #: ``"reading"`` (a pair contraction emptied the box) or ``"prior"`` (the priors did: the
    #: robot cannot be anywhere the map allows; ``pair`` is then ``(robot, robot)``), or
    #: ``"window"`` (the smoothing window was inconsistent; ``robot`` is then ``-1``), or
    #: ``"horizon"`` (a horizon's bound and the prediction have no common point).
    cause: str = "reading"
    #: one of :data:`KINDS`
    kind: str = "inconsistent"

    @property
    def reason(self) -> str:
        s, r = self.step, self.robot
        if self.kind == "asymmetric":
            i, j = self.pair
            what = "sees" if self.seen else "does not see"
            return (f"step {s}: {i} {what} {j} but not the other way round: one reading is "
                    f"wrong; neither is applied")
        if self.kind == "reinitialised":
            return f"step {s}: robot {r}'s box reset to global uncertainty (region and priors)"
        if self.kind == "cleared":
            return (f"step {s}: robot {r} trusted again (consistent, its box rebuilt from "
                    f"global uncertainty or no wider than its team-mates'); its readings are "
                    f"applied to the others again")
        if self.cause == "window":
            return (f"step {s}: the smoothing window's constraints are inconsistent; its work "
                    f"for this step was discarded")
        if self.cause == "horizon":
            return (f"step {s}: robot {r}'s predicted box and its box of a horizon ago plus "
                    f"the horizon's move have no common point (the motion bounds do not "
                    f"hold); robot flagged")
        if self.cause == "prior":
            return (f"step {s}: robot {r}'s box became empty under the priors "
                    f"(region / free space); robot flagged")
        i, j = self.pair
        what = "sees" if self.seen else "does not see"
        return (f"step {s}: robot {r}'s box became empty ({i} {what} {j} "
                f"contradicts the boxes and the map); robot flagged")


#: The name used before fault recovery (visloc 0.1): every event is one.
Inconsistency = Event
