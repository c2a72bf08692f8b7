"""The command line refuses bad input before any work: one line naming the option and its range, exit 2.

Issue 17, item 1. Each reported defect has a test here; the end-to-end ones run the real command
(``python -m piezotail_env``) in a subprocess and check that stderr holds no traceback.
"""

import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from piezotail_env.cli import main
from piezotail_env.sweep import write_rows

TINY = ["--cycles", "1", "--average-cycles", "1", "--fluid", "none"]  # a ~0.1 s in-vacuo run


def cli(*args: str, cwd: Path | None = None, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "piezotail_env", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=timeout,
    )


def assert_refused(p: subprocess.CompletedProcess, *expected: str) -> str:
    """Exit 2, no traceback, nothing on stdout, one error line naming the option (and its range)."""
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert "Traceback" not in p.stderr
    assert p.stdout == ""
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert lines[0].startswith("piezotail ") and ": error: " in lines[0]
    for text in expected:
        assert text in lines[0], (text, lines[0])
    return lines[0]


# ---------------------------------------------------------------------- --out checked before the work
def test_simulate_out_directory_is_refused_before_simulating(tmp_path):
    """The reported case: 9 s of coupled simulation, then IsADirectoryError. Now refused at once."""
    t0 = time.perf_counter()
    p = cli("simulate", "--frequency", "6.7", "--cycles", "8", "--out", str(tmp_path))
    assert time.perf_counter() - t0 < 30
    assert_refused(p, "--out", "a directory", str(tmp_path))


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--frequency", "6.7", *TINY],
        ["sweep", "--frequencies", "3", "--cycles", "2", "--fluid", "none", "--workers", "1"],
    ],
    ids=["simulate", "sweep"],
)
def test_out_that_cannot_be_written_is_refused(tmp_path, argv):
    a_file = tmp_path / "a_file"
    a_file.write_text("keep me")
    bad = {
        "directory": (tmp_path, "a directory"),
        "under a file": (a_file / "run.csv", "is a file, not a directory"),
        "deep under a file": (a_file / "sub" / "run.csv", "is a file, not a directory"),
    }
    if Path("/proc/self").is_dir():  # Linux: nothing can be created in /proc, not even by root
        bad["in /proc"] = (Path("/proc/piezotail-test.csv"), "cannot open it for writing")
        bad["under /proc"] = (Path("/proc/piezotail-test/run.csv"), "cannot create the directory")
    for out, why in bad.values():
        assert_refused(cli(*argv, "--out", str(out), cwd=tmp_path), "--out must be a writable", why)
    assert a_file.read_text() == "keep me"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a_file"]  # no output, no probe left behind


