"""A sweep's default summary and figures read right: the table groups by every varying
axis, a lines figure is logarithmic only over more than a decade and its panels share y,
and axes are labelled in words."""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest

from fwat_des.studies.aggregate import axis_label
from fwat_des.studies.figures import plot_lines
from fwat_des.studies.summary import summary_markdown


def three_axis_runs(value_of_law: dict[str, float]) -> pd.DataFrame:
    """loss_rate × loss_model × protocol.law, 3 repeats; the metric depends on the law only."""
    rows = []
    for rate, model, law, rep in itertools.product(
        [0.0, 0.2], ["bernoulli", "gilbert_elliott"], ["fwat", "pal"], range(3)
    ):
        rows.append(
            {
                "loss_rate": rate,
                "loss_model": model,
                "protocol.law": law,
                "repeat": rep,
                "status": "ok",
                "disagreement_at_tf": value_of_law[law],
                "consensus_error_at_tf": value_of_law[law],
                "average_drift": 0.0,
                "settling_time": 1.0,
                "diverged_at": None,
            }
        )
    return pd.DataFrame(rows)


def test_the_default_summary_groups_by_every_axis():
    runs = three_axis_runs({"fwat": 1e-6, "pal": 0.5})
    axes = [
        {"name": "loss_rate", "values": [0.0, 0.2]},
        {"name": "loss_model", "values": ["bernoulli", "gilbert_elliott"]},
        {"name": "protocol.law", "values": ["fwat", "pal"]},
    ]
    text = summary_markdown(runs, {"name": "t", "axes": axes})
    rows = [line for line in text.splitlines() if line.startswith("| 0")]
    assert len(rows) == 8  # 2 × 2 × 2 groups (by two axes: 4, mixing fwat and pal)
    for line in rows:
        cells = [c.strip() for c in line.strip("|").split("|")]
        law, runs_in_group, median = cells[2], cells[3], cells[4]
        assert runs_in_group == "3"
        assert median == ("1e-06" if law == "fwat" else "0.5")  # never a mix of both


def lines_of(values: list[float], facets: int = 2):
    rows = [
        {"x": x, "f": f, "repeat": 0, "status": "ok", "settling_time": v}
        for f in range(facets)
        for x, v in zip([1.0, 2.0, 3.0], values, strict=True)
    ]
    return plot_lines(pd.DataFrame(rows), metric="settling_time", x="x", facet="f")


def test_lines_are_logarithmic_only_over_more_than_a_decade():
    narrow = lines_of([2.60, 2.66, 2.72])  # the case that showed "2.72×10⁰" ticks
    assert [ax.get_yscale() for ax in narrow.axes] == ["linear", "linear"]
    wide = lines_of([1e-3, 1e-2, 1.0])
    assert [ax.get_yscale() for ax in wide.axes] == ["log", "log"]
    left, right = narrow.axes
    assert np.allclose(left.get_ylim(), right.get_ylim())  # panels share y


def test_axes_are_labelled_in_words():
    assert axis_label("network.delay.high") == "delay high (s)"
    assert axis_label("network.loss.p") == "loss p"
    assert axis_label("protocol.guard.gain_cap") == "guard gain cap"
    assert axis_label("sampling.jitter") == "sampling jitter (s)"
    assert axis_label("loss_rate") == "mean loss rate"
    assert axis_label("loss_model") == "loss model"
    assert axis_label("my case") == "my case"  # a case axis keeps its name


STUDY_WITH_NAMES = """\
[sweep]
base = "base.toml"
repeats = 1
[sweep.grid]
"network.delay.high" = [0.0, 0.002]
"protocol.eta" = [1.0, 2.0]
[sweep.axes."network.delay.high"]
label = "largest delay"
unit = "s"
[sweep.axes."protocol.eta"]
unit = "1"
[[sweep.figures]]
kind = "lines"
metric = "disagreement_at_tf"
x = "network.delay.high"
hue = "protocol.eta"
"""


def study_dir(tmp_path, text: str):
    from test_study_errors import BASE_TOML

    (tmp_path / "base.toml").write_text(
        BASE_TOML + 'delay = { model = "uniform", low = 0.0, high = 0.001 }\n'  # in [network]
    )
    (tmp_path / "study.toml").write_text(text)
    return tmp_path / "study.toml"


def test_a_study_names_its_axes_on_the_figures(tmp_path):
    from fwat_des.studies.figures import axis_names, draw
    from fwat_des.studies.study import load_study

    study = load_study(study_dir(tmp_path, STUDY_WITH_NAMES))
    meta = study.describe()  # what sweep.json records, and figures are drawn from
    assert meta["axes"][0] | {"values": None} == {
        "name": "network.delay.high",
        "kind": "path",
        "values": None,
        "labels": [0.0, 0.002],
        "label": "largest delay",
        "unit": "s",
    }
    names = axis_names(meta)
    # the label with its unit; a unit alone keeps the default label
    assert names == {"network.delay.high": "largest delay (s)", "protocol.eta": "η (1)"}
    runs = pd.DataFrame(
        [
            {"network.delay.high": d, "protocol.eta": e, "repeat": 0, "status": "ok"}
            | {"disagreement_at_tf": 1e-3 * (1 + d) * e}
            for d in (0.0, 0.002)
            for e in (1.0, 2.0)
        ]
    )
    fig = draw(runs, meta["figures"][0], names)
    assert fig.axes[0].get_xlabel() == "largest delay (s)"
    assert fig.legends[0].get_title().get_text() == "η (1)"
    assert axis_label("network.delay.high", names) == "largest delay (s)"


def test_axis_names_that_are_not_axes_or_not_text_are_errors(tmp_path):
    import fwat_des as fd
    from fwat_des.studies.study import load_study

    text = STUDY_WITH_NAMES.replace('unit = "1"', 'unti = "1"') + (
        '[sweep.axes."network.loss.p"]\nlabel = "p"\n[sweep.axes."network.delay.high".more]\n'
    )
    text = text.replace('label = "largest delay"', "label = 3")
    with pytest.raises(fd.ScenarioError) as info:
        load_study(study_dir(tmp_path, text))
    assert info.value.errors == [  # every problem at once, in file order
        ('sweep.axes."network.delay.high".label', "must be a non-empty string"),
        ('sweep.axes."network.delay.high".more', "unknown key"),
        ('sweep.axes."protocol.eta".unti', "unknown key; did you mean 'unit'?"),
        (
            'sweep.axes."network.loss.p"',
            "not an axis of sweep.grid or sweep.cases (axes: 'network.delay.high', 'protocol.eta')",
        ),
    ]
