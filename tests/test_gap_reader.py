"""The gap workflow's multi-joint log reader (on read_joint_log): formats and clear errors."""

from pathlib import Path

import numpy as np
import pytest

from rtvla.analysis.gap.data import read_arm_log

FIXTURE = Path(__file__).parent / "fixtures" / "gap_example.csv"


def test_example_fixture_reads_in_documented_order():
    log = read_arm_log(FIXTURE, num_joints=6)
    assert log.num_joints == 6
    for j in range(6):
        assert np.all(np.diff(log.t_reported[j]) > 0)
        assert log.t_reported[j].size < log.t_commanded[j].size + 1  # dropped readings are skipped
    dt = np.diff(log.t_commanded[0])
    assert 0.003 < dt.min() and dt.max() < 0.012 and np.std(dt) > 1e-4  # ~5 ms with jitter and drops


def test_headerless_with_column_map_and_units(tmp_path):
    rows = "\n".join(f"{1000 + 5 * k + (k % 3) * 0.4:.3f},{k * 0.1:.2f},{k * 0.2:.2f},{k * 0.1:.2f},{k * 0.2:.2f}"
                     for k in range(20))
    p = tmp_path / "log.csv"
    p.write_text(rows + "\n")
    a = read_arm_log(p)  # documented order: time, cmd0, cmd1, rep0, rep1
    semi = tmp_path / "semicolons.csv"
    semi.write_text(rows.replace(",", ";") + "\n")
    s = read_arm_log(semi)
    for j in range(2):
        np.testing.assert_array_equal(s.reported[j], a.reported[j])
        np.testing.assert_array_equal(s.t_commanded[j], a.t_commanded[j])
    assert a.num_joints == 2 and a.t_commanded[0][0] == pytest.approx(1000.0)
    b = read_arm_log(p, "time=0,commanded=1..2,reported=3;4", "time=ms,position=deg")
    assert b.t_commanded[0][1] == pytest.approx(1.0054)
    assert b.reported[1][1] == pytest.approx(np.deg2rad(0.2))


def _write(tmp_path, text, name="log.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("text,columns,match", [
    ("time,c0,r0\n0,1,1\n1,1,1\n2,1,1\n", "time=time,commanded=c0,reported=r9", "r9.*not found"),
    ("time,c0,c1,r0\n0,1,1,1\n1,1,1,1\n2,1,1,1\n", "time=time,commanded=c0;c1,reported=r0", "mismatched joint count"),
    ("time,c0,r0\n0,1,1\n1,nan,1\n2,1,1\n", None,
     "NaN/inf cell .'nan'. at row 1, column 1 .0-based data rows, a header not counted"),
    ("time,c0,r0\n0,1,1\n2,1,1\n1,1,1\n", None, "does not increase"),
    ("time,c0,c1,r0\n0,1,1,1\n1,1,1,1\n", None, "2n \\+ 1 columns"),
    ("time,c0,r0\n0,1,1\n1,1,1\n2,1,1\n", "time=time,commanded=c0", "reported"),
])
def test_clear_errors(tmp_path, text, columns, match):
    with pytest.raises(ValueError, match=match):
        read_arm_log(_write(tmp_path, text), columns)


