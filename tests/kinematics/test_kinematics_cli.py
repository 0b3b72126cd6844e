"""``qpik dh`` and ``qpik workspace``: outputs, messages and exit codes."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from paths import MODELS
from qpik import cli
from qpik.kinematics import load_dh_table


def test_dh_writes_a_model_that_compiles(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sub" / "ur5e_dh.xml"
    assert cli.main(["dh", str(MODELS / "ur5e" / "dh.toml"), "--out", str(out)]) == 0
    text, _ = capsys.readouterr()
    assert "ur5e, 6 joints (RRRRRR), standard DH; sites frame0..frame6 and tool" in text
    model = mujoco.MjModel.from_xml_path(str(out))
    data = mujoco.MjData(model)
    q = np.array([0.1, -0.5, 0.7, -1.0, 0.3, 0.2])
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    T = load_dh_table(MODELS / "ur5e" / "dh.toml").fk(q)
    np.testing.assert_allclose(data.site("tool").xpos, T[:3, 3], atol=1e-12)


@pytest.mark.parametrize(
    ("content", "fragment"),
    [
        ("convention = 'standard'\n", "joints: the DH table is empty"),
        ("[[joints]]\na = 0.1\nalpha = 0\nd = 0\ntype = 'helical'\n", "unknown joint type"),
        ("[[joints]]\na = nan\nalpha = 0\nd = 0\n", "joints[0].a: nan is not finite"),
    ],
)
def test_dh_bad_table_exits_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: str, fragment: str
) -> None:
    table = tmp_path / "bad.toml"
    table.write_text(content)
    assert cli.main(["dh", str(table), "--out", str(tmp_path / "x.xml")]) == 2
    _, err = capsys.readouterr()
    assert err.startswith("qpik dh: error: ")
    assert fragment in err
    assert err.count("\n") == 1
    assert "Traceback" not in err
    assert not (tmp_path / "x.xml").exists()


def test_workspace_planar_arm(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "ws"
    args = ["workspace", "planar_2link", "--samples", "20000", "--full-range", "--out", str(out)]
    assert cli.main([*args, "--quiet"]) == 0
    text, _ = capsys.readouterr()
    assert "planar_2link ee: 20000 samples in " in text
    assert "area " in text
    assert " m^2 " in text
    report = json.loads((out / "workspace.json").read_text())
    assert report["area_m2"] == pytest.approx(0.8 * 3.14159 * 1.0, rel=0.02)  # pi (0.9^2 - 0.1^2)
    assert (out / "manipulability.png").is_file()
    assert (out / "dexterity.png").is_file()


def test_workspace_of_a_dh_table_and_an_mjcf_path(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    table = MODELS / "panda" / "dh.toml"
    assert (
        cli.main(
            [
                "workspace",
                str(table),
                "--samples",
                "5000",
                "--out",
                str(tmp_path / "a"),
                "--quiet",
                "--no-plots",
            ]
        )
        == 0
    )
    text, _ = capsys.readouterr()
    assert "panda tool: 5000 samples" in text
    assert " m^3 " in text
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["workspace.json"]
    xml = MODELS / "panda" / "panda.xml"
    args = [
        "workspace",
        str(xml),
        "--frame",
        "flange",
        "--samples",
        "5000",
        "--quiet",
        "--no-plots",
    ]
    assert cli.main([*args, "--out", str(tmp_path / "b")]) == 0
    a = json.loads((tmp_path / "a" / "workspace.json").read_text())
    b = json.loads((tmp_path / "b" / "workspace.json").read_text())
    # the same samples (same seed, same ranges) through numpy and through MuJoCo
    assert a["volume_m3"] == pytest.approx(b["volume_m3"], rel=1e-9)


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["panda", "--frame", "tcpp"], "site 'tcpp' not found in the model; did you mean 'tcp'?"),
        (["pandaa"], "unknown robot model 'pandaa'; did you mean 'panda'?"),
        (["panda", "--samples", "3"], "--samples must be between 10 and 20000000"),
        (["panda", "--samples", "30000000"], "--samples must be between 10 and 20000000"),
        (
            [str(MODELS / "planar_2link" / "planar_2link.xml")],
            "names no end effector; give --frame",
        ),
    ],
)
def test_workspace_bad_input_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], fragment: str
) -> None:
    assert cli.main(["workspace", *args, "--out", str(tmp_path), "--quiet"]) == 2
    _, err = capsys.readouterr()
    assert err.startswith("qpik workspace: error: ")
    assert fragment in err
    assert err.count("\n") == 1


def test_help_lists_the_new_commands(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    text, _ = capsys.readouterr()
    assert "dh" in text
    assert "workspace" in text


def test_workspace_out_is_a_file_fails_before_sampling(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    file = tmp_path / "taken"
    file.write_text("")
    assert cli.main(["workspace", "panda", "--out", str(file), "--quiet"]) == 2
    out, err = capsys.readouterr()
    assert "exists and is not a directory" in err
    assert out == ""  # no samples were taken
