"""The "Bring your own system" example of docs/models.md runs as printed: auto picks mixed_monotone, both solve."""
import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
AGREFINE = str(Path(sys.executable).parent / "agrefine")


def readme_block(first_line_start: str) -> str:
    blocks = re.findall(r"```(?:python|yaml)\n(.*?)```", (ROOT / "docs" / "models.md").read_text(), flags=re.S)
    (block,) = [b for b in blocks if b.startswith(first_line_start)]
    return block


def test_the_non_monotone_example_solves(tmp_path):
    (tmp_path / "spiral.py").write_text(readme_block("# spiral.py"))
    (tmp_path / "spiral.yaml").write_text(readme_block("# spiral.yaml"))
    out = subprocess.run([AGREFINE, "solve", "spiral.yaml", "--trust-module", "spiral", "--json", "out.json"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=120,
                         env={"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"})
    assert out.returncode == 0, out.stderr
    assert "reach method mixed_monotone (auto)" in out.stderr
    doc = json.loads((tmp_path / "out.json").read_text())
    assert [(s["name"], s["status"], s["reach_method"], s["evaluations"]) for s in doc["subsystems"]] == [
        ("A", "solved", "mixed_monotone", 48), ("B", "solved", "mixed_monotone", 46)]
    assert doc["guaranteed_region"]["volume_fraction"] == 0.5
