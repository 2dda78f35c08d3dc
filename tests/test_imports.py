"""The package import rules, read from the source with ``ast`` (every import, lazy ones inside functions too):
``edge`` and ``server`` never import each other, ``shared`` imports neither (nor ``flows``), and ``server``
never imports ``flows``."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

FORBIDDEN = {
    "edge": {"server", "flows"},
    "server": {"edge", "flows"},
    "shared": {"edge", "server", "flows"},
}


def imported(path: Path, pkg: str) -> list[tuple[int, str]]:
    """``(line, top-level package)`` of every import statement in a file of package ``pkg`` (relative imports
    are ``pkg``), in line order."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name.split(".")[0]) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            out.append((node.lineno, pkg if node.level else (node.module or "").split(".")[0]))
    return sorted(out)


def test_packages_keep_their_import_rules():
    bad = []
    for pkg, banned in FORBIDDEN.items():
        files = sorted((REPO / pkg).rglob("*.py"))
        assert files, pkg
        for f in files:
            bad += [f"{f.relative_to(REPO)}:{line} imports {mod}" for line, mod in imported(f, pkg) if mod in banned]
    assert not bad, "\n".join(bad)


def test_the_checker_sees_lazy_and_relative_imports(tmp_path):
    src = tmp_path / "probe.py"
    src.write_text("def f():\n    from edge.select import select_pairs\n    import flows.pipeline\n"
                   "from . import pipeline\n")
    assert imported(src, "server") == [(2, "edge"), (3, "flows"), (4, "server")]
