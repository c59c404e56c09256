"""Sweeps (``visloc table``): executors agree, kill + resume, the report, bad arguments."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from visloc.cli import main
from visloc.errors import UserError
from visloc.experiments.sweep import (
    EXTRA_KEYS,
    RUN_KEYS,
    RUNS_FILE,
    TIMING_KEYS,
    Grid,
    SweepWarning,
    load_records,
    record_key,
    run_grid,
)
from visloc.experiments.table import (
    METRICS,
    PAPER_BASELINE,
    PAPER_MIN_TEAM,
    PAPER_ROBOTS,
    PAPER_TABLE,
    make_table,
    paper_success,
)

TINY = dict(envs=["E1", "E3"], robots=[2, 3], seeds=2, steps=5)
N_TINY = 2 * 2 * 2 + 2 * 2  # grid + one baseline per env and seed
SRC = str(Path(__file__).resolve().parents[1] / "src")


def _strip(rec: dict) -> dict:
    return {k: v for k, v in rec.items() if k not in TIMING_KEYS}


def _by_key(records: list[dict]) -> dict:
    return {record_key(r): _strip(r) for r in records}


def _lines(path: Path) -> list[str]:
    return path.read_text().splitlines()


# ----------------------------------------------------------------------------- executors


def test_tiny_grid_records_and_files(tmp_path):
    records = run_grid(Grid(**TINY), out=tmp_path, jobs=1)
    assert len(records) == N_TINY
    assert len({record_key(r) for r in records}) == N_TINY
    for r in records:
        assert set(RUN_KEYS) <= set(r) and list(r)[-len(EXTRA_KEYS):] == list(EXTRA_KEYS)
        assert r["containment"] == 1.0
        w = np.load(tmp_path / "widths" / f"{r['run_id']}.npy")
        assert w.shape == (6, 2)
        assert w[-1].tolist() == pytest.approx([r["final_width_x_cm"], r["final_width_y_cm"]])
    base = [r for r in records if r["baseline"]]
    assert len(base) == 4 and {r["mode"] for r in base} == {"odometry"}
    assert {r["robots"] for r in base} == {2}  # the smallest team of the grid
    assert len(_lines(tmp_path / RUNS_FILE)) == N_TINY
    # a rerun does nothing and returns the same records
    again = run_grid(Grid(**TINY), out=tmp_path, jobs=1)
    assert again == records
    assert len(_lines(tmp_path / RUNS_FILE)) == N_TINY


def test_serial_processes_and_dask_agree(tmp_path):
    serial = run_grid(Grid(**TINY), out=tmp_path / "serial", jobs=1)
    pool = run_grid(Grid(**TINY), out=tmp_path / "pool", jobs=2)
    assert _by_key(pool) == _by_key(serial)
    outs = ["serial", "pool"]
    try:
        import distributed  # noqa: F401
    except ImportError:
        distributed = None
    if distributed is not None:
        dask = run_grid(Grid(**TINY), out=tmp_path / "dask", jobs=2, scheduler="local")
        assert _by_key(dask) == _by_key(serial)
        outs.append("dask")
    # the files too: same records (up to order and timing), same widths
    ref = _by_key(load_records(tmp_path / "serial"))
    for name in outs[1:]:
        assert _by_key(load_records(tmp_path / name)) == ref
        for r in serial:
            a = np.load(tmp_path / "serial" / "widths" / f"{r['run_id']}.npy")
            b = np.load(tmp_path / name / "widths" / f"{r['run_id']}.npy")
            assert np.array_equal(a, b)
    if distributed is None:
        pytest.skip("distributed not installed: Dask executor not compared")


def test_dask_with_an_existing_client(tmp_path):
    distributed = pytest.importorskip("distributed")
    grid = Grid(envs=["E3"], robots=[3], seeds=2, steps=4)
    ref = run_grid(grid, jobs=1)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        got = run_grid(grid, out=tmp_path, scheduler=client)
    assert _by_key(got) == _by_key(ref)


# ----------------------------------------------------------------------------- resume

SLOW_CLI = (
    "import sys, time\n"
    "import visloc.experiments.sweep as s\n"
    "f = s.execute_run\n"
    "def slow(*a):\n"
    "    time.sleep(0.4)\n"
    "    return f(*a)\n"
    "s.execute_run = slow\n"
    "from visloc.cli import main\n"
    "sys.exit(main(sys.argv[1:]))\n"
)


def test_kill_then_resume(tmp_path):
    out = tmp_path / "sweep"
    args = ["table", "--envs", "E1,E3", "--robots", "2,3", "--seeds", "2", "--steps", "5",
            "--estimators", "default", "--jobs", "1", "--no-plots", "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen([sys.executable, "-c", SLOW_CLI, *args], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    runs = out / RUNS_FILE
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if runs.exists() and runs.read_bytes().count(b"\n") >= 2:
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    before = _lines(runs)
    assert 2 <= len(before) < N_TINY, "the sweep should have been killed halfway"
    assert main(args) == 0  # resume in-process (normal speed)
    after = _lines(runs)
    assert after[:len(before)] == before  # earlier lines unchanged
    assert len(after) == N_TINY  # nothing redone, nothing duplicated
    recs = [json.loads(line) for line in after]
    assert len({record_key(r) for r in recs}) == N_TINY
    assert {r["run_id"] for r in recs} == {r["run_id"] for r in
                                          run_grid(Grid(**TINY), out=out, jobs=1)}
    assert (out / "table.md").exists()


def test_truncated_last_line_is_tolerated(tmp_path, capsys):
    run_grid(Grid(**TINY), out=tmp_path, jobs=1)
    runs = tmp_path / RUNS_FILE
    data = runs.read_bytes()
    lines = data.splitlines(keepends=True)
    cut = b"".join(lines[:-1]) + lines[-1][:40]  # killed while writing the last record
    runs.write_bytes(cut)
    lost = json.loads(lines[-1])
    with pytest.warns(SweepWarning, match="line 12 is cut off"):
        assert len(load_records(tmp_path)) == N_TINY - 1
    assert main(["table", *_cli(TINY), "--jobs", "1", "--no-plots", "--out",
                 str(tmp_path)]) == 0
    assert "line 12 is cut off" in capsys.readouterr().err
    after = runs.read_bytes()
    assert after.startswith(cut + b"\n")  # the fragment is kept, isolated on its own line
    with pytest.warns(SweepWarning):
        recs = load_records(tmp_path)
    assert len(recs) == N_TINY and len({record_key(r) for r in recs}) == N_TINY
    assert _strip(recs[-1]) == _strip(lost)  # the cut run was redone, once


def test_other_settings_are_kept_but_not_used(tmp_path):
    run_grid(Grid(envs=["E3"], robots=[2], seeds=1, steps=4), out=tmp_path, jobs=1)
    first = _lines(tmp_path / RUNS_FILE)
    recs = run_grid(Grid(envs=["E3"], robots=[2], seeds=1, steps=6), out=tmp_path, jobs=1)
    assert {r["steps"] for r in recs} == {6}
    lines = _lines(tmp_path / RUNS_FILE)
    assert lines[:2] == first and len(lines) == 4
    # also a record written by ``visloc run --json`` appended by hand counts as a run
    assert main(["run", "--env", "E3", "--robots", "3", "--steps", "4", "--seed", "0",
                 "--json", str(tmp_path / "r.json")]) == 0
    with open(tmp_path / RUNS_FILE, "a") as f:
        f.write(json.dumps(json.loads((tmp_path / "r.json").read_text())) + "\n")
    recs = run_grid(Grid(envs=["E3"], robots=[3], seeds=1, steps=4, baseline=False),
                    out=tmp_path, jobs=1)
    assert len(recs) == 1 and len(_lines(tmp_path / RUNS_FILE)) == 5


# ----------------------------------------------------------------------------- report


def _cli(grid: dict) -> list[str]:
    return ["--envs", ",".join(grid["envs"]), "--robots", ",".join(map(str, grid["robots"])),
            "--seeds", str(grid["seeds"]), "--steps", str(grid["steps"]),
            "--estimators", "default"]


def test_cli_writes_table_csv_and_plots(tmp_path, capsys):
    out = tmp_path / "t"
    assert main(["table", *_cli(TINY), "--jobs", "2", "--out", str(out)]) == 0
    line = capsys.readouterr().out.strip()
    assert line.count("\n") == 0 and "12 runs" in line and "table.md" in line
    md = (out / "table.md").read_text()
    for env in ("E1", "E3"):
        for _, _, label in METRICS:
            row = next(r for r in md.splitlines() if r.startswith(f"| {env} {label} |"))
            assert row.count("|") == 2 + 2 and row.count(" / ") == 2  # 2 team sizes
        assert f"| {env} | 2 | {PAPER_MIN_TEAM[env]} |" in md  # minimal team, paper's
    assert "/ 588" in md and "/ 1084" in md  # baseline beside the paper's
    csv = (out / "table.csv").read_text().splitlines()
    assert len(csv) == 1 + 4 + 2
    for png in ("widths_vs_robots_default.png", "widths_over_time_default.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _paper_records(seeds: int = 2) -> list[dict]:
    """Records carrying the paper's numbers (seed s off by +-s cm), and baselines."""
    recs = []
    for env, table in PAPER_TABLE.items():
        for i, n in enumerate(PAPER_ROBOTS):
            for s in range(seeds):
                d = (-1) ** s * s
                r = {"env": env, "robots": n, "steps": 1500, "seed": s, "mode": "fixpoint",
                     "iteration_ms": table["iter_ms"][i], "containment": 1.0,
                     "empty_boxes": 0, "version": "0"}
                for m, key, _ in METRICS[:4]:
                    r[key] = table[m][i] + d
                recs.append(r)
        for s in range(seeds):
            recs.append({"env": env, "robots": 4, "steps": 1500, "seed": s, "mode": "odometry",
                         "avg_width_x_cm": 588, "avg_width_y_cm": 595,
                         "final_width_x_cm": 1075, "final_width_y_cm": 1084,
                         "iteration_ms": 0.1, "containment": 1.0, "empty_boxes": 0})
    return recs


