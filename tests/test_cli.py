"""The ``qpik run | validate | specs`` commands: exit codes, messages, outputs, help."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from qpik import cli
from qpik.experiment.specfile import shipped_specs

ROOT = Path(__file__).resolve().parents[1]


def test_run_passes_and_writes_outputs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    assert cli.main(["run", "planar_2link_reach", "--out", str(out)]) == 0
    _, err = capsys.readouterr()
    assert "200/200" in err
    assert "PASS" in err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["acceptance"]["passed"] is True
    assert metrics["mode"] == "kinematic"
    for name in (
        "timeseries.npz",
        "errors.png",
        "joints.png",
        "velocities.png",
        "tick_time.png",
        "sigma_min.png",
    ):
        assert (out / name).is_file(), name


def test_default_out_dir_is_runs_spec_stem(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    spec = ROOT / "tasks" / "planar_2link_reach.toml"
    assert cli.main(["run", str(spec), "--quiet", "--duration", "1.5"]) == 0
    assert (tmp_path / "runs" / "planar_2link_reach" / "metrics.json").is_file()


def test_overrides(tmp_path: Path) -> None:
    out = tmp_path / "run"
    args = ["run", "planar_2link_reach", "--out", str(out), "--quiet"]
    assert cli.main([*args, "--mode", "physics", "--solver", "osqp", "--duration", "1.5"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert (metrics["mode"], metrics["solver"], metrics["duration"]) == ("physics", "osqp", 1.5)
    assert metrics["ticks"] == 150


def test_failed_acceptance_exits_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = (ROOT / "tasks" / "planar_2link_reach.toml").read_text()
    spec = tmp_path / "strict.toml"
    # Errors during the reach count (no settling time) against a 1 µm bound.
    strict = text.replace("settling_time = 1.2", "settling_time = 0.0")
    spec.write_text(strict.replace("max_error = { ee = 1e-3 }", "max_error = { ee = 1e-6 }"))
    assert cli.main(["run", str(spec), "--out", str(tmp_path / "run"), "--quiet"]) == 1
    _, err = capsys.readouterr()
    assert "qpik run: acceptance failed: max_error[ee.position] = " in err
    assert "Traceback" not in err


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--duration", "-1"], "duration must be a positive number of seconds"),
        (["--duration", "nan"], "duration must be a positive number of seconds"),
        (["--solver", "daqpp"], "unknown solver 'daqpp'; did you mean 'daqp'?"),
    ],
)
def test_bad_overrides_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], fragment: str
) -> None:
    code = cli.main(["run", "planar_2link_reach", "--out", str(tmp_path), "--quiet", *args])
    assert code == 2
    _, err = capsys.readouterr()
    assert fragment in err
    assert err.count("\n") == 1
    assert "Traceback" not in err


def test_mode_the_spec_does_not_allow_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = cli.main(["run", "humanoid_look", "--mode", "physics", "--out", str(tmp_path)])
    assert code == 2
    _, err = capsys.readouterr()
    assert "run.modes: this spec does not support 'physics' mode" in err
    assert err.count("\n") == 1


def test_bad_mode_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["run", "planar_2link_reach", "--mode", "dynamic"])
    assert exc.value.code == 2
    _, err = capsys.readouterr()
    assert "invalid choice: 'dynamic'" in err
    assert "Traceback" not in err


def test_specs_lists_every_shipped_spec(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["specs"]) == 0
    out, _ = capsys.readouterr()
    lines = out.strip().splitlines()
    names = list(shipped_specs())
    assert len(lines) == len(names)
    for name, line in zip(names, lines, strict=True):
        assert line.startswith(name)
        assert len(line.split(None, 1)[1]) > 20  # a description follows the name
    assert "humanoid_reach" in out
    assert "[humanoid; kinematic]" in out


def test_validate_ok(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["validate", "panda_circle", str(ROOT / "tasks" / "ur5e_square.toml")]) == 0
    out, _ = capsys.readouterr()
    assert out.count("ok  ") == 2
    assert "modes: kinematic, physics" in out


@pytest.mark.parametrize("command", ["run", "validate", "specs", "serve"])
def test_help_texts(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main([command, "--help"])
    assert exc.value.code == 0
    out, _ = capsys.readouterr()
    assert len(out) > 200
    if command == "run":
        for option in ("--out", "--mode", "--solver", "--duration", "--video"):
            assert option in out
        assert "exit with 1 when an acceptance criterion fails" in " ".join(out.split())
    if command == "serve":
        for option in ("--port", "--host", "--mode", "--solver", "--paused"):
            assert option in out
        assert "loopback" in out


def test_top_level_help_lists_the_commands(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    out, _ = capsys.readouterr()
    for command in ("run", "validate", "specs", "serve"):
        assert command in out


def test_a_registered_backend_can_be_named_on_the_command_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import qpik

    made: list[int] = []

    def factory(n: int, **kwargs: object) -> qpik.Backend:
        made.append(n)
        return qpik.make_backend("daqp", n, **kwargs)  # type: ignore[arg-type]

    qpik.register_backend("mine", factory)
    try:
        args = ["run", "planar_2link_reach", "--out", str(tmp_path), "--quiet"]
        assert cli.main([*args, "--solver", "mine"]) == 0
    finally:
        qpik.unregister_backend("mine")
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["solver"] == "mine"
    assert made == [2]
