"""The soak, short (its long form is `make soak`, benchmarks/soak.py): a two-minute mission at
`--speed 0` flown twice by the real processes, once over clean links and once with both lossy as
issue 13 draws them (the SITL link 5 % dropped; the ground-station link 10 % dropped, 5 %
duplicated, 5 % reordered). The SITL's truth is the same step for step, nothing hangs (every
step computed once, the mission flown to its end), and neither the SITL's nor the autopilot's
memory grows over the mission."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from groundstation.missions import trajectory_items
from tests.lossy_flight import Flown, RelayFates, box_items, fly

SPEED_M_S = 0.5
BOX_M = (10.0, 5.0)  # 30 m around: 60 s a lap at 0.5 m/s
LAPS = 2
LABELS = {"vehicle": "ropos", "trajectory": "box", "controller": "qv"}
SITL_LINK = RelayFates(21, drop=0.05, duplicate=0.0, reorder=0.0)
GCS_LINK = RelayFates(22, drop=0.10, duplicate=0.05, reorder=0.05)
# Python's allocator keeps what it once took: a process that keeps nothing per step stays within
# a few pools of its size after the first quarter of the mission
GROWTH_MB = 2.0


def mission() -> list:
    return box_items(trajectory_items("linear")[0], (0.0, 0.0), BOX_M, SPEED_M_S, LAPS)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Flown, Flown]]:
    tmp = tmp_path_factory.mktemp("soak")
    items = mission()
    yield (fly(tmp, "clean", items, None, LABELS),
           fly(tmp, "lossy", items, (SITL_LINK, GCS_LINK), LABELS, sample_memory=True))


def test_the_lossy_soak_computes_the_clean_run_step_for_step(runs) -> None:
    clean, lossy = runs
    steps = clean.summary["steps"]
    # the box's length over the speed, plus the leg from the vehicle's start: two minutes and more
    assert steps * 0.03 >= LAPS * 2 * sum(BOX_M) / SPEED_M_S
    assert lossy.summary["steps"] == steps
    for run in (clean, lossy):
        assert run.truth_records == run.sitl_steps == len(run.truth)
        assert sorted(run.truth) == list(range(run.sitl_steps))
        assert run.sitl_steps > steps
    for k in range(min(clean.sitl_steps, lossy.sitl_steps)):
        assert lossy.truth[k] == clean.truth[k], k
    assert lossy.relays is not None
    sitl_link, gcs_link = lossy.relays
    assert sitl_link.counts("up").dropped and sitl_link.counts("down").dropped
    assert not sitl_link.counts("up").duplicated and not sitl_link.counts("down").reordered
    assert all(gcs_link.counts("up").__dict__[fate] for fate in
               ("dropped", "duplicated", "reordered"))


def test_memory_is_flat_over_the_mission(runs) -> None:
    _, lossy = runs
    duration = lossy.summary["steps"] * 0.03
    for name in ("sitl", "autopilot"):
        samples = lossy.rss_mb[name]
        later = [mb for t, mb in samples if t >= 0.25 * duration]
        assert len(later) >= 3, (name, samples)
        assert max(later) - later[0] <= GROWTH_MB, (name, samples)
