"""What the estimator reports: a reading that contradicts the boxes and the map."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Inconsistency"]


@dataclass(frozen=True)
class Inconsistency:
    """A box emptied by contraction at ``step`` for ``robot``, while processing ``pair``.

    The data then contradict the model (wrong map, faulty sensor, error bounds too small).
    """

    step: int
    robot: int
    pair: tuple[int, int]
    seen: bool
    #: ``"reading"`` (a pair contraction emptied the box) or ``"prior"`` (the priors did: the
    #: robot cannot be anywhere the map allows; ``pair`` is then ``(robot, robot)``).
    cause: str = "reading"

    @property
    def reason(self) -> str:
        if self.cause == "prior":
            return (f"step {self.step}: robot {self.robot}'s box became empty under the priors "
                    f"(region / free space); kept its predicted box")
        i, j = self.pair
        what = "sees" if self.seen else "does not see"
        return (f"step {self.step}: robot {self.robot}'s box became empty ({i} {what} {j} "
                f"contradicts the boxes and the map); kept its predicted box")
