"""The sweep's Rerun recording: its results over the swept axes and the worst runs, with a layout.

Everything is static (a sweep has no time): on the left a text summary (the spec, the ranking of
candidates, the worst runs) above north-up maps of the worst runs' hand point (desired red,
realised blue; rerun on the batch path with logs); on the right, per numeric swept axis, bar
charts of the worst settle time, the share of runs that settle, the worst saturation fraction and
the peak surge effort (max |tau_u| over the limit), each over that axis' values (binned when there
are many), taken over all the other axes; above them, with two numeric grid axes, heat maps of the
worst settle time over both, one per controller side by side (studies.sweep_heatmap). The map
colours are those of the run recordings (wire.recording.signal_table).
"""

from __future__ import annotations

import math
import uuid
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from studies.batch import simulate_batch
from studies.scenarios import Scenario
from studies.sweep_heatmap import HeatMap, heat_maps, heatmap_columns, log_heat_map, scale_s
from studies.sweep_spec import SweepSpec, axis_column
from wire.recording.signal_table import BLUE, GREEN, ORANGE, RED

MAX_BARS = 24
CHARTS = (  # (entity name, title, colour)
    ("worst_settle_time", "worst settle time (0.05 m) [s]", BLUE),
    ("settled_percent", "runs settled (0.05 m) [%]", GREEN),
    ("worst_saturation_percent", "worst saturated steps [%]", RED),
    ("peak_effort_percent", "peak surge effort max|τ_u| / limit [%]", ORANGE),
)


def _numeric_axes(spec: SweepSpec, table: pa.Table) -> list[str]:
    out = []
    for a in spec.axes:
        col = axis_column(a.name)
        values = table.column(col).to_numpy(zero_copy_only=False)
        if values.dtype.kind == "f" and len(np.unique(values)) > 1:
            out.append(col)
    return out[:4]


def _bins(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bar positions and each row's bar: the distinct values, or MAX_BARS equal bins."""
    distinct = np.unique(values)
    if len(distinct) <= MAX_BARS:
        return distinct, np.searchsorted(distinct, values)
    edges = np.linspace(values.min(), values.max(), MAX_BARS + 1)
    which = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, MAX_BARS - 1)
    return 0.5 * (edges[:-1] + edges[1:]), which


def _charts(values: np.ndarray, table: pa.Table) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    x, which = _bins(values)
    settle = table.column("settle_time_s").to_numpy()
    sat = table.column("saturation_fraction").to_numpy()
    effort = table.column("max_abs_tau_u_N").to_numpy() / table.column("limit_u_N").to_numpy()
    out: dict[str, list[float]] = {name: [] for name, _, _ in CHARTS}
    for b in range(len(x)):
        m = which == b
        s = settle[m]
        out["worst_settle_time"].append(float(np.max(s[~np.isnan(s)])) if np.any(~np.isnan(s))
                                        else math.nan)
        out["settled_percent"].append(100.0 * float(np.mean(~np.isnan(s))) if m.any() else 0.0)
        out["worst_saturation_percent"].append(100.0 * float(np.max(sat[m])) if m.any() else 0.0)
        out["peak_effort_percent"].append(100.0 * float(np.max(effort[m])) if m.any() else 0.0)
    widths = np.full(len(x), 0.8 * (np.min(np.diff(x)) if len(x) > 1 else 1.0))
    return {k: (x, np.array(v), widths) for k, v in out.items()}  # type: ignore[misc]


def worst_indices(table: pa.Table, k: int) -> list[int]:
    """The k worst runs: not settled first (largest final error), then the slowest to settle."""
    settle = table.column("settle_time_s").to_numpy()
    final = table.column("final_error_m").to_numpy()
    order = sorted(range(table.num_rows), key=lambda i: (
        not math.isnan(settle[i]), -final[i] if math.isnan(settle[i]) else -settle[i]))
    return order[:k]


def _label(row: dict[str, object], keys: Sequence[str]) -> str:
    parts = [f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()
             if k in keys]
    return ", ".join(parts)


