"""Readers of real recordings: joint logs (CSV with or without header, parquet) and folders of frames."""

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rtvla.analysis.calibration.lag_log import estimate_lag_from_log
from rtvla.analysis.calibration.led import estimate_t_camera
from rtvla.analysis.calibration.readers import (FrameSet, load_layout, read_frames, read_joint_log, write_frames,
                                                led_layout_from_file)
from rtvla.analysis.calibration.readout import estimate_t_readout

FIX = Path(__file__).resolve().parent / "fixtures"
LOG = FIX / "sway_log.csv"
COLS = "time=t_ms,commanded=cmd_deg,reported=pos_deg"
UNITS = "time=ms,position=deg"
TRUTH = {k: float(v) for k, v in (line.split(": ") for line in (FIX / "truth.yaml").read_text().splitlines()
                                  if line and not line.startswith("#"))}


def test_fixture_log_with_header_and_units():
    log = read_joint_log(LOG, COLS, UNITS)
    assert log.t_commanded[0] == pytest.approx(1.0) and np.all(np.diff(log.t_commanded) > 0)
    assert np.ptp(log.commanded) == pytest.approx(0.6, abs=1e-3)  # +-0.3 rad, read in degrees
    assert 0.004 < np.median(np.diff(log.t_reported)) and np.max(np.diff(log.t_reported)) > 0.008  # irregular
    e = estimate_lag_from_log(log, TRUTH["frequency"], TRUTH["servo_period"])
    assert abs(e.tau.value - TRUTH["tau"]) < 2e-4
    assert abs(e.t_proprio.value - TRUTH["t_proprio"]) < 2e-4


def test_headerless_csv_tsv_and_parquet_read_the_same(tmp_path):
    ref = read_joint_log(LOG, COLS, UNITS)
    df = pd.read_csv(LOG)
    df.to_csv(tmp_path / "noheader.csv", header=False, index=False)
    df.to_csv(tmp_path / "log.tsv", sep="\t", index=False)
    df.to_parquet(tmp_path / "log.parquet")
    df.to_csv(tmp_path / "semicolons.csv", sep=";", index=False)  # as written where ',' is the decimal mark
    df.to_csv(tmp_path / "tabs.csv", sep="\t", index=False, header=False)
    (tmp_path / "bom_crlf.csv").write_bytes(b"\xef\xbb\xbf" + LOG.read_bytes().replace(b"\n", b"\r\n"))
    a = read_joint_log(tmp_path / "noheader.csv", {"time": 0, "commanded": 1, "reported": 2}, UNITS)
    b = read_joint_log(tmp_path / "log.tsv", COLS, UNITS)
    c = read_joint_log(tmp_path / "log.parquet", COLS, UNITS)
    semi = read_joint_log(tmp_path / "semicolons.csv", COLS, UNITS)
    tabs = read_joint_log(tmp_path / "tabs.csv", {"time": 0, "commanded": 1, "reported": 2}, UNITS)
    bom = read_joint_log(tmp_path / "bom_crlf.csv", COLS, UNITS)  # a spreadsheet's export
    (tmp_path / "decimal_comma.csv").write_text(  # 1000,5;0,25: semicolons, and commas as decimal marks
        (tmp_path / "semicolons.csv").read_text().replace(".", ","))
    comma = read_joint_log(tmp_path / "decimal_comma.csv", COLS, UNITS)
    for x in (a, b, c, semi, tabs, bom, comma):
        np.testing.assert_allclose(x.t_reported, ref.t_reported)
        np.testing.assert_allclose(x.reported, ref.reported)
        np.testing.assert_allclose(x.commanded, ref.commanded)
    # seconds and radians, a separate reading stamp column
    d = pd.DataFrame({"t": df.t_ms / 1e3, "y": np.deg2rad(df.cmd_deg), "q": np.deg2rad(df.pos_deg),
                      "qs": df.t_ms / 1e3})
    d.to_csv(tmp_path / "si.csv", index=False)
    e = read_joint_log(tmp_path / "si.csv", "time=t,commanded=y,reported=q,reported_stamp=qs")
    np.testing.assert_allclose(e.reported, ref.reported, atol=1e-12)