def test_success_rule_reproduces_the_papers_minimal_teams():
    for env, n_min in PAPER_MIN_TEAM.items():
        ok = [n for n in PAPER_ROBOTS if paper_success(env, n)]
        assert ok[0] == n_min
    table = make_table(_paper_records(seeds=1))
    assert {e: table.minimal_team(e) for e in PAPER_TABLE} == PAPER_MIN_TEAM


def test_markdown_has_every_cell_beside_the_paper():
    table = make_table(_paper_records())
    md = table.to_markdown()
    assert "| | 4 robots | 8 robots | 12 robots | 16 robots | 20 robots | 24 robots |" in md
    for env, vals in PAPER_TABLE.items():
        for m, _, label in METRICS:
            row = next(r for r in md.splitlines() if r.startswith(f"| {env} {label} |"))
            cells = row.split("|")[2:-1]
            assert len(cells) == 6
            for cell, p in zip(cells, vals[m], strict=True):
                assert cell.strip().endswith(f"/ {p:.0f}")
                assert "**" in cell  # visloc's number is there
        assert f"| {env} success |" in md
        assert f"| {env} | {PAPER_MIN_TEAM[env]} | {PAPER_MIN_TEAM[env]} |" in md
    e1_8 = next(r for r in md.splitlines() if r.startswith("| E1 avg w(x1) |")).split("|")[3]
    assert e1_8.strip() == "**310** (309–310) / 310"
    for v in PAPER_BASELINE.values():
        assert f"/ {v:.0f}" in md
    c = table.cell("E2", 16)
    assert c.success and c.paper_success and c.seeds_success == 2
    assert c.stats["final_x"].mean == pytest.approx(107 - 0.5)
    rows = table.to_csv().splitlines()
    assert len(rows) == 1 + 18 + 3
    assert rows[0].startswith("kind,env,robots,seeds,steps,mode,errors,avg_x_mean")


