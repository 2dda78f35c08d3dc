"""Progress stays readable in logs: with stderr a file, a line every few seconds and none of tqdm's
carriage-return redraws (shared.progress, used by every progress site)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from shared.progress import LineProgress, progress

LOOP = """
import time
from shared.progress import progress
bar = progress(range(40), desc="work", unit="step")
for i in bar:
    time.sleep(0.05)
    bar.set_postfix(loss=f"{1 / (i + 1):.3f}", refresh=False)
"""


def _run(args: list[str], tmp_path: Path, interval: str) -> str:
    log = tmp_path / "stderr.log"
    env = {**os.environ, "EXPLOREGS_PROGRESS_INTERVAL": interval}
    with open(log, "w") as f:
        r = subprocess.run(args, stderr=f, stdout=subprocess.DEVNULL, env=env, cwd=Path(__file__).parents[1])
    assert r.returncode == 0, log.read_text()
    return log.read_text()


def test_loop_in_a_log_file_prints_lines_not_redraws(tmp_path):
    text = _run([sys.executable, "-c", LOOP], tmp_path, "0.5")
    lines = [ln for ln in text.splitlines() if ln.startswith("[progress] work")]
    assert "\r" not in text
    # ~2 s of work at one line per 0.5 s, plus the last: a handful, not one per step
    assert 2 <= len(lines) <= 7, lines
    assert lines[-1].startswith("[progress] work: 40/40 step (100%)") and "loss=0.025" in lines[-1], lines[-1]


def test_real_command_log_has_no_carriage_returns(fox_dir, tmp_path):
    text = _run([sys.executable, "-m", "exploregs", "select", str(fox_dir), "--out", str(tmp_path / "sel"),
                 "--max-size", "160"], tmp_path, "1")
    assert "\r" not in text
    lines = [ln for ln in text.splitlines() if ln.startswith("[progress] select")]
    assert lines and lines[-1].startswith("[progress] select: 67/67 frame"), text[-500:]


def test_line_progress_api(capsys):
    bar = LineProgress(total=10, desc="x", unit="u", interval=0.0)
    bar.update(3)
    bar.n = 7
    bar.set_postfix({"a": 1}, refresh=True)
    bar.close()
    bar.close()  # once
    err = capsys.readouterr().err.splitlines()
    assert err == [e for e in err if e.startswith("[progress] x: ")] and len(err) == 3
    assert err[1].startswith("[progress] x: 7/10 u (70%)") and err[1].endswith("a=1")
    quiet = progress(range(3), enabled=False)
    assert list(quiet) == [0, 1, 2] and capsys.readouterr().err == ""

