"""The Python package (python/, installed into .venv by scripts/test): the
same runs as the command line, bitwise; load() of a directory the command
line made; refusals as exceptions; a KeyboardInterrupt that leaves the
directory resumable; the GIL released while runs compute; the example
notebook executed."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import polars as pl
import pytest
from polars.testing import assert_frame_equal

import unspool
from test_readers import SCENARIO

ROOT = Path(__file__).resolve().parents[2]
BIN = os.environ.get("UNSPOOL_BIN", str(ROOT / "target" / "release" / "unspool"))

# The readers' spinning blade (two dampings, node tables on), 3 s of it, by
# RK4 and by sdirk2 with its error estimate: the package must give the
# command line's numbers for each.
OVERRIDES = {
    "run.end_time": 3.0,
    "sweep.integrator.method": ["rk4", "sdirk2"],
    "run.error_estimate": True,
}
CLI_OVERRIDES = [
    "--set", "run.end_time=3.0",
    "--set", "sweep.integrator.method=['rk4', 'sdirk2']",
    "--set", "run.error_estimate=true",
]  # fmt: skip
# A run of a few seconds, to interrupt and to watch the GIL in.
LONG = {"run.end_time": 40.0}
QUICKSTART = ROOT / "scenarios" / "quickstart.toml"

# What a run measures of the machine, not of the physics: these alone may
# differ between two computations of one run.
TIMINGS = ["wall_s", "ns_per_node_step", "error_estimate_wall_s"]


def cli(*args, code=0):
    done = subprocess.run([BIN, *map(str, args)], capture_output=True, text=True)
    assert done.returncode == code, done.stderr
    return done


def physics(summary):
    assert set(TIMINGS) <= set(summary.columns)
    return summary.drop(TIMINGS)


@pytest.fixture(scope="module")
def scenario(tmp_path_factory):
    path = tmp_path_factory.mktemp("package") / "blade.toml"
    path.write_text(SCENARIO)
    return path


@pytest.fixture(scope="module")
def by_cli(scenario):
    out = scenario.parent / "cli"
    cli("run", scenario, "--out", out, "--progress", "never", *CLI_OVERRIDES)
    return out


@pytest.fixture(scope="module")
def by_package(scenario):
    return unspool.run(scenario, set=OVERRIDES, out=scenario.parent / "package")


def test_the_package_computes_the_command_lines_runs_bitwise(by_cli, by_package):
    cli_runs = unspool.load(by_cli)
    assert by_package.run_ids == cli_runs.run_ids and len(by_package.run_ids) == 4
    assert set(by_package.status.values()) == {"completed"}
    summary = by_package.summary
    assert summary["run_id"].to_list() == by_package.run_ids
    assert summary["method_run"].to_list() == ["rk4", "rk4", "sdirk2", "sdirk2"]
    assert summary["dv_err_est_deg"].is_not_null().all()
    assert_frame_equal(physics(summary), physics(pl.read_parquet(by_cli / "summary.parquet")), check_exact=True)
    for table in ("timeseries", "nodes"):
        mine = getattr(by_package, table)()
        theirs = getattr(cli_runs, table)()
        assert mine.height > 0 and mine["run_id"].n_unique() == 4
        assert_frame_equal(mine, theirs, check_exact=True)


def test_load_reads_a_directory_the_command_line_made(by_cli):
    res = unspool.load(by_cli)
    assert res.complete and res.report is None
    assert res.status == dict.fromkeys(res.run_ids, "completed")
    assert_frame_equal(res.summary, pl.read_parquet(by_cli / "summary.parquet"))
    # the dataset folder, read by polars, holds the same rows
    dataset = pl.read_parquet(by_cli / "timeseries").sort("run_id", "sample")
    assert_frame_equal(res.timeseries().sort("run_id", "sample"), dataset)
    # pandas, from polars (pandas and pyarrow installed)
    frame = res.summary.to_pandas()
    assert list(frame["run_id"]) == res.run_ids and frame["dv_mean_deg"].notna().all()
    one = res.run_ids[1]
    assert res.timeseries([one])["run_id"].unique().to_list() == [one]
    with pytest.raises(KeyError):
        res.timeseries(["not-a-run"])


def test_a_second_run_skips_what_is_done_and_reports_it(scenario, by_package):
    again = unspool.run(scenario, set=OVERRIDES, out=by_package.dir)
    assert [r["fate"] for r in again.report["runs"]] == ["skipped"] * 4
    assert_frame_equal(again.summary, by_package.summary)


def test_check_resolves_the_grid_that_run_computes(scenario, by_package):
    checked = unspool.check(scenario, set=OVERRIDES)
    assert checked["runs"] == 4
    assert [p["run_id"] for p in checked["points"]] == by_package.run_ids
    assert checked["resolved"]["thread"]["nodes"] == 8
    # true resolves to the name it stands for
    assert checked["resolved"]["run"]["error_estimate"] == "on"


def test_python_values_are_the_overrides_toml_would_give(scenario):
    checked = unspool.check(
        scenario,
        set={
            "thread.nodes": 6,  # int
            "bobbin.rate": 3,  # an int where a float is asked, as TOML takes it
            "integrator.method": "sdirk3",  # str
            "output.mcap": False,  # bool
            "sweep.thread.stiffness": (1e3, 2e3, 4e3),  # tuple as an array
        },
    )
    resolved = checked["resolved"]
    assert resolved["thread"]["nodes"] == 6
    assert resolved["bobbin"]["rate"] == 3.0
    assert resolved["integrator"]["method"] == "sdirk3"
    assert resolved["output"]["mcap"] is False
    assert checked["runs"] == 3 * 2
    with pytest.raises(TypeError, match="NoneType"):
        unspool.check(scenario, set={"thread.nodes": None})


def test_refusals_are_exceptions_with_the_file_the_key_and_the_rule(scenario, tmp_path):
    out = tmp_path / "refused"
    with pytest.raises(unspool.Refused) as refused:
        unspool.run(scenario, set={"thread.nodes": 1}, out=out)
    assert refused.value.key == "thread.nodes"
    assert refused.value.file == str(scenario)
    assert "from 2" in refused.value.reason
    assert isinstance(refused.value, ValueError)
    assert not out.exists(), "a refused run writes nothing"
    with pytest.raises(unspool.Refused) as unknown:
        unspool.check(scenario, set={"thread.colour": "red"})
    assert unknown.value.key.startswith("thread")
    bad = tmp_path / "bad.toml"
    bad.write_text("[thread\n")
    with pytest.raises(unspool.Refused, match="TOML syntax error") as syntax:
        unspool.check(bad)
    assert syntax.value.file == str(bad)
    with pytest.raises(unspool.Refused, match="cannot read"):
        unspool.check(tmp_path / "absent.toml")


def test_a_directory_of_another_grid_is_refused_and_left_as_it_is(scenario, by_package):
    before = sorted(p.name for p in (by_package.dir / "runs").iterdir())
    with pytest.raises(unspool.Refused):
        unspool.run(scenario, set={"run.end_time": 1.0}, out=by_package.dir)
    assert sorted(p.name for p in (by_package.dir / "runs").iterdir()) == before
    assert unspool.load(by_package.dir).complete
    with pytest.raises(unspool.Refused, match="grid.toml"):
        unspool.load(scenario.parent)


def test_progress_is_reported_to_the_end(scenario, tmp_path):
    seen = []
    unspool.run(scenario, set={"run.end_time": 3.0}, out=tmp_path / "progress", progress=seen.append)
    assert seen, "the callback was called"
    fractions = [p.fraction for p in seen]
    assert fractions == sorted(fractions) and fractions[-1] == 1.0
    assert seen[-1].runs_done == seen[-1].runs_total == 2


def test_a_tqdm_bar_on_request(scenario, tmp_path, capsys):
    unspool.run(scenario, set={"run.end_time": 3.0}, out=tmp_path / "bar", progress=True)
    assert "2/2 runs" in capsys.readouterr().err


def test_the_gil_is_released_while_the_runs_compute(tmp_path):
    counted = 0
    running = True

    def count():
        nonlocal counted
        while running:
            counted += 1

    counter = threading.Thread(target=count)
    counter.start()
    try:
        time.sleep(0.3)  # the counter alone (sleep releases the GIL): its rate
        rate = counted / 0.3
        before, started = counted, time.perf_counter()
        # 60 s of flight: about 1.3 s of computing here (20 s, 0.43 s, was too
        # short to tell on a fast machine)
        unspool.run(QUICKSTART, set={"run.end_time": 60.0}, out=tmp_path / "gil", jobs=1)
        took, during = time.perf_counter() - started, counted - before
    finally:
        running = False
        counter.join()
    # had the run held the GIL, the counter would have stood still while it
    # computed; released, it counts on at about its own rate (one worker
    # computes, the counter has the other core)
    assert took > 0.5, f"the run took {took:.2f} s, too short to tell"
    assert during > 0.3 * rate * took, f"{during} counts in {took:.2f} s, alone {rate:.3g} a second"


INTERRUPTED = """
import json, sys, unspool
def started(p):
    if p.fraction > 0.05:
        print("started", flush=True)