def test_make_table_refuses_mixed_settings():
    recs = _paper_records(1)
    recs[0] = {**recs[0], "steps": 100}
    with pytest.raises(ValueError, match="mix steps"):
        make_table(recs)


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("argv, needle", [
    (["--robots", "4,x"], "--robots 4,x: 'x' is not an integer"),
    (["--robots", "1"], "--robots 1: 1 is too small"),
    (["--robots", ","], "--robots"),
    (["--seeds", "0"], "--seeds 0: must be >= 1"),
    (["--seeds", "two"], "--seeds two: not an integer"),
    (["--steps", "-3"], "--steps -3: must be >= 1"),
    (["--envs", "E1,E9"], "--envs: unknown environment 'E9'"),
    (["--jobs", "0"], "--jobs 0: must be >= 1"),
])
def test_bad_arguments_are_one_clear_line(tmp_path, capsys, argv, needle):
    assert main(["table", "--out", str(tmp_path / "o"), *argv]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err
    assert err.count("\n") == 1 and err.startswith("visloc table: error: ")


def test_out_is_a_file(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["table", *_cli(TINY), "--out", str(f)]) == 2
    err = capsys.readouterr().err
    assert f"--out {f}: exists and is not a directory" in err and "Traceback" not in err


def test_api_grid_validation_names_the_field():
    for kwargs, needle in [({"robots": [1]}, "robots"), ({"seeds": 0}, "seeds"),
                           ({"steps": -3}, "steps"), ({"mode": "x"}, "mode"),
                           ({"envs": []}, "envs")]:
        with pytest.raises(UserError, match=needle):
            Grid(**kwargs)
    with pytest.raises(UserError, match="envs: unknown environment"):
        Grid(envs=["nope"]).resolve()
    with pytest.raises(UserError, match="--jobs"):
        run_grid(Grid(**TINY), jobs=0)


def test_python_dash_m_visloc():
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
    p = subprocess.run([sys.executable, "-m", "visloc", "table", "--help"], env=env,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and "--scheduler" in p.stdout