def _summary_text(spec: SweepSpec, table: pa.Table, ranking: dict[str, object],
                  worst: list[int], keys: list[str]) -> str:
    settle = table.column("settle_time_s").to_numpy()
    lines = [f"# Sweep {spec.name}", "", spec.description, "",
             f"{table.num_rows} scenarios, {int(np.sum(~np.isnan(settle)))} settle within "
             "0.05 m by the end of their mission.", ""]
    for col in ("vehicle", "controller", "trajectory", "model"):
        vals = table.column(col).to_pylist()
        cats = sorted(set(vals))
        if len(cats) > 1:
            lines.append(f"| {col} | runs | settled | worst settle [s] |")
            lines.append("|---|---|---|---|")
            for c in cats:
                m = np.array([v == c for v in vals])
                s = settle[m]
                w = f"{np.max(s[~np.isnan(s)]):.1f}" if np.any(~np.isnan(s)) else "–"
                lines.append(f"| {c} | {int(m.sum())} | {int(np.sum(~np.isnan(s)))} | {w} |")
            lines.append("")
    if ranking["across"]:
        lines.append(f"**Candidates** judged by their worst case over "
                     f"{', '.join(ranking['across'])} (qualify: settle everywhere, saturated "
                     f"at most {ranking['max_saturation_fraction']:.0%} of the steps): "
                     f"{ranking['qualifying']} of {ranking['candidates']}.")
        lines.append("")
        for c in ranking["best"]:
            w = c["worst_settle_time_s"]
            lines.append(f"- {'✔' if c['qualifies'] else '✘'} "
                         f"{'not settled' if w is None else f'{w:.1f} s'}, saturation "
                         f"{c['worst_saturation_fraction']:.1%}: "
                         f"{_label(c['setting'], list(c['setting']))}")
        lines.append("")
    lines.append("**Worst runs** (maps below):")
    rows = table.to_pylist()
    for n, i in enumerate(worst):
        s = settle[i]
        lines.append(f"{n + 1}. #{i}: {'not settled' if math.isnan(s) else f'{s:.1f} s'}, "
                     f"final error {rows[i]['final_error_m']:.3g} m — "
                     f"{_label(rows[i], keys)}")
    return "\n".join(lines)


def write_recording(spec: SweepSpec, table: pa.Table, scenarios: Sequence[Scenario],
                    ranking: dict[str, object], path: Path) -> Path:
    keys = ["vehicle", "controller", "trajectory", *(axis_column(a.name) for a in spec.axes)]
    keys = list(dict.fromkeys(keys))
    worst = worst_indices(table, spec.worst_runs)
    axes = _numeric_axes(spec, table)
    maps = _heat_maps(spec, table, axes)
    lo_s, hi_s = scale_s(maps)
    tracks = _worst_tracks(table, scenarios, worst)
    extents = [np.vstack((desired, hand[np.all(np.isfinite(hand) & (np.abs(hand) < 1e5),
                                               axis=1)])) for desired, hand in tracks]
    rec = rr.RecordingStream("uuv_qv_sitl_sweep", recording_id=str(uuid.uuid4()))
    # sinks first, then the blueprint, then the data: a viewer opening the file takes the
    # blueprint it finds before the data as the recording's layout
    rec.set_sinks(rr.FileSink(str(path)))
    rec.send_blueprint(_blueprint(axes, extents, maps, (lo_s, hi_s)), make_active=True,
                       make_default=True)
    rec.send_recording_name(f"sweep {spec.name}")
    rec.log("summary", rr.TextDocument(_summary_text(spec, table, ranking, worst, keys),
                                       media_type=rr.MediaType.MARKDOWN), static=True)
    for col in axes:
        values = table.column(col).to_numpy()
        for (name, _, color), (x, y, w) in zip(CHARTS, _charts(values, table).values(),
                                               strict=True):
            rec.log(f"axes/{col}/{name}", rr.BarChart(y, abscissa=x, widths=w, color=color),
                    static=True)
    for n, hm in enumerate(maps):
        log_heat_map(rec, f"heatmap/{n}", hm, lo_s, hi_s)
    for n, (desired, hand) in enumerate(tracks):
        # view coordinates: x = east to the right, y = -north (north up)
        rec.log(f"worst/{n}/desired", rr.LineStrips2D([np.c_[desired[:, 1], -desired[:, 0]]],
                                                      colors=[RED], radii=[-1.5]), static=True)
        rec.log(f"worst/{n}/realised", rr.LineStrips2D([np.c_[hand[:, 1], -hand[:, 0]]],
                                                       colors=[BLUE], radii=[-1.5]), static=True)
        rec.log(f"worst/{n}/start", rr.Points2D([[hand[0, 1], -hand[0, 0]]], colors=[BLUE],
                                                radii=[-5.0]), static=True)
    rec.flush()
    rec.disconnect()
    return path


