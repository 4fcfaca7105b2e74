"""Figures in PNG, PDF or SVG: ``fwat-des run --format``, ``fwat-des sweep --format``,
``Result.save(format=...)``; each file written readable and listed in the manifest (which
``--overwrite`` relies on), a bad value refused with exit 2 before anything is written."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import pytest

import fwat_des
from fwat_des.cli import main
from fwat_des.output.manifest import MANIFEST, parse_formats

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

SCENARIO = """\
name = "formats"
seed = 2
[time]
tf = 0.5
[agents]
n = 3
x0 = { uniform = [0.0, 1.0] }
[protocol]
law = "fwat"
eta = 3.0
[sampling]
period = 5e-3
[topology.graphs]
G1 = { edges = [[0, 1], [1, 2]] }
G2 = { edges = [[0, 2], [1, 2]] }
[topology]
cycle = { period = 0.2, order = ["G1", "G2"] }
"""


def assert_readable(path):
    """The file is what its extension says: a PNG signature, a PDF header, SVG as XML."""
    data = path.read_bytes()
    ext = path.suffix
    if ext == ".png":
        assert data.startswith(PNG_SIGNATURE), path
    elif ext == ".pdf":
        assert data.startswith(b"%PDF-"), path
        assert b"%%EOF" in data[-1024:], path  # written to the end
    elif ext == ".svg":
        root = ET.fromstring(data)
        assert root.tag == "{http://www.w3.org/2000/svg}svg", path
    else:  # pragma: no cover - the test names no other
        raise AssertionError(path)


def manifest_files(directory):
    return set(json.loads((directory / MANIFEST).read_text())["files"])


@pytest.fixture
def scenario(tmp_path):
    path = tmp_path / "formats.toml"
    path.write_text(SCENARIO)
    return path


def test_run_writes_every_format_asked_and_lists_them(tmp_path, scenario, capsys):
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out), "--format", "png,pdf,svg"]) == 0
    figures = {p.name for p in out.iterdir() if p.suffix in (".png", ".pdf", ".svg")}
    assert figures == {
        f"{stem}.{ext}" for stem in ("states", "disagreement") for ext in ("png", "pdf", "svg")
    }
    for name in figures:
        assert_readable(out / name)
    listed = manifest_files(out)
    assert figures <= listed
    assert listed == {p.name for p in out.iterdir() if p.name != MANIFEST}  # exactly what is there
    assert "states.svg" in capsys.readouterr().out  # the summary names what was written

    # the overwrite policy reads the manifest: a run in SVG only replaces all of it
    assert main(["run", str(scenario), "--out", str(out), "--format", "svg", "--overwrite"]) == 0
    assert {p.suffix for p in out.iterdir() if p.name.startswith("states.")} == {".parquet", ".svg"}
    assert "states.png" not in manifest_files(out)


@pytest.mark.parametrize("fmt", ["pdf", "svg"])
def test_run_in_one_other_format_writes_no_png(tmp_path, scenario, fmt):
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out), "--format", fmt]) == 0
    assert not list(out.glob("*.png"))
    for stem in ("states", "disagreement"):
        assert_readable(out / f"{stem}.{fmt}")


def test_a_bad_format_is_bad_input_and_nothing_is_written(tmp_path, scenario, capsys):
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out), "--format", "png,jpg"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["--format: unknown format 'jpg' (known: png, pdf, svg; e.g. png,pdf)"]
    assert not out.exists()
    # with other bad input, every problem at once
    assert main(["run", str(scenario), "--out", str(out), "--format", ",", "--set", "x"]) == 2
    err = capsys.readouterr().err
    assert "--format: name at least one format" in err and "--set: expected PATH=VALUE" in err


def test_parse_formats():
    assert parse_formats("PNG, pdf,png") == ("png", "pdf")
    assert parse_formats(["svg"]) == ("svg",)
    with pytest.raises(ValueError, match="unknown formats 'jpg', 'tiff'"):
        parse_formats("jpg,tiff")


def test_result_save_writes_the_formats_asked(tmp_path, scenario):
    res = fwat_des.simulate(fwat_des.load_scenario(scenario))
    names = res.save(tmp_path / "saved", format=["pdf", "png"])
    assert {"states.pdf", "states.png", "disagreement.pdf", "disagreement.png"} <= set(names)
    for name in ("states.pdf", "disagreement.png"):
        assert_readable(tmp_path / "saved" / name)
    assert set(names) == manifest_files(tmp_path / "saved")
    with pytest.raises(ValueError, match="unknown format 'gif'"):
        res.save(tmp_path / "other", format="gif")
    assert not (tmp_path / "other").exists()


def test_sweep_writes_the_studys_figures_in_the_formats_asked(tmp_path, capsys):
    from test_sweep_summary import STUDY_WITH_NAMES, study_dir

    study = study_dir(tmp_path, STUDY_WITH_NAMES)
    out = tmp_path / "sweep"
    args = ["sweep", str(study), "--out", str(out), "--workers", "1", "--no-progress"]
    assert main([*args, "--format", "svg,pdf"]) == 0
    figures = {p.name for p in out.iterdir() if p.suffix in (".png", ".pdf", ".svg")}
    assert figures == {"lines_disagreement_at_tf.svg", "lines_disagreement_at_tf.pdf"}
    for name in figures:
        assert_readable(out / name)
    assert figures | {"summary.md", "runs.parquet", "sweep.json"} <= manifest_files(out)
    # a bad value: exit 2, before anything runs
    assert main([*args[:3], str(tmp_path / "other"), "--format", "bmp"]) == 2
    assert "--format: unknown format 'bmp'" in capsys.readouterr().err
    assert not (tmp_path / "other").exists()


def test_plot_redraws_a_run_and_a_sweep_in_the_formats_asked(tmp_path, scenario, capsys):
    from test_sweep_summary import STUDY_WITH_NAMES, study_dir

    run = tmp_path / "run"
    assert main(["run", str(scenario), "--out", str(run), "--no-figures"]) == 0
    assert main(["plot", str(run), "--format", "svg"]) == 0
    drawn = {p.name for p in run.iterdir() if p.suffix in (".png", ".pdf", ".svg")}
    assert drawn == {"states.svg", "disagreement.svg"}
    for name in drawn:
        assert_readable(run / name)
    study = study_dir(tmp_path, STUDY_WITH_NAMES)
    sweep = tmp_path / "sweep"
    assert main(["sweep", str(study), "--out", str(sweep), "--workers", "1", "--no-progress"]) == 0
    assert main(["plot", str(sweep), "--format", "pdf"]) == 0
    assert_readable(sweep / "lines_disagreement_at_tf.pdf")
    capsys.readouterr()
    # a bad format and a missing directory: both said, exit 2
    assert main(["plot", str(tmp_path / "nowhere"), "--format", "gif"]) == 2
    err = capsys.readouterr().err
    assert "--format: unknown format 'gif'" in err and "nowhere: no such directory" in err
