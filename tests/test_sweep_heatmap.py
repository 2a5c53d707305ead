"""The sweep's heat maps: cells taken over the other axes, viridis, orientation, the spec key."""

from __future__ import annotations

import math

import numpy as np
import pyarrow as pa
import pytest

from studies.sweep_heatmap import (
    NOT_SETTLED_RGB,
    cell_label,
    cell_rgb,
    heat_maps,
    heatmap_columns,
    log_heat_map,
    scale_s,
    viridis,
)
from studies.sweep_spec import SweepSpecError, spec_from_dict

NAN = math.nan


def table() -> pa.Table:
    """Two controllers, a 2 x 2 grid (a in {1, 2}, b in {10, 20}), two runs per cell (vehicle)."""
    rows = []
    settle = {  # (controller, a, b): settle times of the two runs
        ("qv", 1.0, 10.0): (5.0, 7.0), ("qv", 2.0, 10.0): (3.0, 4.0),
        ("qv", 1.0, 20.0): (9.0, NAN), ("qv", 2.0, 20.0): (6.0, 2.0),
        ("cl", 1.0, 10.0): (NAN, NAN), ("cl", 2.0, 10.0): (8.0, 1.0),
        ("cl", 1.0, 20.0): (4.0, 4.5), ("cl", 2.0, 20.0): (12.0, 11.0),
    }
    for (c, a, b), times in settle.items():
        for v, t in zip(("ropos", "xx-auv"), times, strict=True):
            rows.append({"controller": c, "vehicle": v, "a": a, "b": b, "settle_time_s": t})
    return pa.Table.from_pylist(rows)


def test_each_cell_is_the_worst_over_the_other_axes_or_the_share_that_settles() -> None:
    cl, qv = heat_maps(table(), "a", "b")
    assert cl.title.startswith("CL") and qv.title.startswith("QV")
    np.testing.assert_array_equal(qv.x_values, [1.0, 2.0])
    np.testing.assert_array_equal(qv.y_values, [10.0, 20.0])
    # rows: b = 10, 20; columns: a = 1, 2
    np.testing.assert_array_equal(qv.worst_settle_s, [[7.0, 4.0], [NAN, 6.0]])
    np.testing.assert_array_equal(qv.settled_share, [[1.0, 1.0], [0.5, 1.0]])
    np.testing.assert_array_equal(cl.worst_settle_s, [[NAN, 8.0], [4.5, 12.0]])
    np.testing.assert_array_equal(cl.settled_share, [[0.0, 1.0], [1.0, 1.0]])
    assert scale_s([cl, qv]) == (4.0, 12.0)  # one scale for both maps
    assert scale_s([]) == (0.0, 1.0)


def test_viridis_passes_through_its_anchors_and_clips() -> None:
    got = viridis(np.array([0.0, 0.5, 1.0, -3.0, 7.0, NAN]))
    np.testing.assert_array_equal(got, [[0x44, 0x01, 0x54], [0x21, 0x91, 0x8C],
                                        [0xFD, 0xE7, 0x25], [0x44, 0x01, 0x54],
                                        [0xFD, 0xE7, 0x25], [0x44, 0x01, 0x54]])
    # halfway between the first two anchors: their mean, rounded
    np.testing.assert_array_equal(viridis(np.array([0.125])),
                                  [[round((0x44 + 0x3B) / 2), round((0x01 + 0x52) / 2),
                                    round((0x54 + 0x8B) / 2)]])


def test_the_image_has_the_largest_y_on_top_and_unsettled_cells_grey() -> None:
    _, qv = heat_maps(table(), "a", "b")
    rgb = cell_rgb(qv, 4.0, 12.0)
    assert rgb.shape == (2, 2, 3) and rgb.dtype == np.uint8
    assert tuple(rgb[0, 0]) == NOT_SETTLED_RGB  # b = 20 (top), a = 1: one run never settles
    np.testing.assert_array_equal(rgb[1, 1], viridis(np.array([0.0]))[0])  # 4 s: the fastest
    np.testing.assert_array_equal(rgb[0, 1], viridis(np.array([0.25]))[0])  # 6 s
    assert cell_label(7.0, 1.0) == "7 s" and cell_label(NAN, 0.5) == "50 %"
    assert cell_label(NAN, NAN) == ""


def test_labels_and_ticks_sit_on_their_cells() -> None:
    logged: dict[str, object] = {}

    class Rec:
        def log(self, path: str, archetype: object, static: bool = False) -> None:
            assert static
            logged[path] = archetype

    _, qv = heat_maps(table(), "a", "b")
    log_heat_map(Rec(), "hm", qv, 4.0, 12.0)
    assert set(logged) == {"hm/cells", "hm/labels", "hm/ticks"}
    labels = logged["hm/labels"]
    texts = [str(t) for t in labels.labels.as_arrow_array().to_pylist()]
    centres = labels.positions.as_arrow_array().to_pylist()
    by_text = dict(zip(texts, centres, strict=True))
    assert by_text["50 %"] == pytest.approx([0.5, 0.5])  # a = 1 (left), b = 20 (top row)
    assert by_text["4 s"] == pytest.approx([1.5, 1.5])  # a = 2, b = 10 (bottom row)


def test_too_many_values_for_a_grid_is_refused_naming_the_axes() -> None:
    rows = [{"controller": "qv", "a": float(i), "b": 1.0, "settle_time_s": 1.0}
            for i in range(30)]
    with pytest.raises(ValueError, match="heat map a x b: 30 x 1"):
        heat_maps(pa.Table.from_pylist(rows), "a", "b")


def spec(report: dict) -> dict:
    return {"sweep": {"name": "t", "samples": 2}, "axes": {"controller": ["qv", "cl"],
                                             "speed_scale": [1.0, 2.0],
                                             "kv": [1.0, 2.0],
                                             "gm_tau_s": {"uniform": [10.0, 20.0]}},
            "report": report}


def test_the_spec_names_the_heat_maps_axes_or_leaves_the_default() -> None:
    assert spec_from_dict(spec({}), "s.toml").heatmap == ()
    assert spec_from_dict(spec({"heatmap": ["kv", "speed_scale"]})).heatmap == (
        "gain_kv_x", "speed_scale")
    assert heatmap_columns((), ["x", "y", "z"]) == ("x", "y")
    assert heatmap_columns((), ["x"]) is None
    assert heatmap_columns(("y", "z"), ["x", "y", "z"]) == ("y", "z")


@pytest.mark.parametrize("bad", [["speed_scale"], ["speed_scale", "speed_scale"],
                                 ["controller", "speed_scale"], ["gm_tau_s", "speed_scale"],
                                 ["speed_scale", "nope"], "speed_scale"])
def test_a_heatmap_that_is_not_two_numeric_grid_axes_is_refused(bad: object) -> None:
    data = spec({"heatmap": bad})
    with pytest.raises(SweepSpecError, match=r"s\.toml: report\.heatmap must name two "
                                             r"different numeric grid axes"):
        spec_from_dict(data, "s.toml")
