"""The ``catapult`` command: launch, demo and study run end to end from their arguments."""

import json
import re

import pytest

from catapult_cli.main import main


def test_launch_json_has_the_documented_fields(capsys):
    assert main(["launch", "--scene", "beam", "--pull", "0.2", "--angle", "20", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    for key in (
        "range",
        "landing_point",
        "release_time",
        "release_position",
        "release_velocity",
        "launch_angle",
        "stored_energy",
        "bird_kinetic_energy",
        "efficiency",
        "status",
        "wall_time",
    ):
        assert key in data
    assert data["status"] == "ok"
    assert data["landing_point"][0] == pytest.approx(data["range"])


def test_launch_plot_and_settings(tmp_path, capsys):
    png = tmp_path / "launch.png"
    code = main(
        [
            "launch",
            "--pull",
            "0.1",
            "--angle",
            "10",
            "--set",
            "bird_mass=0.05",
            "--set",
            "n_nodes=30",
            "--plot",
            str(png),
        ]
    )
    assert code == 0
    assert png.stat().st_size > 10_000
    assert "range" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv",
    [
        ["launch", "--pull", "-0.1", "--angle", "20"],
        ["launch", "--pull", "0.1", "--angle", "95"],
        ["launch", "--pull", "0.1", "--angle", "20", "--set", "nonsense=1"],
        ["launch", "--pull", "0.1", "--angle", "20", "--set", "n_nodes"],
        ["launch", "--scene", "trebuchet", "--pull", "0.1", "--angle", "20"],
    ],
)
def test_bad_arguments_exit_with_a_message(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert "error" in capsys.readouterr().err


def test_bad_setting_is_an_error_naming_the_key(capsys):
    argv = ["launch", "--pull", "0.1", "--angle", "20", "--set", "n_nodes=many"]
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert "n_nodes takes int values, got 'many'" in capsys.readouterr().err


def test_demo_writes_its_plot(tmp_path):
    png = tmp_path / "demo.png"
    assert main(["demo", "--plot", str(png), "--nodes", "20", "--dt", "5e-4"]) == 0
    assert png.stat().st_size > 10_000


def test_quick_beam_study_writes_outputs_and_resumes(tmp_path, capsys):
    assert main(["study", "beam", "--quick", "--out", str(tmp_path)]) == 0
    csvs = sorted(tmp_path.glob("beam_*.csv"))
    assert csvs and all((tmp_path / f"{c.stem}.png").exists() for c in csvs)
    printed = capsys.readouterr()
    assert "launches computed now" in printed.out and "files written:" in printed.out
    assert all(str(c) in printed.out for c in csvs) and "beam_summary.json" in printed.out
    assert len(printed.out) < 2500 and "{" not in printed.out and "nan" not in printed.out
    assert "launch" in printed.err  # the progress bar
    from studies.beam_study import run_beam_study

    again = run_beam_study(tmp_path, quick=True)
    assert again["launches_computed"] == 0


def test_version_and_help_show_defaults(capsys):
    with pytest.raises(SystemExit):
        main(["--version"])
    assert re.fullmatch(r"catapult \S+\n", capsys.readouterr().out)
    expected = {
        "launch": ["--scene {beam,y}", "(default: beam)", "--set KEY=VALUE keys", "y_angle"],
        "sweep": ["default: y 0.3, beam 0.2", "default: y 45, beam 0", "string_law"],
        "study": ["(default: docs/figures)", "(default: paper)"],
        "evaluate": ["(default: 200)", "(default: seed brent secant"],
        "train": ["sac (off-policy", "seed + 1 draws the", "(default: 0)"],
        "demo": ["(default: demo.png)", "(default: 0.3)"],
    }
    for command, parts in expected.items():
        with pytest.raises(SystemExit):
            main([command, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        for part in parts:
            assert part in text, (command, part)


def test_outputs_in_missing_folders_are_made_before_the_launch(tmp_path, capsys):
    png = tmp_path / "new" / "deeper" / "launch.png"
    argv = ["launch", "--pull", "0.1", "--angle", "10", "--set", "n_nodes=20", "--plot", str(png)]
    assert main(argv) == 0
    assert png.stat().st_size > 10_000


Y_ANIMATE = ["launch", "--scene", "y", "--pull", "0.1", "--angle", "10", "--animate"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["demo", "--nodes", "10", "--plot", "{file}/demo.png"], "--plot"),
        (["launch", "--pull", "0.1", "--angle", "10", "--plot", "{file}/x.png"], "--plot"),
        ([*Y_ANIMATE, "{file}/x.gif"], "--animate"),
        (["launch", "--pull", "0", "--angle", "20"], r"pull must be in \(0, 0.8\]"),
        (["evaluate", "--out", "{dir}", "--methods", "sac:missing.zip"], "no policy model missing"),
    ],
)
def test_bad_outputs_and_models_are_one_line_errors_before_any_launch(
    argv, message, tmp_path, capsys, monkeypatch
):
    import catapult_cli.main as cli
    from physics.scenes.beam import BeamCatapult
    from physics.scenes.ycatapult import YCatapult

    def no_launch(*args, **kwargs):
        raise AssertionError("launched before checking the arguments")

    if "--plot" in argv or "--animate" in argv:
        for owner in (BeamCatapult, YCatapult):
            monkeypatch.setattr(owner, "simulate", no_launch)
        monkeypatch.setattr(cli, "integrate", no_launch)
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    argv = [a.format(file=a_file, dir=tmp_path / "evaluation") for a in argv]
    if argv[0] == "evaluate":
        argv += ["--env-kwargs", "target_range=[1.0, 20.0]", "--targets", "2"]
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert re.search(message, err) and ".zip.zip" not in err
