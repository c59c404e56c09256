"""The MRCLAM reader: exact values of a dataset-format fixture, the errors, the real run."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mrclam_fixture import write_fixture

from visloc.logs.mrclam import MrclamError, read_mrclam

ROOT = Path(__file__).resolve().parents[1]
MRCLAM7 = ROOT / ".." / "shared" / "data" / "mrclam7"
needs_mrclam7 = pytest.mark.skipif(not (MRCLAM7 / "Barcodes.dat").exists(),
                                   reason="../shared/data/mrclam7 not present")


def test_fixture_values_read_back_exactly(tmp_path):
    ex = write_fixture(tmp_path)
    run = read_mrclam(tmp_path)
    assert run.robots.tolist() == [1, 2] and run.n == 2
    assert np.array_equal(run.barcodes, ex["barcodes"])
    assert np.array_equal(run.landmarks, ex["landmarks"])
    for r in range(2):
        assert np.array_equal(run.odometry[r], ex["odometry"][r])
        assert np.array_equal(run.groundtruth[r], ex["groundtruth"][r])
        # barcodes 41, 32, 14 became subjects 3, 4, 2; barcode 99 (no subject) was dropped
        assert np.array_equal(run.measurements[r], ex["measurements"][r])
    assert run.unknown_barcodes.tolist() == [0, 1]
    assert run.duration == 4.0


def test_empty_measurement_file_is_no_detection(tmp_path):
    write_fixture(tmp_path)
    (tmp_path / "Robot1_Measurement.dat").write_text("# Time [s] Subject # range bearing\n")
    run = read_mrclam(tmp_path)
    assert run.measurements[0].shape == (0, 4)


def _replace_line(path: Path, number: int, text: str) -> None:
    lines = path.read_text().splitlines(keepends=True)
    lines[number - 1] = text + "\n"
    path.write_text("".join(lines))


@pytest.mark.parametrize("name, line, text, message", [
    # the fixture's files have 2 comment lines, so the first data row is line 3
    ("Robot2_Odometry.dat", 5, "1.0 0.0", "Robot2_Odometry.dat:5: expected 3 columns "
     "(time, forward velocity, angular velocity), got 2"),
    ("Robot1_Groundtruth.dat", 4, "0.25 0.055 zero 0.0", "Robot1_Groundtruth.dat:4: field y: "
     "expected a finite number, got 'zero'"),
    ("Robot1_Measurement.dat", 3, "1.0 41 nan 0.05", "Robot1_Measurement.dat:3: field range: "
     "expected a finite number, got 'nan'"),
    ("Robot1_Odometry.dat", 6, "0.9 0.2 0.0", "Robot1_Odometry.dat:6: field time: 0.9 is before "
     "the previous line's 1.0 (times must not decrease)"),
    ("Landmark_Groundtruth.dat", 4, "4.5 1 2 0 0", "Landmark_Groundtruth.dat:4: field subject: "
     "expected an integer, got 4.5"),
    ("Barcodes.dat", 4, "2 5", "Barcodes.dat:4: field barcode: 5 is already the barcode of "
     "another subject"),
])
def test_bad_line_is_named(tmp_path, name, line, text, message):
    write_fixture(tmp_path)
    _replace_line(tmp_path / name, line, text)
    with pytest.raises(MrclamError) as err:
        read_mrclam(tmp_path)
    assert str(err.value) == f"{tmp_path / name.split(':')[0]}{message[len(name):]}"


@pytest.mark.parametrize("name", ["Barcodes.dat", "Landmark_Groundtruth.dat",
                                  "Robot2_Measurement.dat", "Robot1_Groundtruth.dat"])
def test_missing_file_is_named(tmp_path, name):
    write_fixture(tmp_path)
    (tmp_path / name).unlink()
    with pytest.raises(MrclamError, match=f"^{tmp_path / name}: no such file"):
        read_mrclam(tmp_path)


def test_no_robot_and_not_a_directory(tmp_path):
    with pytest.raises(MrclamError, match="not a directory"):
        read_mrclam(tmp_path / "absent")
    write_fixture(tmp_path)
    for p in tmp_path.glob("Robot*_Odometry.dat"):
        p.unlink()
    with pytest.raises(MrclamError, match="no robot found"):
        read_mrclam(tmp_path)


def test_groundtruth_without_data_lines(tmp_path):
    write_fixture(tmp_path)
    (tmp_path / "Robot2_Groundtruth.dat").write_text("# nothing\n")
    with pytest.raises(MrclamError, match="Robot2_Groundtruth.dat: no data lines"):
        read_mrclam(tmp_path)


@needs_mrclam7
def test_mrclam7():
    run = read_mrclam(MRCLAM7)
    assert run.robots.tolist() == [1, 2, 3, 4, 5]
    assert run.landmarks.shape == (15, 5)
    assert run.landmarks[:, 0].tolist() == list(range(6, 21))
    assert 14 * 60 < run.duration < 16 * 60
    for r in range(5):
        for arr, cols in ((run.odometry[r], 3), (run.measurements[r], 4),
                          (run.groundtruth[r], 4)):
            assert arr.ndim == 2 and arr.shape[1] == cols and len(arr) > 1000
            assert np.all(np.diff(arr[:, 0]) >= 0)
        # every detection names a robot or a landmark (unknown barcodes were dropped)
        assert set(np.unique(run.measurements[r][:, 1])) <= set(range(1, 21))
    # the run's odometry rate is about 67 Hz, its groundtruth rate about 65 Hz
    assert 50 < len(run.odometry[0]) / run.duration < 80
