"""Sweeps (studies/sweep.py): spec checks, equality with the one-at-a-time path, resume, Dask,
the two table formats, and `python -m groundstation sweep` as a child process."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import pytest

from autopilot.laws import LAWS
from autopilot.laws.settings import Gains
from studies.scenarios import Scenario, reference_run, reference_summary
from studies.sweep import main, run_sweep
from studies.sweep_spec import SweepSpecError, load_spec

ROOT = Path(__file__).resolve().parent.parent

SMALL = """
[sweep]
name = "small"
chunk_size = 2
worst_runs = 1

[fixed]
trajectory = "linear"
current_speed_m_s = 0.1
current_direction_deg = 90.0

[axes]
vehicle = ["ropos", "xx-auv"]
controller = ["qv", "cl"]
gain_scale = [0.5, 1.0]

[report]
across = ["vehicle", "controller"]
"""


def write(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def same(a, b) -> bool:
    """Tables equal value for value, NaN (not settled) equal to NaN."""
    rows_a, rows_b = a.to_pylist(), b.to_pylist()
    return a.schema == b.schema and all(
        x.keys() == y.keys() and all(x[k] == y[k] or (isinstance(x[k], float) and
                                                      math.isnan(x[k]) and math.isnan(y[k]))
                                     for k in x)
        for x, y in zip(rows_a, rows_b, strict=True)) and len(rows_a) == len(rows_b)


def table_of(out_dir: Path, fmt: str = "parquet"):
    path = out_dir / f"results.{fmt}"
    return pq.read_table(path) if fmt == "parquet" else pacsv.read_csv(path)


@pytest.mark.parametrize("patch, key", [
    ("[extra]\na = 1\n", "extra"),
    ("[axes]\nvehicle = [\"ropos\"]\nkv_z = [1.0]\n", "kv_z"),
    ("[axes]\nkv = [1.0, -2.0]\n", "kv"),
    ("[axes]\nvehicle = [\"no-such-boat\"]\n", "vehicle"),
    ("[axes]\nkv = {uniform = [1.0, 5.0]}\n", "sweep.samples"),
    ("[axes]\nkv = {gamma = [1.0, 5.0]}\n", "axes.kv"),
    ("[axes]\ncontroller = [\"pid\"]\n", "controller"),
    ("[fixed]\ntrajectory = \"linear\"\n[axes]\ntrajectory = [\"sine\"]\n", "trajectory"),
    ("[sweep]\nname = \"x\"\nchunk_size = 0\n[axes]\nkv = [1.0]\n", "sweep.chunk_size"),
    ("[axes]\nanti_windup = [1]\n", "anti_windup"),
    ("[axes]\nkv = [1.0]\n[report]\nacross = [\"vehicle\"]\n", "report.across"),
])
def test_a_bad_spec_is_refused_naming_the_file_and_key(tmp_path, patch, key):
    head = "" if patch.startswith("[sweep]") else "[sweep]\nname = \"bad\"\n"
    path = write(tmp_path, head + patch)
    with pytest.raises(SweepSpecError) as err:
        load_spec(path)
    assert str(path) in str(err.value) and key in str(err.value)


def test_a_value_the_autopilot_refuses_stops_the_sweep_before_it_runs(tmp_path):
    """XX AUV: l = 0.01 m lies behind its pivot point (the parameter table's check)."""
    path = write(tmp_path, "[sweep]\nname = \"l\"\n[fixed]\nvehicle = \"xx-auv\"\n"
                           "[axes]\nhand_point_l_m = [1.5, 0.01]\n")
    with pytest.raises(SweepSpecError, match=r"scenario 1 .*pivot point"):
        run_sweep(path, tmp_path / "out", recording=False, progress=False)
    assert not (tmp_path / "out" / "chunks").exists()


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("small")
    spec = write(tmp, SMALL)
    summary = run_sweep(spec, tmp / "out", recording=False, progress=False)
    return spec, tmp / "out", summary


def test_a_small_grid_equals_the_one_at_a_time_path(small):
    """Each row against simulate_closed_loop + analysis.summary, scenario built by hand."""
    _, out, summary = small
    rows = table_of(out).to_pylist()
    assert summary["scenarios"] == len(rows) == 8
    current = (0.1 * math.cos(math.pi / 2), 0.1)
    i = 0
    for vehicle in ("ropos", "xx-auv"):
        for law in ("qv", "cl"):
            for c in (0.5, 1.0):
                g = LAWS[law].paper_gains
                gains = Gains(c * g.kv_x, c * g.kp_x, c * g.ki_x, c * g.kv_y, c * g.kp_y,
                              c * g.ki_y)
                controller, res = reference_run(Scenario(vehicle, law, "linear", gains=gains,
                                                         current_ned_m_s=current))
                ref = reference_summary(controller, res)
                row = rows[i]
                assert (row["vehicle"], row["controller"], row["gain_scale"]) == (vehicle, law, c)
                for key in ("settle_time_s", "settle_time_0.2m_s"):
                    if ref[key] is None:
                        assert math.isnan(row[key])
                    else:
                        assert row[key] == pytest.approx(ref[key], abs=1e-12)
                for key in ("final_error_m", "max_abs_tau_u_N", "max_abs_tau_r_Nm",
                            "mean_K_total_J", "saturation_fraction"):
                    assert row[key] == pytest.approx(ref[key], rel=1e-9, abs=1e-12), key
                i += 1


def test_resume_skips_finished_chunks_and_gives_the_same_table(small, tmp_path):
    spec, out, _ = small
    full = table_of(out)
    chunks = sorted((out / "chunks").glob("*.parquet"))
    assert len(chunks) == 4
    kept = {p: p.stat().st_mtime_ns for p in (chunks[0], chunks[2])}
    chunks[1].unlink()
    chunks[3].unlink()  # as a run stopped after two chunks leaves it
    (out / "chunks" / "chunk-00003.parquet.tmp123").write_bytes(b"half a file")
    again = run_sweep(spec, out, recording=False, progress=False)
    assert again["chunks_run"] == 2
    assert same(table_of(out), full)
    assert {p: p.stat().st_mtime_ns for p in kept} == kept
    other = write(tmp_path, SMALL.replace("gain_scale = [0.5, 1.0]", "gain_scale = [1.0]"))
    with pytest.raises(RuntimeError, match="another spec"):
        run_sweep(other, out, recording=False, progress=False)


def test_csv_and_parquet_agree(small, tmp_path):
    spec, out, _ = small
    run_sweep(spec, out, fmt="csv", recording=False, progress=False)
    pa_rows, csv_rows = table_of(out).to_pylist(), table_of(out, "csv").to_pylist()
    assert len(pa_rows) == len(csv_rows)
    for a, b in zip(pa_rows, csv_rows, strict=True):
        assert a.keys() == b.keys()
        for k in a:
            if isinstance(a[k], float):
                # pyarrow's CSV writes NaN (not settled) as an empty field, read back as null
                assert (math.isnan(a[k]) and b[k] is None) or a[k] == pytest.approx(
                    b[k], rel=1e-15), k
            else:
                assert a[k] == b[k], k


def test_a_local_dask_cluster_gives_the_same_table(small, tmp_path):
    spec, out, _ = small
    run_sweep(spec, tmp_path / "dask", scheduler="local:2", recording=False, progress=False)
    assert same(table_of(tmp_path / "dask"), table_of(out))


def test_groundstation_sweep_runs_it_as_a_child_process(tmp_path):
    spec = write(tmp_path, SMALL.replace('gain_scale = [0.5, 1.0]', 'gain_scale = [1.0]'))
    out = tmp_path / "gs"
    done = subprocess.run([sys.executable, "-m", "groundstation", "sweep", str(spec),
                           "--out-dir", str(out), "--format", "csv"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "4 scenarios" in done.stdout
    assert len(table_of(out, "csv")) == 4 and (out / "sweep.rrd").stat().st_size > 0
    bad = write(tmp_path, "[sweep]\nname = \"b\"\n[axes]\nkp = [0.0]\n", "bad.toml")
    done = subprocess.run([sys.executable, "-m", "groundstation", "sweep", str(bad),
                           "--out-dir", str(tmp_path / "bad")], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 1 and "kp" in done.stderr and str(bad) in done.stderr


def test_monte_carlo_draws_are_the_seeds(tmp_path):
    """The same spec gives the same scenarios; another seed, other draws (within the range)."""
    text = ("[sweep]\nname = \"mc\"\nsamples = 3\nseed = {seed}\n[fixed]\ntrajectory = "
            "\"linear\"\n[axes]\nkv = {{log_uniform = [1.0, 8.0]}}\n")
    from studies.sweep_spec import resolve, settings
    draws = []
    for seed in (1, 1, 2):
        spec = load_spec(write(tmp_path, text.format(seed=seed)))
        draws.append([resolve(spec, i, s)[1]["gain_kv_x"] for i, s in enumerate(settings(spec))])
    assert draws[0] == draws[1] != draws[2]
    assert np.all((np.array(draws) >= 1.0) & (np.array(draws) <= 8.0))


def test_chunk_keys_differ_between_sweeps_and_chunks(tmp_path):
    """Two sweeps that differ only in the current share no Dask key (issue: one sweep read the
    other's results from a shared scheduler); the same spec and chunk give the same key."""
    from studies.sweep import chunk_key, expand

    a = load_spec(write(tmp_path, SMALL, "a.toml"))
    b = load_spec(write(tmp_path, SMALL.replace("current_speed_m_s = 0.1",
                                                "current_speed_m_s = 0.2"), "b.toml"))
    sa, sb = expand(a)[0], expand(b)[0]
    keys_a = {chunk_key(a, j, sa[2 * j:2 * j + 2]) for j in range(4)}
    keys_b = {chunk_key(b, j, sb[2 * j:2 * j + 2]) for j in range(4)}
    assert len(keys_a) == len(keys_b) == 4
    assert not keys_a & keys_b
    assert chunk_key(a, 0, sa[0:2]) == chunk_key(load_spec(write(tmp_path, SMALL, "c.toml")), 0,
                                                 expand(a)[0][0:2])


def test_workers_change_nothing_but_the_threads(small, tmp_path):
    table = table_of(small[1])
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        run_sweep(write(tmp_path, SMALL), out, recording=False, progress=False, workers=workers)
        assert same(pq.read_table(out / "results.parquet"), table)
    assert main([str(write(tmp_path, SMALL)), "--out-dir", str(tmp_path / "w0"),
                 "--workers", "0"]) == 1


@pytest.mark.parametrize("n, steps, threads, size", [
    (8000, 7000, 2, 500),  # 56 M vehicle-steps: 8 chunks a thread, 3.5 M steps each
    (8000, 7000, 1, 1000),
    (1000, 10000, 4, 125),  # 10 M: 2 M steps a chunk allow 5, rounded up to 2 a thread
    (180, 7000, 2, 90),  # 1.26 M: under 2 M steps, yet one chunk a thread
    (3, 10000, 4, 1),  # fewer scenarios than threads: one each
    (1_000_000, 10000, 2, 5000),  # 10^10: chunks of at most 50 M steps
])
def test_the_dask_chunk_size_policy(n, steps, threads, size):
    """Hand-worked: CHUNKS_PER_THREAD = 8 a thread, at least 2 M and at most 50 M
    vehicle-steps a chunk, a whole number of chunks a thread, at least one a thread."""
    from studies.sweep import chunk_size_for

    assert chunk_size_for([steps] * n, threads) == size


def test_the_dask_chunk_size_policy_refuses_no_threads_or_scenarios():
    from studies.sweep import chunk_size_for

    with pytest.raises(ValueError, match="threads"):
        chunk_size_for([100], 0)
    with pytest.raises(ValueError, match="no scenarios"):
        chunk_size_for([], 2)


def test_a_dir_keeps_the_chunk_size_its_first_run_chose(tmp_path):
    """A spec without chunk_size: the first run's size (here 256, this process's default: one
    chunk of 4) is kept in sweep.json, and a rerun cuts the chunks sweep.json names (set to 2
    by hand here, as a first run on Dask may have chosen), not its own choice."""
    spec = write(tmp_path, SMALL.replace("chunk_size = 2\n", "").replace(
        "gain_scale = [0.5, 1.0]", "gain_scale = [1.0]"))
    out = tmp_path / "out"
    assert load_spec(spec).chunk_size is None
    first = run_sweep(spec, out, recording=False, progress=False)
    assert first["chunk_size"] == 256 and first["chunks_run"] == 1
    table = table_of(out)
    manifest = json.loads((out / "sweep.json").read_text(encoding="utf-8"))
    (out / "sweep.json").write_text(json.dumps({**manifest, "chunk_size": 2}), encoding="utf-8")
    (out / "chunks" / "chunk-00000.parquet").unlink()
    again = run_sweep(spec, out, recording=False, progress=False)
    assert again["chunk_size"] == 2 and again["chunks_run"] == 2
    assert sorted(p.name for p in (out / "chunks").iterdir()) == [
        "chunk-00000.parquet", "chunk-00001.parquet"]
    assert same(table_of(out), table)
    (out / "sweep.json").write_text(json.dumps({**manifest, "chunk_size": 0}), encoding="utf-8")
    with pytest.raises(RuntimeError, match="chunk_size"):
        run_sweep(spec, out, recording=False, progress=False)


def test_workers_are_refused_with_a_scheduler(tmp_path):
    assert main([str(write(tmp_path, SMALL)), "--out-dir", str(tmp_path / "o"), "--workers",
                 "2", "--scheduler", "local:2"]) == 1


@pytest.mark.parametrize("address", ["foo", "udp://127.0.0.1:5", "tcp://127.0.0.1:port",
                                     "local:0", "local:x"])
def test_a_bad_scheduler_address_is_refused_naming_it(tmp_path, capsys, address):
    assert main([str(write(tmp_path, SMALL)), "--out-dir", str(tmp_path / "o"),
                 "--scheduler", address]) == 1
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(f"sweep: --scheduler {address}: ")
    assert not (tmp_path / "o").exists()
