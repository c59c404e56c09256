"""The update modes' names: ``"sweeps"`` and ``"paper"``, and ``"fixpoint"``, the former name
of ``"sweeps"``, still accepted by the API, the command line and recorded settings."""

from __future__ import annotations

import pytest

from visloc.estimate.config import Estimator, estimator_name
from visloc.estimate.names import MODE_ALIASES, MODES, mode_name


def test_modes_and_their_former_names():
    assert MODES == ("sweeps", "paper")
    assert MODE_ALIASES == {"fixpoint": "sweeps"}
    assert [mode_name(m) for m in ("sweeps", "paper", "fixpoint")] == ["sweeps", "paper",
                                                                       "sweeps"]
    with pytest.raises(ValueError, match=r"mode: expected one of .* got 'joint'"):
        mode_name("joint")


def test_estimator_stores_the_mode_by_its_name():
    assert Estimator().mode == "sweeps"
    assert Estimator(mode="fixpoint") == Estimator()
    assert Estimator(mode="fixpoint").to_dict()["mode"] == "sweeps"
    with pytest.raises(ValueError, match="mode: expected one of"):
        Estimator(mode="joint")


def test_recorded_settings_with_the_former_name_still_name_their_estimator():
    old = {**Estimator().to_dict(), "mode": "fixpoint"}
    assert estimator_name(old) == "default"
    # the paper's settings with the sweeps: visloc 0.1's estimator
    no_prior = {**Estimator.paper().to_dict(), "mode": "fixpoint"}
    assert estimator_name(no_prior) == estimator_name(Estimator(priors="none").to_dict())
    assert estimator_name(no_prior) not in (None, "default", "paper")
    assert estimator_name({**old, "mode": "joint"}) is None


@pytest.mark.parametrize("value, want", [("sweeps", "sweeps"), ("fixpoint", "sweeps"),
                                         ("paper", "paper")])
def test_command_line_mode(value, want):
    from visloc.cli import build_parser

    args = build_parser().parse_args(["run", "--mode", value])
    assert args.mode == want
    assert build_parser().parse_args(["run"]).mode == "sweeps"


def test_command_line_rejects_an_unknown_mode(capsys):
    from visloc.cli import build_parser

    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["run", "--mode", "joint"])
    assert exc.value.code == 2
    assert "invalid choice: 'joint'" in capsys.readouterr().err


def test_kernel_groups_of_the_former_name():
    from visloc.core.warmup import groups_for

    assert groups_for("fixpoint", 1) == groups_for("sweeps", 1) == ["model", "sweeps",
                                                                    "priors", "relaxed"]


def test_team_accepts_the_former_name():
    import numpy as np

    from visloc.estimate.team import Team

    boxes = np.array([[[0.0, 1.0], [0.0, 1.0]], [[3.0, 4.0], [0.0, 1.0]]])
    segs = np.zeros((0, 2, 2))
    assert Team(boxes, segs, segs, mode="fixpoint").mode == "sweeps"
    with pytest.raises(ValueError, match="mode: expected one of"):
        Team(boxes, segs, segs, mode="joint")
