"""Parameter sweeps (parallel, CSV + JSON) and the reproduction command."""

import csv
import json

import pytest

from piezotail_env.sweep import run_case, run_sweep, write_rows

CASES = [
    {"frequency_hz": 3.0, "load_resistance_ohm": 1e4, "cycles": 6, "fluid": "none", "ramp_cycles": 2.0},
    {"frequency_hz": 6.0, "load_resistance_ohm": 1e5, "cycles": 6, "fluid": "none", "ramp_cycles": 2.0},
    {"frequency_hz": -1.0, "fluid": "none"},  # invalid: must give an error row, not stop the sweep
]


@pytest.mark.parametrize("workers", [1, 2])
def test_sweep_rows_come_back_in_order_and_failures_are_rows(workers):
    rows = run_sweep(CASES, workers=workers, progress=False)
    assert [r["case"]["frequency_hz"] for r in rows] == [3.0, 6.0, -1.0]
    assert "summary" in rows[0] and "summary" in rows[1]
    assert "frequency_hz must be in" in rows[2]["error"]
    serial = run_case(CASES[1])
    assert rows[1]["summary"]["voltage_amplitude_v"] == pytest.approx(
        serial["summary"]["voltage_amplitude_v"]
    )


def test_sweep_csv_has_units_and_a_json_sidecar(tmp_path):
    rows = run_sweep(CASES, workers=1, progress=False)
    path = write_rows(rows, tmp_path / "s.csv", {"note": "test"})
    with path.open() as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 3
    assert {"frequency_hz", "load_resistance_ohm", "harvested_power_w", "voltage_rms_v", "error"} <= set(
        table[0]
    )
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["rows"] == 3 and meta["failed"] == 1 and meta["note"] == "test"


def test_case_can_vary_the_tail():
    r = run_case({"piezo": False, "frequency_hz": 4.0, "cycles": 4, "fluid": "none"})
    assert r["summary"]["voltage_amplitude_v"] == 0.0


@pytest.mark.slow
def test_reproduce_quick_writes_every_figure_and_checks_the_claims(tmp_path):
    from piezotail_env.reproduce import reproduce

    meta = reproduce(tmp_path, quick=True, workers=2, progress=False)
    assert meta["failed"] == 0
    for name in ("fig03_voltage_power_vs_R", "fig05_max_wake_circulation", "fig06_time_histories_k4",
                 "fig07_thrust_power_efficiency", "fig08_analytic_vs_simulated_power",
                 "fig09_tip_slope_history", "fig10_amplitude_slope", "fig11_power_balance"):  # fmt: skip
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000
    with (tmp_path / "fig08_analytic_vs_simulated_power.csv").open() as fh:
        for row in csv.DictReader(fh):
            sim, ana = float(row["harvested_power_w"]), float(row["harvested_power_eq30_w"])
            assert sim == pytest.approx(ana, rel=0.05)
    assert (tmp_path / "table2_harvested_power.csv").exists()


def test_reproduce_with_the_free_wake_runs_every_uvlm_case_on_it_and_refuses_unknown_wakes(tmp_path):
    """reproduce(wake="free") puts wake="free" on every UVLM case of the sweep, none on the in-vacuo
    ones, and names the parameter for an unknown wake before any run."""
    from piezotail_env.config import TailConfig
    from piezotail_env.reproduce import _cases, reproduce

    cfg = TailConfig()
    free = _cases(cfg, (4.0,), (1e4,), 4, "uvlm", "free")
    assert free and all(c["wake"] == "free" for c in free)
    assert all("wake" not in c for c in _cases(cfg, (4.0,), (1e4,), 4, "uvlm"))
    assert all("wake" not in c for c in _cases(cfg, (4.0,), (1e4,), 4, "none", "free"))
    with pytest.raises(ValueError, match=r"wake must be one of \('prescribed', 'free'\)"):
        reproduce(tmp_path, quick=True, workers=1, progress=False, wake="vortex")
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    "case", [{"frequency_hz": 3.0, "fidelty": "fast"}, {"frequency": 3.0}, {"frequency_hz": 3.0, "bogus": 1}]
)
def test_unknown_case_keys_are_refused_before_any_run(case):
    with pytest.raises(ValueError, match="unknown sweep case key"):
        run_sweep([CASES[0], case], workers=1, progress=False)
    with pytest.raises(ValueError, match="unknown sweep case key"):
        run_case(case)


def test_a_case_fidelity_is_honoured():
    """A case asking for the linear model runs it (it was once silently the reference)."""
    base = {"frequency_hz": 6.0, "cycles": 3, "fluid": "uvlm", "ramp_cycles": 1.0}
    fast, ref = run_sweep(
        [{**base, "fidelity": "fast"}, {**base, "fidelity": "medium"}], workers=1, progress=False
    )
    assert fast["summary"]["mean_newton_iterations"] == 1.0  # the linear model takes no iteration
    assert ref["summary"]["mean_newton_iterations"] > 1.5


