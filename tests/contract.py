"""The workplace's output-contract checker (``../shared/checks/outputs.py`` beside the checkout; not part of the
repository, so a clone elsewhere runs the tests' own assertions without it)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

CHECKER = Path(__file__).resolve().parents[2] / "shared" / "checks" / "outputs.py"


def check_contract(kind: str, folder: Path) -> bool:
    """Run the checker of ``kind`` on ``folder`` and assert it passes; False when the checker is not present."""
    if not CHECKER.is_file():
        return False
    r = subprocess.run([sys.executable, str(CHECKER), kind, str(folder)], capture_output=True, text=True)
    assert r.returncode == 0, f"outputs.py {kind} {folder}:\n{r.stdout}{r.stderr}"
    return True
