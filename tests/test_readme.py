"""The README's Python example runs as printed."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_python_example_runs(capsys):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks, "README has no python example"
    for code in blocks:
        exec(compile(code, "README.md", "exec"), {})
    out = capsys.readouterr().out.split()
    v_x, distance = float(out[-2]), float(out[-1])
    assert -0.08 < v_x < -0.06  # the expert's gait on the nonlinear body (about -70 mm/s)
    assert distance > 0.1  # metres along the target direction in 2 s