def test_cli_sweep_takes_fidelity(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "s.csv"
    argv = [sys.executable, "-m", "piezotail_env", "sweep", "--frequencies", "6", "--cycles", "2",
            "--fidelity", "fast", "--out", str(out)]  # fmt: skip
    res = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    assert rows[0]["fidelity"] == "fast" and float(rows[0]["mean_newton_iterations"]) == 1.0


def test_the_journal_keeps_finished_runs_and_resume_skips_them(tmp_path, monkeypatch):
    import piezotail_env.sweep as sw

    journal = tmp_path / "s.csv.partial.jsonl"
    ok = CASES[:2]
    first = run_sweep(ok[:1], workers=1, progress=False, journal=journal)
    calls = []
    real = sw.run_case
    monkeypatch.setattr(sw, "run_case", lambda c, *a: calls.append(c) or real(c, *a))
    rows = run_sweep(ok, workers=1, progress=False, journal=journal, resume=True)
    assert calls == [ok[1]]  # the journalled run is not run again
    assert rows[0]["summary"] == pytest.approx(first[0]["summary"], nan_ok=True)
    assert len(journal.read_text().splitlines()) == 1 + 2  # the base configuration + 2 rows
    from piezotail_env.config import TailConfig

    with pytest.raises(ValueError, match="another tail configuration"):
        run_sweep(ok, base=TailConfig(piezo=False), workers=1, progress=False, journal=journal, resume=True)


def test_ctrl_c_mid_sweep_keeps_the_finished_rows_and_resume_completes(tmp_path):
    """SIGINT during `piezotail sweep`: exit 130, the finished runs journalled; `--resume` runs the
    rest and the CSV equals an uninterrupted sweep's."""
    import signal
    import subprocess
    import sys
    import time

    from signals import popen_interactive

    out = tmp_path / "s.csv"
    freqs = ",".join(str(f) for f in (2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0, 5.5))
    argv = [sys.executable, "-m", "piezotail_env", "sweep", "--frequencies", freqs, "--cycles", "40",
            "--fluid", "none", "--workers", "1", "--out", str(out)]  # fmt: skip
    proc = popen_interactive(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    journal = tmp_path / "s.csv.partial.jsonl"
    deadline = time.time() + 120
    while time.time() < deadline and (not journal.exists() or len(journal.read_text().splitlines()) < 3):
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    if proc.returncode == 0:  # the sweep finished before the signal landed
        pytest.skip("the sweep ended before the interrupt")
    assert proc.returncode == 130 and "Traceback" not in err and "--resume" in err, err
    done = len(journal.read_text().splitlines()) - 1
    assert 2 <= done < 8 and not out.exists()
    res = subprocess.run([*argv, "--resume"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert not journal.exists()
    full = tmp_path / "full.csv"
    subprocess.run([*argv[:-1], str(full)], check=True, capture_output=True, timeout=300)
    with out.open() as a, full.open() as b:
        ra, rb = list(csv.DictReader(a)), list(csv.DictReader(b))
    assert [r["frequency_hz"] for r in ra] == [r["frequency_hz"] for r in rb]
    for x, y in zip(ra, rb, strict=True):
        assert float(x["harvested_power_w"]) == pytest.approx(float(y["harvested_power_w"]), rel=1e-12)


def test_reproduce_keeps_the_finished_runs_of_an_interrupt_and_resumes(tmp_path, monkeypatch):
    import warnings

    import piezotail_env.sweep as sw
    from piezotail_env.reproduce import reproduce

    warnings.filterwarnings("ignore", message="No artists with labels")
    full = reproduce(tmp_path / "full", quick=True, workers=1, progress=False, fluid="none")
    real, calls = sw.run_case, []

    def interrupted(case, *args):
        if len(calls) == 5:
            raise KeyboardInterrupt
        calls.append(case)
        return real(case, *args)

    monkeypatch.setattr(sw, "run_case", interrupted)
    with pytest.raises(KeyboardInterrupt):
        reproduce(tmp_path / "cut", quick=True, workers=1, progress=False, fluid="none")
    journal = tmp_path / "cut" / "sweep.partial.jsonl"
    assert len(journal.read_text().splitlines()) == 1 + 5
    calls.clear()
    monkeypatch.setattr(sw, "run_case", lambda case, *args: calls.append(case) or real(case, *args))
    meta = reproduce(tmp_path / "cut", quick=True, workers=1, progress=False, fluid="none", resume=True)
    assert len(calls) == full["runs"] - 5 and meta["failed"] == 0 and not journal.exists()
    with (tmp_path / "full" / "sweep.csv").open() as a, (tmp_path / "cut" / "sweep.csv").open() as b:
        ra, rb = list(csv.DictReader(a)), list(csv.DictReader(b))
    assert [float(r["harvested_power_w"]) for r in ra] == pytest.approx(
        [float(r["harvested_power_w"]) for r in rb]
    )
