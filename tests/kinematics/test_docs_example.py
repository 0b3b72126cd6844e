"""The Python example of docs/kinematics.md runs as written."""

from __future__ import annotations

import re

from paths import REPO


def test_kinematics_doc_example_runs() -> None:
    text = (REPO / "docs" / "kinematics.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert blocks, "docs/kinematics.md has no Python example"
    namespace: dict = {}
    exec(compile(blocks[0], "docs/kinematics.md", "exec"), namespace)
    assert len(namespace["sols"]) == 8
    assert namespace["a"].rank == 6