def test_out_whose_json_sidecar_is_a_directory_is_refused(tmp_path):
    (tmp_path / "run.json").mkdir()
    p = cli("simulate", "--frequency", "6.7", *TINY, "--out", str(tmp_path / "run.csv"))
    assert_refused(p, "--out", "run.json", "a directory")
    assert not (tmp_path / "run.csv").exists()  # the write probe leaves nothing behind


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--frequency", "6.7", *TINY],
        ["sweep", "--frequencies", "3", "--cycles", "2", "--fluid", "none", "--workers", "1"],
    ],
    ids=["simulate", "sweep"],
)
def test_out_missing_parent_folders_are_created(tmp_path, argv):
    out = tmp_path / "new" / "deeper" / "run.csv"
    p = cli(*argv, "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
    assert out.is_file() and out.with_suffix(".json").is_file()


def test_reproduce_out_that_cannot_be_a_directory_is_refused(tmp_path):
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    assert_refused(cli("reproduce", "--quick", "--out", str(a_file)), "--out must be a writable directory")
    assert_refused(cli("reproduce", "--quick", "--out", str(a_file / "figs")), "--out", "is a file")
    if Path("/proc/self").is_dir():
        assert_refused(cli("reproduce", "--quick", "--out", "/proc/piezotail-figs"), "--out", "/proc")


def test_reproduce_reports_when_every_run_failed(tmp_path, monkeypatch, capsys):
    import piezotail_env.reproduce

    wakes = []

    def fake(out, quick=False, workers=None, resume=False, client=None, wake="prescribed"):
        wakes.append(wake)
        return {"figures": {}, "wall_s": 0.0, "runs": 3, "failed": 3}

    monkeypatch.setattr(piezotail_env.reproduce, "reproduce", fake)
    assert main(["reproduce", "--out", str(tmp_path / "figs")]) == 1
    assert "all 3 runs failed" in capsys.readouterr().err
    assert (tmp_path / "figs").is_dir()  # created (and checked) before the run
    assert main(["reproduce", "--out", str(tmp_path / "figs"), "--wake", "free"]) == 1
    assert wakes == ["prescribed", "free"]  # --wake reaches reproduce()


# ---------------------------------------------------------------------- CSV and its JSON sidecar
@pytest.mark.parametrize("name", ["o.json", "O.JSON"])
@pytest.mark.parametrize(
    "argv",
    [["simulate", "--frequency", "6.7", *TINY], ["sweep", "--frequencies", "3", "--cycles", "2"]],
    ids=["simulate", "sweep"],
)
def test_json_out_is_refused_instead_of_overwritten_by_its_sidecar(tmp_path, argv, name):
    """Before: 'wrote o.json and o.json', the CSV replaced by its sidecar."""
    assert_refused(cli(*argv, "--out", name, cwd=tmp_path), "--out", ".json", name)
    assert list(tmp_path.iterdir()) == []


def test_write_rows_keeps_the_csv_and_its_sidecar_distinct(tmp_path):
    rows = [{"case": {"frequency_hz": 3.0}, "summary": {"harvested_power_w": 1e-6}}]
    for name in ("x.json", "x.JSON"):
        with pytest.raises(ValueError, match=r"must not end in \.json"):
            write_rows(rows, tmp_path / name)
    assert list(tmp_path.iterdir()) == []
    for name, sidecar in (("x.csv", "x.json"), ("y", "y.json"), ("z.tsv", "z.json")):
        path = write_rows(rows, tmp_path / name)
        assert path == tmp_path / name and path.read_text().startswith("frequency_hz,")
        assert (tmp_path / sidecar).read_text().startswith("{")


# ---------------------------------------------------------------------- sweep outcome
def _failing_run_case(bad_frequencies):
    from piezotail_env import sweep

    real = sweep.run_case

    def run_case(case, base=None, histories=()):
        if case["frequency_hz"] in bad_frequencies:
            raise RuntimeError(f"diverged at {case['frequency_hz']:g} Hz\nmore")
        return real(case, base, histories)

    return run_case


def test_sweep_exits_1_when_every_run_failed(tmp_path, monkeypatch, capsys):
    from piezotail_env import sweep

    monkeypatch.setattr(sweep, "run_case", _failing_run_case({3.0, 4.0}))
    out = tmp_path / "s.csv"
    argv = ["sweep", "--frequencies", "3,4", "--cycles", "2", "--fluid", "none", "--workers", "1"]
    assert main([*argv, "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "piezotail: error: all 2 of 2 sweep runs failed" in err
    assert "the first: RuntimeError: diverged at 3 Hz" in err and "more" not in err
    assert out.read_text().count("diverged") == 2  # the errors are still in the CSV


def test_sweep_with_some_failures_exits_0_and_says_how_many(tmp_path, monkeypatch, capsys):
    from piezotail_env import sweep

    monkeypatch.setattr(sweep, "run_case", _failing_run_case({4.0}))
    argv = ["sweep", "--frequencies", "3,4", "--cycles", "2", "--fluid", "none", "--workers", "1"]
    assert main([*argv, "--out", str(tmp_path / "s.csv")]) == 0
    err = capsys.readouterr().err
    assert "piezotail: warning: 1 of 2 sweep runs failed" in err and "diverged at 4 Hz" in err


def test_sweep_cycles_that_fail_every_run_are_refused(tmp_path):
    """--cycles 1 made every run fail (the summary averages 2 cycles) and the sweep exit 0."""
    p = cli("sweep", "--frequencies", "3", "--cycles", "1", "--fluid", "none", "--out", "s.csv", cwd=tmp_path)
    assert_refused(p, "--cycles must be an integer in [2, 100000]", "got 1")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "option, value",
    [("--frequencies", ""), ("--frequencies", ","), ("--reduced-frequencies", ""), ("--resistances", "")],
)
def test_sweep_empty_lists_are_refused(tmp_path, option, value):
    argv = ["sweep", "--fluid", "none", "--out", "s.csv"]
    if option == "--resistances":
        argv += ["--frequencies", "3"]
    p = cli(*argv, option, value, cwd=tmp_path)
    assert_refused(p, f"{option} must list at least one number in (0, ")
    assert list(tmp_path.iterdir()) == []  # before: an empty CSV


@pytest.mark.parametrize("command", ["sweep", "reproduce"])
@pytest.mark.parametrize("workers", ["-3", "0", "99999999999"])
def test_workers_below_one_are_refused(tmp_path, command, workers):
    argv = (
        ["sweep", "--frequencies", "3", "--out", "s.csv"]
        if command == "sweep"
        else ["reproduce", "--out", "f"]
    )
    p = cli(*argv, "--workers", workers, cwd=tmp_path)
    assert_refused(p, f"--workers must be an integer in [1, 1024], got {workers}")
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------- modes --count
@pytest.mark.parametrize("count", ["0", "-1", "1000"])
def test_modes_count_outside_the_available_modes_is_refused(count):
    """Before: 0, 15 and 16 modes printed without a word."""
    assert_refused(cli("modes", "--count", count), "--count must be an integer in [1, 16]", f"got {count}")


def test_modes_default_count_fits_a_coarse_beam_and_rigid_is_refused():
    p = cli("modes", "--n-elements", "1")
    assert p.returncode == 0 and "Traceback" not in p.stderr
    assert [line.split()[0] for line in p.stdout.splitlines()[1:3]] == ["1", "2"]
    assert_refused(cli("modes", "--n-elements", "1", "--count", "3"), "--count must be an integer in [1, 2]")
    assert_refused(cli("modes", "--rigid"), "--rigid")


# ---------------------------------------------------------------------- negative numbers are values
@pytest.mark.parametrize(
    "argv, message",
    [
        (
            ["simulate", "--frequency", "6.7", "--resistance", "-1e4"],
            "--resistance must be in (0, 1e+15], got -10000.0",
        ),
        (["simulate", "--frequency", "-inf"], "--frequency must be in (0, 25], got -inf"),
        (
            ["simulate", "--frequency", "6.7", "--amplitude", "-1e-3"],
            "--amplitude must be in (0, 30], got -0.001",
        ),
        (["simulate", "--frequency", "6.7", "--speed", "-1E2"], "--speed must be in "),
        (["sweep", "--frequencies", "-1,2", "--out", "s.csv"], "--frequencies must be in (0, 25], got -1.0"),
        (
            ["sweep", "--frequencies", "3", "--resistances", "-1e3,1e4", "--out", "s.csv"],
            "--resistances must be",
        ),
    ],
)
def test_negative_numbers_parse_as_values_and_get_the_range_message(tmp_path, argv, message):
    """Before: argparse's 'argument --resistance: expected one argument'."""
    assert_refused(cli(*argv, cwd=tmp_path), message)


# ---------------------------------------------------------------------- every other range, in process
@pytest.mark.parametrize(
    "argv, message",
    [
        (["simulate", "--frequency", "0"], "--frequency must be in (0, 25], got 0.0"),
        (["simulate", "--frequency", "30"], "--frequency must be in (0, 25], got 30.0"),
        (["simulate", "--frequency", "nan"], "--frequency must be in (0, 25], got nan"),
        (["simulate", "--reduced-frequency", "30"], "--reduced-frequency must be in (0, 21.4"),
        (["simulate", "--reduced-frequency", "0"], "--reduced-frequency must be in (0, "),
        (["simulate", "--frequency", "6.7", "--amplitude", "45"], "--amplitude must be in (0, 30], got 45.0"),
        (["simulate", "--frequency", "6.7", "--resistance", "0"], "--resistance must be in (0, 1e+15]"),
        (
            ["simulate", "--frequency", "6.7", "--cycles", "0"],
            "--cycles must be an integer in [1, 100000], got 0",
        ),
        (
            ["simulate", "--frequency", "6.7", "--cycles", "3", "--average-cycles", "5"],
            "--average-cycles must be an integer in [1, 3] (at most --cycles), got 5",
        ),
        (
            ["simulate", "--frequency", "6.7", "--cycles", "1"],
            "--average-cycles must be an integer in [1, 1]",
        ),
        (["simulate", "--frequency", "6.7", "--ramp-cycles", "9"], "--ramp-cycles must be in [0, 8]"),
        (
            ["simulate", "--frequency", "6.7", "--ramp-cycles", "-1"],
            "--ramp-cycles must be in [0, 8] (at most --cycles - --average-cycles), got -1.0",
        ),
        (["simulate", "--frequency", "6.7", "--dt", "1"], "--dt must be in (0, 0.0373134] (a quarter"),
        (["simulate", "--frequency", "6.7", "--dt", "0"], "--dt must be in (0, "),
        (["simulate", "--frequency", "6.7", "--dt", "1e-12"], "at most 10000000 time steps"),
        (["simulate", "--frequency", "1e-9"], "at most 10000000 time steps"),
        (["simulate", "--frequency", "1e-320"], "at most 10000000 time steps"),
        (["simulate", "--frequency", "6.7", "--dt", "1e-320"], "at most 10000000 time steps"),
        (["sweep", "--frequencies", "3,1e-320", "--out", "s.csv"], "at most 10000000 time steps"),
        (
            ["simulate", "--frequency", "6.7", "--n-elements", "500"],
            "--n-elements must be an integer in [1, 200]",
        ),
        (["simulate", "--frequency", "6.7", "--ei", "0"], "--ei must be in (0, "),
        (
            ["simulate", "--frequency", "6.7", "--damping-ratio", "1"],
            "--damping-ratio must be in [0, 1), got 1.0",
        ),
        (["sweep", "--frequencies", "3,30", "--out", "s.csv"], "--frequencies must be in (0, 25], got 30.0"),
        (
            ["sweep", "--reduced-frequencies", "4,nan", "--out", "s.csv"],
            "--reduced-frequencies must be in (0, ",
        ),
        (
            ["sweep", "--frequencies", "3", "--resistances", "0", "--out", "s.csv"],
            "--resistances must be in (0, ",
        ),
        (
            ["sweep", "--frequencies", "3", "--amplitude", "31", "--out", "s.csv"],
            "--amplitude must be in (0, 30]",
        ),
        (
            ["sweep", "--frequencies", "3", "--cycles", "200000", "--out", "s.csv"],
            "--cycles must be an integer in",
        ),
        (["sweep", "--frequencies", "1e-6", "--out", "s.csv"], "at most 10000000 time steps"),
        (["sweep", "--frequencies", "3", "--n-elements", "0", "--out", "s.csv"], "--n-elements must be"),
        (["modes", "--ei", "-1"], "--ei must be in (0, "),
    ],
)
def test_out_of_range_values_are_refused_before_any_work(tmp_path, monkeypatch, capsys, argv, message):
    import piezotail_env.cli
    from piezotail_env import sweep

    def no_work(*args, **kwargs):
        raise AssertionError("the work started before the options were checked")

    for module, name in ((piezotail_env.cli, "simulate"), (sweep, "run_sweep"), (sweep, "run_case")):
        monkeypatch.setattr(module, name, no_work)
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1
    assert err.startswith(f"piezotail {argv[0]}: error: ") and message in err, err
    assert list(tmp_path.iterdir()) == []  # nothing written, no folder created


def test_step_limit_leaves_long_ordinary_runs_alone():
    from piezotail_env.cli import MAX_TIME_STEPS, _n_steps
    from piezotail_env.config import TailConfig

    assert _n_steps(TailConfig(), 6.7, 100_000, None) <= MAX_TIME_STEPS  # the most --cycles at 6.7 Hz
    assert _n_steps(TailConfig(), 0.1, 100, None) <= MAX_TIME_STEPS
    assert math.isfinite(_n_steps(TailConfig(), 25.0, 1, None))


def test_help_documents_the_ranges_and_the_out_rules():
    for command, texts in {
        "simulate": [
            "(0, 25]",
            "(0, 30]",
            "(0, 1e+15]",
            "[1, 100000]",
            "missing parent",
            ".json name is refused",
        ],
        "sweep": ["at least one", "[2, 100000]", "[1, 1024]", "exit status is 1", "missing parent"],
        "reproduce": ["created with its parents", "[1, 1024]"],
        "modes": ["[1, 2 x --n-elements]", "[1, 200]", "[0, 1)"],
    }.items():
        p = cli(command, "--help")
        assert p.returncode == 0
        text = " ".join(p.stdout.split())
        for t in texts:
            assert t in text, (command, t)


def test_no_probe_file_is_left_in_an_existing_output_folder(tmp_path):
    os.mkdir(tmp_path / "figs")
    from piezotail_env.cli import _check_out_dir, _check_out_file

    _check_out_dir("--out", tmp_path / "figs")
    _check_out_file("--out", tmp_path / "figs" / "run.csv")
    assert list((tmp_path / "figs").iterdir()) == []
