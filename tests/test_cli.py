"""The piezotail command line."""

import json

import pytest

from piezotail_env.cli import build_parser, main


@pytest.mark.parametrize(
    "argv",
    [["--help"], ["simulate", "--help"], ["modes", "--help"], ["sweep", "--help"], ["reproduce", "--help"]],
)
def test_help_explains_every_option(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 0
    out = capsys.readouterr().out
    parser = build_parser()
    sub = parser._subparsers._group_actions[0].choices  # noqa: SLF001
    actions = parser._actions if argv == ["--help"] else sub[argv[0]]._actions
    for action in actions:
        if action.option_strings and action.help is not None and action.dest != "help":
            assert action.help.split()[0] in out


def test_simulate_prints_json_and_writes_csv(tmp_path, capsys):
    out = tmp_path / "run.csv"
    rc = main(
        ["simulate", "--frequency", "6.7", "--cycles", "4", "--fluid", "none", "--json", "--out", str(out)]
    )
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["frequency_hz"] == 6.7 and summary["voltage_amplitude_v"] > 0
    assert out.exists() and out.with_suffix(".json").exists()


def test_reduced_frequency_and_bare_beam(capsys):
    assert (
        main(["simulate", "--reduced-frequency", "4", "--cycles", "3", "--bare", "--fluid", "none", "--json"])
        == 0
    )
    s = json.loads(capsys.readouterr().out)
    assert s["reduced_frequency"] == pytest.approx(4.0) and s["voltage_amplitude_v"] == 0.0


def test_bad_input_is_a_clear_error_not_a_traceback(capsys):
    assert main(["simulate", "--frequency", "-3"]) == 2
    assert "--frequency must be in (0, 25]" in capsys.readouterr().err
    assert main(["modes", "--n-elements", "0"]) == 2
    assert "--n-elements must be an integer in [1, 200]" in capsys.readouterr().err


def test_modes_lists_short_and_open_circuit(capsys):
    assert main(["modes", "--count", "2"]) == 0
    out = capsys.readouterr().out
    assert "33.17" in out and "33.44" in out


def test_sweep_command_writes_csv(tmp_path):
    out = tmp_path / "sweep.csv"
    argv = ["sweep", "--frequencies", "3,6", "--resistances", "1e3,1e5", "--cycles", "3", "--fluid", "none"]
    rc = main(argv + ["--workers", "1", "--out", str(out)])
    assert rc == 0
    lines = out.read_text().splitlines()
    assert len(lines) == 5 and "harvested_power_w" in lines[0]
    assert out.with_suffix(".json").exists()


def test_sweep_rejects_bad_number_lists(capsys):
    with pytest.raises(SystemExit):
        main(["sweep", "--frequencies", "3,x", "--out", "o.csv"])
    assert "comma-separated numbers" in capsys.readouterr().err
