"""The layers are the architecture: which package may import what (read from the source).

    groundstation      studies (top: tests, benchmarks, batch)
          |     \\      /     |      \\
          |     analysis  sitl  autopilot
          |        |       \\     /
           -------------- wire

`analysis` (the seed's trajectories, metrics, the run summary) serves the ground station and the
studies and stands on `wire` alone.
`sitl` and `autopilot` are peers that know each other only through `wire`; the ground station
reaches the vehicle only through MAVLink (it starts the processes, it shares the encoding).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

# what each package may not import (a prefix matches the module and its submodules)
FORBIDDEN = {
    "wire": ("analysis", "sitl", "autopilot", "groundstation", "studies"),
    "analysis": ("sitl", "autopilot", "groundstation", "studies"),
    "sitl": ("analysis", "autopilot", "groundstation", "studies"),
    "autopilot": ("analysis", "sitl", "groundstation", "studies"),
    "groundstation": ("sitl", "autopilot", "studies"),
}


def imports_of(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_no_import_crosses_a_layer(package: str) -> None:
    files = sorted((ROOT / package).rglob("*.py"))
    assert files
    bad = [
        f"{path.relative_to(ROOT)} imports {name}"
        for path in files
        for name in sorted(imports_of(path))
        for prefix in FORBIDDEN[package]
        if name == prefix or name.startswith(prefix + ".")
    ]
    assert bad == []


def test_the_rule_is_read_from_real_imports(tmp_path: Path) -> None:
    """The checker itself sees both import forms (a checker that saw none would always pass)."""
    probe = tmp_path / "probe.py"
    probe.write_text("import sitl.plant\nfrom autopilot.node import AutopilotNode\n")
    assert imports_of(probe) == {"sitl.plant", "autopilot.node"}
