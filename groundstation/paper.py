"""The seed paper's eight scenarios (2 vehicles x 2 trajectories x QV/CL) and its reported values,
set beside the measured ones in one table a 100-column terminal shows whole.

Conditions as docs/theory.md reads them: each vehicle file's start, l, s_f and limits; current
[0.05, -0.08] m/s; dt 0.03 s, BS3; QV gains (4, 1, 0.25) with eq. (42); CL gains (50, 5, 0.5).
The paper's "converged" times are read off its figures ("about 40 s"), so they are approximate.
Everything measured comes from the runs' summaries (analysis.summary).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from analysis.summary import NOT_SETTLED

SCENARIOS = [(v, t, c) for v in ("ropos", "xx-auv") for t in ("linear", "sine")
             for c in ("qv", "cl")]

# Seed Sec. 4: approximate convergence time from the figures, and K_m (total; K1, K2, K3) in J.
PAPER_REPORTED: dict[tuple[str, str, str], dict[str, object]] = {
    ("ropos", "linear", "qv"): {"converged_s": "~40", "K_m": (4911, 1503, 3401, 7)},
    ("ropos", "linear", "cl"): {"converged_s": "~80", "K_m": None},
    ("ropos", "sine", "qv"): {"converged_s": "~50", "K_m": (2418, 702, 1712, 4)},
    ("ropos", "sine", "cl"): {"converged_s": "varies", "K_m": None},
    ("xx-auv", "linear", "qv"): {"converged_s": "~40", "K_m": (39.45, 11.80, 27.63, 0.02)},
    ("xx-auv", "linear", "cl"): {"converged_s": "~90", "K_m": None},
    ("xx-auv", "sine", "qv"): {"converged_s": "~50", "K_m": (19.04, 5.34, 19.69, 0.01)},
    ("xx-auv", "sine", "cl"): {"converged_s": "inaccurate", "K_m": None},
}

Fly = Callable[[str, str, str, Path], dict[str, object]]
Summary = Mapping[str, object]

LEGEND = (
    "seed: the paper's values (Sec. 4): its convergence times read off its figures, K_m given",
    "  for QV only. settle: the last time the hand-point error is outside 0.05 m, 0.2 m",
    f"  (\"{NOT_SETTLED}\": still outside at the end). K: time means over the run; QV: eq. (44),",
    "  N_i zeta_i^2 / 2 (qv/K*); NED: the seed's reading, N_i/2 times the squared NED",
    "  components of nu_r (ned_reading/K*). K3 is the same in both readings.",
)


def run_paper(out_dir: Path, fly: Fly) -> list[dict[str, object]]:
    """Fly the eight scenarios, one recording each in `out_dir`; their summaries."""
    return [fly(vehicle, trajectory, controller,
                out_dir / f"{vehicle}-{trajectory}-{controller}.rrd")
            for vehicle, trajectory, controller in SCENARIOS]


def _reported(s: Summary) -> dict[str, object]:
    return PAPER_REPORTED[(str(s["vehicle"]), str(s["trajectory"]), str(s["controller"]))]


def paper_json(summaries: Sequence[Summary]) -> list[dict[str, object]]:
    """Each summary with the paper's values beside it: paper_converged_s, paper_K_m_J
    ([total, K1, K2, K3] or None)."""
    out = []
    for s in summaries:
        reported = _reported(s)
        km = reported["K_m"]
        out.append({**s, "paper_converged_s": reported["converged_s"],
                    "paper_K_m_J": None if km is None else list(km)})
    return out


def _energy(value_J: float) -> str:
    """Whole joules from 100 J (ROPOS), else three significant figures, two below 1 J (the
    paper's own small values have one)."""
    if abs(value_J) >= 100:
        return f"{value_J:.0f}"
    return f"{value_J:.3g}" if abs(value_J) >= 1 else f"{value_J:.2g}"


def _settle(value_s: object) -> str:
    return NOT_SETTLED if value_s is None else f"{float(value_s):.6g}"


Column = tuple[str, list[str], bool]  # title, cells, right-aligned


def _row_cells(s: Summary) -> dict[str, str]:
    reported = _reported(s)
    km = reported["K_m"]
    paper_k = ["-"] * 3 if km is None else [f"{v:g}" for v in km[1:]]
    qv_k = [_energy(v) for v in s["mean_K_J"]]
    ned_k = [_energy(v) for v in s["mean_K_ned_J"]]
    cells = {"scenario": f"{s['vehicle']} {s['trajectory']} {s['controller']}",
             "paper_conv": str(reported["converged_s"]),
             "settle": _settle(s["settle_time_s"]),
             "settle_wide": _settle(s["settle_time_0.2m_s"])}
    for i in range(2):
        cells |= {f"K{i + 1}_paper": paper_k[i], f"K{i + 1}_qv": qv_k[i],
                  f"K{i + 1}_ned": ned_k[i]}
    return cells | {"K3_paper": paper_k[2], "K3": qv_k[2]}


def paper_table(summaries: Sequence[Summary]) -> str:
    """One row per scenario: the paper's convergence time beside the settle times at 0.05 m
    and 0.2 m, the paper's K_m beside the mean K of both readings; then the legend. At most
    100 columns wide, also when a scenario settles in neither band."""
    rows = [_row_cells(s) for s in summaries]

    def col(title: str, key: str, right: bool = True) -> Column:
        return title, [r[key] for r in rows], right

    groups: list[tuple[str, list[Column]]] = [
        ("", [col("scenario", "scenario", right=False)]),
        ("seed", [col("converged", "paper_conv", right=False)]),
        ("settle [s]", [col("0.05 m", "settle"), col("0.2 m", "settle_wide")]),
        *((f"K{i} [J]", [col("seed", f"K{i}_paper"), col("QV", f"K{i}_qv"),
                         col("NED", f"K{i}_ned")]) for i in (1, 2)),
        ("K3 [J]", [col("seed", "K3_paper"), col("both", "K3")]),
    ]
    return "\n".join([*_render(groups, len(rows)), "", *LEGEND])


def _fit(text: str, width: int, right: bool) -> str:
    return text.rjust(width) if right else text.ljust(width)


def _render(groups: Sequence[tuple[str, Sequence[Column]]], n_rows: int) -> list[str]:
    """Column groups two spaces apart, the columns of a group one space apart, each group's
    title over its columns."""
    titles, heads, body = [], [], [[] for _ in range(n_rows)]
    for title, columns in groups:
        widths = [max([len(head), *(len(c) for c in cells)]) for head, cells, _ in columns]
        spare = len(title) - (sum(widths) + len(widths) - 1)
        widths[-1] += max(0, spare)
        titles.append(title.ljust(sum(widths) + len(widths) - 1))
        heads.append(" ".join(_fit(h, w, r) for (h, _, r), w in zip(columns, widths, strict=True)))
        for i, line in enumerate(body):
            line.append(" ".join(_fit(cells[i], w, r)
                                 for (_, cells, r), w in zip(columns, widths, strict=True)))
    return ["  ".join(parts).rstrip() for parts in (titles, heads, *body)]