def _worst_tracks(table: pa.Table, scenarios: Sequence[Scenario],
                  worst: Sequence[int]) -> list[tuple[np.ndarray, np.ndarray]]:
    """The worst runs flown again on the batch path with logs: (desired, realised) hand point
    [n, 2] (north, east) each."""
    if not worst:
        return []
    runs = simulate_batch([scenarios[i] for i in worst], log=True).logs
    assert runs is not None
    rows = table.to_pylist()
    return [(runs.ref_p[n, :int(rows[i]["steps"])], runs.xi[n, :int(rows[i]["steps"]), 0:2])
            for n, i in enumerate(worst)]


def _heat_maps(spec: SweepSpec, table: pa.Table, numeric: Sequence[str]) -> list[HeatMap]:
    """Over the spec's [report] heatmap axes, else the first two numeric grid axes (none if a
    Monte Carlo axis is among them: its values do not fall on a grid)."""
    columns = heatmap_columns(spec.heatmap, [c for c in numeric if c in
                                             {axis_column(a.name) for a in spec.grid_axes}])
    return [] if columns is None else heat_maps(table, *columns)


def _bounds(points_ne: np.ndarray) -> rrb.VisualBounds2D:
    """All of a run in view (x = east, y = -north), with a margin."""
    n0, e0 = np.nanmin(points_ne, axis=0)
    n1, e1 = np.nanmax(points_ne, axis=0)
    margin = 0.05 * max(n1 - n0, e1 - e0, 1.0)
    return rrb.VisualBounds2D(x_range=(e0 - margin, e1 + margin),
                              y_range=(-n1 - margin, -n0 + margin))


def _blueprint(axes: Sequence[str], extents: Sequence[np.ndarray], heat: Sequence[HeatMap],
               scale: tuple[float, float]) -> rrb.Blueprint:
    maps = [rrb.Spatial2DView(name=f"worst run {n + 1}: hand point, desired (red), realised "
                                   "(blue), north up [m]", origin=f"worst/{n}",
                              background=(255, 255, 255), visual_bounds=_bounds(pts))
            for n, pts in enumerate(extents)]
    left: list[rrb.Container | rrb.View] = [rrb.TextDocumentView(name="Sweep summary",
                                                                 origin="summary")]
    if maps:
        left.append(rrb.Grid(*maps, grid_columns=2))
    charts = [rrb.BarChartView(name=f"{title} over {col}", origin=f"axes/{col}/{name}",
                               plot_legend=rrb.PlotLegend(visible=False))
              for col in axes for name, title, _ in CHARTS]
    right: rrb.Container | rrb.View = rrb.Grid(*charts, grid_columns=2) if charts else \
        rrb.TextDocumentView(name="no numeric axis swept", origin="summary")
    if heat:
        views = [rrb.Spatial2DView(
            name=f"{hm.title}, {scale[0]:.0f} (dark) to {scale[1]:.0f} (yellow); grey: % "
                 "settled", origin=f"heatmap/{n}", background=(255, 255, 255),
            visual_bounds=rrb.VisualBounds2D(
                x_range=(-1.6, hm.x_values.size + 0.4), y_range=(-0.9, hm.y_values.size + 1.2)))
            for n, hm in enumerate(heat)]
        right = rrb.Vertical(rrb.Horizontal(*views), right, row_shares=[2, 3])
    layout = rrb.Horizontal(rrb.Vertical(*left, row_shares=[1, 1][:len(left)]), right,
                            column_shares=[2, 3])
    return rrb.Blueprint(layout, rrb.BlueprintPanel(state="collapsed"),
                         rrb.SelectionPanel(state="collapsed"), rrb.TimePanel(state="collapsed"),
                         auto_layout=False, auto_views=False)