def test_wrong_file_and_joint_count(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        read_arm_log(tmp_path / "nope.csv")
    with pytest.raises(ValueError, match="unknown format"):
        read_arm_log(_write(tmp_path, "x", "log.png"), "time=0,commanded=1,reported=2")
    with pytest.raises(ValueError, match="mismatched joint count.*scenario"):
        read_arm_log(_write(tmp_path, "0,1,1\n1,1,1\n2,1,1\n"), num_joints=6)


CAMERA_FIXTURE = Path(__file__).parent / "fixtures" / "gap_camera_example.csv"


def test_camera_frames_in_documented_order_without_header():
    log = read_arm_log(CAMERA_FIXTURE, num_joints=6)
    assert log.num_joints == 6 and log.camera is not None and len(log.camera) == 6
    for j in range(6):
        assert np.all(np.diff(log.t_camera[j]) > 0)
        assert 0.025 < np.median(np.diff(log.t_camera[j])) < 0.04  # 30 fps, a few frames lost
        assert log.t_camera[j].size == log.camera[j].size < log.t_reported[j].size / 5
    # the same file, read with an explicit map, gives the same frames
    m = read_arm_log(CAMERA_FIXTURE, "time=0,commanded=1..6,reported=7..12,camera_stamp=13,camera=14..19")
    assert np.array_equal(m.camera[3], log.camera[3]) and np.array_equal(m.t_camera[0], log.t_camera[0])
    plain = read_arm_log(FIXTURE, num_joints=6)
    assert plain.camera is None


@pytest.mark.parametrize("text,columns,match", [
    ("t,c0,r0,s,k0\n0,1,1,,\n1,1,1,0.5,2\n2,1,1,,3\n", "time=t,commanded=c0,reported=r0,camera_stamp=s,camera=k0",
     "has a value at row 2 but the row has no camera_stamp"),
    ("t,c0,r0,k0\n0,1,1,1\n1,1,1,1\n2,1,1,1\n", "time=t,commanded=c0,reported=r0,camera=k0",
     "need both camera_stamp"),
    ("t,c0,r0,s,k0,k1\n0,1,1,0,1,1\n1,1,1,1,1,1\n2,1,1,2,1,1\n",
     "time=t,commanded=c0,reported=r0,camera_stamp=s,camera=k0;k1", "mismatched joint count: 1 commanded.*2 camera"),
    ("t,c0,r0,s,k0\n0,1,1,0,1\n1,1,1,2,1\n2,1,1,1,1\n", "time=t,commanded=c0,reported=r0,camera_stamp=s,camera=k0",
     "camera_stamp does not increase"),
    ("0,1,1,0,1\n1,1,1,1,x\n2,1,1,2,1\n", None, "not a number at row 1: 'x'"),
])
def test_camera_clear_errors(tmp_path, text, columns, match):
    with pytest.raises(ValueError, match=match):
        read_arm_log(_write(tmp_path, text), columns, num_joints=1 if columns is None else None)


def test_documented_order_column_count_error_names_both_layouts(tmp_path):
    with pytest.raises(ValueError, match="13 or 20 for the scenario's 6 joints, but the file has 5 columns"):
        read_arm_log(_write(tmp_path, "0,1,1,1,1\n1,1,1,1,1\n2,1,1,1,1\n"), num_joints=6)


def test_header_yes_on_a_file_without_header_is_a_clear_error(tmp_path):
    # Before, the first data row became the column names (several alike, and
    # several empty) and pandas raised a TypeError from deep inside the reader.
    with pytest.raises(ValueError, match="first line is all numbers, i.e. data, not column names.*--header no"):
        read_arm_log(CAMERA_FIXTURE, header=True, num_joints=6)
    assert read_arm_log(CAMERA_FIXTURE, header="auto", num_joints=6).camera is not None
    with pytest.raises(ValueError, match="names several columns alike: 'c0'"):
        read_arm_log(_write(tmp_path, "t,c0,c0\n0,1,1\n1,1,1\n2,1,1\n"), header=True)


def test_blank_header_names_in_documented_order_are_read_by_index(tmp_path):
    log = read_arm_log(_write(tmp_path, "time,,\n0,1,2\n1,1,2\n2,1,2\n"))
    assert log.num_joints == 1 and np.all(log.reported[0] == 2.0)


def test_a_folder_is_not_a_log():
    with pytest.raises(ValueError, match="gap log '.*fixtures' is a folder, not a file"):
        read_arm_log(FIXTURE.parent)


THIRTEEN = "\n".join(",".join(f"{k + 0.01 * c:.2f}" for c in range(13)) for k in range(5)) + "\n"


@pytest.mark.parametrize("text,columns,match", [
    # Before, each of these said "mismatched joint count: the log has 1 (or 7) joints, the scenario's arm has 6".
    ("time,c0,r0\n0,1,1\n1,1,1\n2,1,1\n", "time=time,commanded=foo,reported=bar",
     "column 'foo' \\(commanded joint 0\\) not found; the columns are time, c0, r0"),
    (THIRTEEN, "time=time,commanded=c0,reported=r0", "has no header line, so columns must be given by 0-based "
     "index, not name \\(time='time'\\)"),
    (THIRTEEN, "time=0,commanded=1..7,reported=8..14",
     "column 13 \\(reported joint 5\\) does not exist; the file has 13 columns \\(0..12\\)"),
    (THIRTEEN, "time=0,commanded=1..6,reported=7..12,camera_stamp=13,camera=14..19",
     "column 13 \\(camera_stamp\\) does not exist"),
])
def test_a_column_map_naming_missing_columns_says_which(tmp_path, text, columns, match):
    with pytest.raises(ValueError, match=match):
        read_arm_log(_write(tmp_path, text), columns, num_joints=6)


@pytest.mark.parametrize("header", ["time,c0,r0\n", "# a comment\ntime,c0,r0\n", ""])
def test_nan_and_text_cells_name_the_same_row(tmp_path, header):
    # Before, data row 9 was "row 10 (file rows, header counted)" for a NaN cell and "row 9" for text.
    rows = [f"{k},{k},{k}" for k in range(12)]
    for cell, match in (("nan", "NaN/inf cell .'nan'. at row 9, column 1 .0-based data rows, a header not counted"),
                        ("abc", "not a number at row 9: 'abc' .1 such rows; 0-based data rows, a header not counted")):
        bad = rows.copy()
        bad[9] = f"9,{cell},9"
        with pytest.raises(ValueError, match=match):
            read_arm_log(_write(tmp_path, header + "\n".join(bad) + "\n"))
