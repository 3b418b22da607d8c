"""The import contract: no layer imports a layer above it (README, "Map of the folders").

    common     nothing of ours
    guidance   common
    protocol   common
    sitl       common, protocol
    service, benchmarks   anything
and nothing under service/daemon* or service/companion* imports sitl (the daemon must not
depend on the simulator's internals). Every import counts, function-local ones too (read from
the source with ast, not by importing it).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
OURS = {"common", "guidance", "protocol", "sitl", "service", "benchmarks"}
ALLOWED = {
    "common": set(),
    "guidance": {"common"},
    "protocol": {"common"},
    "sitl": {"common", "protocol"},
    "service": OURS,
    "benchmarks": OURS,
}
NO_SITL = ("service/daemon", "service/companion")  # path prefixes (files or folders)


def imported_packages(path: Path) -> list[tuple[int, str]]:
    """(line, top-level package) of every absolute import in the file, at any depth."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.lineno, node.module))
    return [(line, name) for line, name in found if name.split(".")[0] in OURS]


def sources(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


def violations(path: Path, allowed: set[str], layer: str) -> list[str]:
    rel = path.relative_to(ROOT).as_posix()
    return [f"{rel}:{line}: {layer} imports {name} (allowed: {sorted(allowed) or 'nothing'})"
            for line, name in imported_packages(path)
            if name.split(".")[0] not in allowed | {layer}]


@pytest.mark.parametrize("layer", sorted(ALLOWED))
def test_no_layer_imports_above_itself(layer):
    assert sources(layer), f"no sources under {layer}/"
    bad = [v for path in sources(layer) for v in violations(path, ALLOWED[layer], layer)]
    assert not bad, "imports against the layering:\n" + "\n".join(bad)


def test_the_daemon_does_not_import_the_sitl():
    files = [p for p in sources("service")
             if p.relative_to(ROOT).as_posix().startswith(NO_SITL)]
    bad = [f"{p.relative_to(ROOT).as_posix()}:{line}: imports {name}"
           for p in files for line, name in imported_packages(p) if name.split(".")[0] == "sitl"]
    assert not bad, "the daemon must not depend on the SITL:\n" + "\n".join(bad)


def test_the_checker_sees_local_imports(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("import numpy\n\ndef f():\n    from sitl.params import QuadParams\n"
                     "    import guidance.model\n")
    assert imported_packages(probe) == [(4, "sitl.params"), (5, "guidance.model")]
