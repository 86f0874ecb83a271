"""The README's Python example runs as written and prints what it says."""

import re
import subprocess
import sys
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_python_example_runs(tmp_path):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks, "README has no Python example"
    res = subprocess.run([sys.executable, "-c", blocks[0]], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    m_w0, err_ft = map(float, res.stdout.split()[:2])
    assert m_w0 == -98.1 or abs(m_w0 + 98.1) < 1e-9  # winch torque at rest: -r m g
    assert 0 < err_ft < 20  # backward Euler at dt = 0.01: O(dt) error in F_t (about 11.5 N)
    assert res.stdout.splitlines()[1] == "['rope length l', 'cable force l*lambda']"  # derived sign conditions
    assert (tmp_path / "my_crane.csv").read_text().startswith("t,s,l,x,z,F_t,M_w,lambda")


def test_readme_servo_example_runs(tmp_path):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    block = next(b for b in blocks if "chain(3)" in b)
    res = subprocess.run([sys.executable, "-c", block], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[7, 5, 3, 1]"


def test_readme_starts_with_the_two_commands():
    lines = [ln for ln in README.read_text().splitlines() if ln.strip()]
    cmds = lines[lines.index("```bash") + 1 : lines.index("```bash") + 3]
    assert "servodae reproduce" in cmds[0]
    assert "pytest" in cmds[1]