try:
    unspool.run(sys.argv[1], set=json.loads(sys.argv[3]), out=sys.argv[2], jobs=1, progress=started)
except KeyboardInterrupt:
    print("interrupted", flush=True)
    sys.exit(130)
print("finished", flush=True)
"""


def test_a_keyboard_interrupt_leaves_the_directory_resumable(tmp_path):
    out = tmp_path / "interrupted"
    child = subprocess.Popen(
        [sys.executable, "-c", INTERRUPTED, str(QUICKSTART), str(out), json.dumps(LONG)],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert child.stdout.readline().strip() == "started"
    child.send_signal(signal.SIGINT)
    rest, _ = child.communicate(timeout=60)
    assert child.returncode == 130 and "interrupted" in rest
    cut = unspool.load(out)
    assert not cut.complete and "missing" in cut.status.values()
    cli("verify", out, code=4)
    resumed = unspool.run(QUICKSTART, set=LONG, out=out)
    assert resumed.complete and set(resumed.status.values()) == {"completed"}
    cli("verify", out)
    straight = tmp_path / "straight"
    cli("run", QUICKSTART, "--out", straight, "--progress", "never", *(f"--set={k}={v}" for k, v in LONG.items()))
    assert_frame_equal(
        physics(resumed.summary), physics(pl.read_parquet(straight / "summary.parquet")), check_exact=True
    )


def test_the_example_notebook_draws_fig_iv2(tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg", UNSPOOL_EXAMPLE_OUT=str(tmp_path))
    subprocess.run([sys.executable, str(ROOT / "examples" / "paper-heliogyro.py")], check=True, env=env, cwd=tmp_path)
    figure = tmp_path / "fig-iv2-spin-rate.png"
    assert figure.stat().st_size > 10_000
    assert unspool.load(tmp_path).status == dict.fromkeys(unspool.load(tmp_path).run_ids, "completed")