def _bad(tmp_path, text, name="bad.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("text,columns,units,message", [
    ("t,cmd,pos\n0,0,0\n1,1,1\n2,2,2\n", "time=t,commanded=command,reported=pos", None,
     "column 'command' \\(commanded\\) not found; the columns are t, cmd, pos"),
    ("t,cmd,pos\n0,0,0\n1,x1,1\n2,2,2\n3,3,3\n", "time=t,commanded=cmd,reported=pos", None,
     "column 'cmd' \\(commanded\\) has a value that is not a number at row 1: 'x1'"),
    ("t,cmd,pos\n0,0,0\n2,1,1\n1,2,2\n3,3,3\n", "time=t,commanded=cmd,reported=pos", None,
     "does not increase for commanded: row 2 \\(1.0\\) follows row 1 \\(2.0\\)"),  # plain numbers
    ("t,cmd,pos\n0,0,0\n,1,1\n2,2,2\n3,3,3\n", "time=t,commanded=cmd,reported=pos", None,
     "column 't' \\(time\\) is empty at row 1"),
    ("t,cmd,pos\n0,0,0\n1,1,1\n2,2,2\n", "time=t,reported=pos", None,
     "does not say which column holds commanded"),
    ("t,cmd,pos\n0,0,0\n1,1,1\n2,2,2\n", "time=t,commanded=cmd,reported=pos,speed=v", None,
     "unknown column roles \\['speed'\\]"),
    ("t,cmd,pos\n0,0,0\n1,1,1\n2,2,2\n", "time=t,commanded=cmd,reported=pos", "time=min",
     "unknown time unit 'min'"),
    ("0,0,0\n1,1,1\n2,2,2\n", "time=t,commanded=cmd,reported=pos", None,
     "has no header line, so columns must be given by 0-based index"),
    ("0,0,0\n1,1,1\n2,2,2\n", "time=0,commanded=1,reported=5", None,
     "column 5 \\(reported\\) does not exist; the file has 3 columns"),
    ("t,cmd,pos\n0,0,\n1,1,\n2,2,2\n", "time=t,commanded=cmd,reported=pos", None,
     "column 'pos' \\(reported\\) has only 1 samples"),
])
def test_malformed_logs_say_exactly_what_is_wrong(tmp_path, text, columns, units, message):
    with pytest.raises(ValueError, match=message):
        read_joint_log(_bad(tmp_path, text), columns, units)


