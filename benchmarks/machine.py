"""What every benchmark writes beside its figures: the machine and the versions, and where."""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
OUT_DIR = ROOT / "runs" / "bench"


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_info() -> dict[str, object]:
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    return {"when": time.strftime("%Y-%m-%d %H:%M:%S %Z"), "cpu": cpu_model(),
            "cores": os.cpu_count(), "load_average_1min": None if load is None else load[0],
            "platform": platform.platform(), "python": platform.python_version(),
            "numpy": np.__version__}


def write_result(name: str, record: dict[str, object]) -> Path:
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    path = OUT_DIR / f"{name}.json"
    path.write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    return path
