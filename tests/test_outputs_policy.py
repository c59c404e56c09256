"""The one output policy of every command (docs/cli.md, :mod:`visloc.outputs`): an existing
file is replaced only with ``--force``; a file the command reads never, even with it."""

from __future__ import annotations

import numpy as np
import pytest

from visloc.cli import main

SMALL = ["--env", "E1", "--robots", "2", "--steps", "3"]

#: (command writing ``{out}``, the file's extension); each one is run twice.
COMMANDS = [
    (["run", *SMALL, "--json", "{out}"], ".json"),
    (["plot", *SMALL, "--dpi", "20", "--out", "{out}"], ".png"),
    (["animate", *SMALL, "--dpi", "20", "--out", "{out}"], ".gif"),
    (["plot-widths", *SMALL, "--dpi", "20", "--out", "{out}"], ".png"),
    (["env", "show", "E1", "--dpi", "20", "--out", "{out}"], ".png"),
    (["env", "info", "E1", "--pairs", "5", "--json", "{out}"], ".json"),
    (["env", "export", "E1", "{out}"], ".json"),
    (["simulate", *SMALL, "--out", "{out}"], ".jsonl"),
    (["min-team", "--env", "E1", "--seeds", "1", "--max", "2", "--steps", "2", "--jobs", "1",
      "--out", "{tmp}/runs", "--json", "{out}"], ".json"),
    (["bench", "--envs", "E1", "--robots", "3", "--states", "1", "--repeat", "1", "--warmup",
      "2", "--reference-states", "1", "--json", "{out}"], ".json"),
]


@pytest.mark.parametrize(("argv", "ext"), COMMANDS, ids=lambda v: v[0] if isinstance(v, list)
                         else None)
def test_existing_file_replaced_only_with_force(argv, ext, tmp_path, capsys):
    """Issue 26: --json replaced silently in run, min-team, env info, bench (and the figures
    replaced theirs) where track, simulate and env export asked for --force."""
    out = tmp_path / f"o{ext}"
    out.write_text("mine\n")
    argv = [a.format(out=out, tmp=tmp_path) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].endswith(
        f"{out}: file exists; not overwriting it (use --force)"), err
    assert out.read_text() == "mine\n"
    assert main([*argv, "--force"]) == 0
    assert out.read_bytes() != b"mine\n"


def test_env_import_never_writes_over_its_yaml_or_image(tmp_path, capsys):
    """Issue 26: ``env import ok.yaml --out ok.yaml --force`` replaced the YAML."""
    from visloc.maps.occupancy import write_map

    img = np.full((20, 20), 254, dtype=np.uint8)
    img[5:8, 5:15] = 0
    y = write_map(tmp_path / "ok.yaml", img, resolution=0.1)
    image = tmp_path / "ok.pgm"
    assert image.exists()
    before = (y.read_bytes(), image.read_bytes())
    for target in (y, image):
        assert main(["env", "import", str(y), "--out", str(target), "--force"]) == 2
        assert capsys.readouterr().err.strip() == (
            f"visloc env: error: --out {target}: is an input of this command "
            f"({y if target == y else image}); write the output to another file")
    assert (y.read_bytes(), image.read_bytes()) == before


def test_run_and_simulate_never_write_over_the_map_file(tmp_path, capsys):
    mp = tmp_path / "map.json"
    assert main(["env", "export", "E1", str(mp)]) == 0
    before = mp.read_text()
    for argv in (["run", "--env", str(mp), "--steps", "1", "--json", str(mp), "--force"],
                 ["simulate", "--env", str(mp), "--steps", "1", "--out", str(mp), "--force"],
                 ["plot", "--env", str(mp), "--steps", "1", "--out", str(tmp_path / "map.json"),
                  "--force"]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "is an input of this command" in err or "unknown file type" in err, err
    assert mp.read_text() == before
