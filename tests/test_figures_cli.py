"""`railstep figures` writes the paper's figures and prints the comparison table."""

from __future__ import annotations

import subprocess
import sys

from operator_cli.figures_cmd import FIGURES


def test_figures_writes_every_png_and_the_table_of_the_paper(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "operator_cli.cli", "figures", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    for stem, *_ in FIGURES:
        png = tmp_path / f"{stem}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = {line.split("|")[0].strip(): line for line in result.stdout.splitlines()}
    assert "canonical stance at i=2" in rows["fig9_upper"].split("|")[1]
    assert "canonical stance at i=4" in rows["fig11"].split("|")[1]
    assert "leaves area at i=1" in rows["fig9_upper"].split("|")[2]
    assert "target not reached" in rows["fig9_upper"].split("|")[3]
    assert "canonical stance at i=14" in rows["fig13"].split("|")[1]