def test_missing_or_unknown_files(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        read_joint_log(tmp_path / "nope.csv", COLS)
    with pytest.raises(ValueError, match="unknown format '.xlsx'"):
        read_joint_log(_bad(tmp_path, "x", "log.xlsx"), COLS)
    with pytest.raises(ValueError, match="joint log '.*' is a folder, not a file"):
        read_joint_log(tmp_path, COLS)
    with pytest.raises(ValueError, match="frames folder '.*sway_log.csv' is a file, not a folder"):
        read_frames(LOG)
    with pytest.raises(ValueError, match="layout file '.*' is a folder, not a file"):
        load_layout(tmp_path)


@pytest.mark.parametrize("name, data, parser_says", [
    ("ragged.csv", b"t_ms,cmd_deg,pos_deg\n1,2,3\n4,5,6,7,8\n", "Expected 3 fields in line 3, saw 5"),
    ("empty.csv", b"", "No columns to parse from file"),
    ("latin1.csv", b"t_ms,cmd_deg,pos_deg\n1,2,\xff\xfe3\n", "can't decode byte 0xff"),
    ("junk.parquet", b"junk", "Parquet"),
])
def test_a_file_the_parser_cannot_read_is_named_with_the_parsers_words(tmp_path, name, data, parser_says):
    # Before, the parser's raw message reached the user without the file's name.
    path = tmp_path / name
    path.write_bytes(data)
    with pytest.raises(ValueError) as e:
        read_joint_log(path, COLS, UNITS)
    assert str(e.value).startswith(f"joint log {str(path)!r}: not a readable table: "), e.value
    assert parser_says in str(e.value)


def test_frames_folder_fixture():
    fs = read_frames(FIX / "led_frames")
    assert fs.images.dtype == np.uint8 and fs.images.ndim == 3 and len(fs) == 60
    layout, boxes = led_layout_from_file(load_layout(FIX / "led_frames" / "layout.yaml"))
    assert boxes is None
    assert abs(estimate_t_camera(fs.images, fs.stamps, layout).value - TRUTH["led_t_camera"]) < 2e-4
    assert abs(estimate_t_readout(fs.stamps, fs.t_available).value - TRUTH["led_t_readout"]) < 3e-4
    rgb = read_frames(FIX / "sway_frames")
    assert rgb.images.shape[1:] == (13, 200, 3) and rgb.t_available is not None


def test_frames_roundtrip_npy_and_ms_stamps(tmp_path):
    rng = np.random.default_rng(0)
    fs = FrameSet(rng.integers(0, 255, (5, 4, 6), dtype=np.uint8), np.arange(5) * 0.01 + 1.0)
    write_frames(tmp_path / "f", fs, fmt="npy")
    back = read_frames(tmp_path / "f")
    np.testing.assert_array_equal(back.images, fs.images)
    np.testing.assert_allclose(back.stamps, fs.stamps)
    idx = pd.read_csv(tmp_path / "f" / "frames.csv")
    idx["stamp"] *= 1e3
    idx.to_csv(tmp_path / "f" / "frames.csv", index=False)
    np.testing.assert_allclose(read_frames(tmp_path / "f", stamp_unit="ms").stamps, fs.stamps)


def test_bad_frames_folders(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        read_frames(tmp_path / "nope")
    d = tmp_path / "f"
    shutil.copytree(FIX / "led_frames", d)
    (d / "frames.csv").rename(d / "index.csv")
    with pytest.raises(ValueError, match="has no frames.csv"):
        read_frames(d)
    idx = pd.read_csv(d / "index.csv")
    idx.loc[7, "stamp"] = idx.loc[5, "stamp"]
    idx.to_csv(d / "frames.csv", index=False)
    with pytest.raises(ValueError, match="stamps do not increase: row 7"):
        read_frames(d)
    idx = pd.read_csv(d / "index.csv")
    idx.loc[3, "file"] = "missing.png"
    idx.to_csv(d / "frames.csv", index=False)
    with pytest.raises(ValueError, match="1 listed image files do not exist, e.g. \\['missing.png'\\]"):
        read_frames(d)
    idx = pd.read_csv(d / "index.csv").rename(columns={"stamp": "time"})
    idx.to_csv(d / "frames.csv", index=False)
    with pytest.raises(ValueError, match="column 'stamp' not found"):
        read_frames(d)
    idx = pd.read_csv(d / "index.csv")
    np.save(d / "odd.npy", np.zeros((3, 3), dtype=np.uint8))
    idx.loc[2, "file"] = "odd.npy"
    idx.to_csv(d / "frames.csv", index=False)
    with pytest.raises(ValueError, match="all frames must have one size"):
        read_frames(d)


def test_layout_files(tmp_path):
    f = load_layout(FIX / "sway_frames" / "layout.yaml")
    assert f.kind == "sway" and f.frequency == 0.5 and f.tip.row == 11
    (tmp_path / "l.yaml").write_text("kind: camera\n")
    with pytest.raises(ValueError, match="'kind' must be 'led' or 'sway'"):
        load_layout(tmp_path / "l.yaml")
    (tmp_path / "l.yaml").write_text("kind: led\nn_bitz: 3\n")
    with pytest.raises(ValueError, match="n_bitz"):
        load_layout(tmp_path / "l.yaml")


def test_header_line_that_is_data_or_names_columns_alike(tmp_path):
    with pytest.raises(ValueError, match="first line is all numbers, i.e. data"):
        read_joint_log(_bad(tmp_path, "0,0,0\n1,1,1\n2,2,2\n3,3,3\n"), "time=0,commanded=1,reported=2", header=True)
    with pytest.raises(ValueError, match="names several columns alike: 'pos'"):
        read_joint_log(_bad(tmp_path, "t,pos,pos\n0,0,0\n1,1,1\n2,2,2\n"), "time=t,commanded=pos,reported=pos")


def test_unreadable_images_and_empty_index_or_layout_files_are_named(tmp_path):
    d = tmp_path / "f"
    shutil.copytree(FIX / "led_frames", d)
    (d / "frame_00004.png").write_text("not a picture\n")  # before: PIL.UnidentifiedImageError
    with pytest.raises(ValueError, match="frame_00004.png' is not a readable image"):
        read_frames(d)
    (d / "frame_00004.png").write_bytes((FIX / "led_frames" / "frame_00004.png").read_bytes())
    (d / "frame_00005.npy").write_text("junk")
    pd.read_csv(FIX / "led_frames" / "frames.csv").replace("frame_00005.png", "frame_00005.npy").to_csv(
        d / "frames.csv", index=False)
    with pytest.raises(ValueError, match="frame_00005.npy' is not a readable image"):
        read_frames(d)
    (d / "frames.csv").write_text("")  # before: "No columns to parse from file", no file named
    with pytest.raises(ValueError, match="frames.csv: the file is empty"):
        read_frames(d)
    for text in ("", "\n", "# only a comment\n"):  # before: TypeError from pydrake's yaml_load
        (tmp_path / "layout.yaml").write_text(text)
        with pytest.raises(ValueError, match="layout file '.*layout.yaml' is empty"):
            load_layout(tmp_path / "layout.yaml")
    (tmp_path / "layout.yaml").write_text("kind: [\n")
    with pytest.raises(ValueError, match="layout.yaml': not valid YAML"):
        load_layout(tmp_path / "layout.yaml")
