"""`rtvla gap MEASURED --scenario S --out DIR`: report, figure and YAML."""

from pathlib import Path

from rtvla.cli import main

FIXTURE = Path(__file__).parent / "fixtures" / "gap_example.csv"


def test_gap_cli_on_the_example(tmp_path, capsys):
    out = tmp_path / "gap"
    rc = main(["gap", str(FIXTURE), "--scenario", "lag", "--out", str(out), "--max-effects", "1"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "found: dead_time" in text  # the example hides a 15 ms dead time
    for f in ("gap.md", "gap.png", "effects.yaml", "scenario.yaml"):
        assert (out / f).is_file()
    md = (out / "gap.md").read_text()
    assert "dead_time" in md and "RMS before" in md and "not use them yet" in md
    assert "name: dead_time" in (out / "effects.yaml").read_text()


def test_gap_cli_clear_error(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("time,c0,r0\n0,1,1\n1,1,1\n2,1,1\n")
    rc = main(["gap", str(bad), "--out", str(tmp_path / "o")])
    assert rc == 2
    assert "mismatched joint count" in capsys.readouterr().err
