"""The README's Python example runs as written."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_python_example_runs() -> None:
    """The example runs as written and does what it says: every tick moves (status OK),
    the TCP follows its moving target (the last tick within 1 mm, in reach and far from
    the limits), velocities stay finite and within the Panda's datasheet limits."""
    import numpy as np

    text = README.read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert blocks, "README has no Python example"
    results: list = []
    scope: dict = {}
    code = blocks[0]
    assert "res = ctrl.step(dt=0.01)" in code
    # Keep every tick's result (a line after the step; the example itself is unchanged).
    code = code.replace(
        "res = ctrl.step(dt=0.01)", "res = ctrl.step(dt=0.01); __results.append(res)"
    )
    scope["__results"] = results
    exec(compile(code, str(README), "exec"), scope)
    assert len(results) == 500
    assert all(r.status.name == "OK" for r in results), {r.status.name for r in results}
    ctrl, tcp = scope["ctrl"], scope["tcp"]
    vmax = np.array([scope["robot"].velocity_limits[ctrl.model.joint(j).name] for j in range(7)])
    for r in results:
        assert np.isfinite(r.velocity).all()
        assert (np.abs(r.velocity) <= vmax + 1e-6).all()
    T = ctrl.configuration.get_transform_frame_to_world("tcp", "site")
    err = np.linalg.norm(T.translation() - tcp.transform_target_to_world.translation())
    assert err < 1e-3, err


def test_readme_has_exactly_two_setup_commands() -> None:
    text = README.read_text()
    section = text.split("## Set up on a fresh machine", 1)[1].split("\n## ", 1)[0]
    commands = re.findall(r"```bash\n(.*?)```", section, re.S)
    assert len(commands) == 2
    assert "qpik run tasks/" in commands[0]
    assert commands[1].strip().endswith("pytest")
