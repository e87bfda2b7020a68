"""One sweep across two local processes (loopback coordinator, gloo): the same rows
as one process, a lost process fails the other fast, and --resume completes it;
the optimiser's Pareto front over two processes is the one of one process."""

import csv
import json
import signal
import socket
import subprocess
import sys
import time

import pytest
from conftest import PARETO, SHORT

from sepjax import distributed
from sepjax.commands import cli, common

pytestmark = pytest.mark.xdist_group("distributed")

GRID = ["--grid", "gaskets.stiffness=2.5e5,5e5,1e6", "--grid", "gaskets.count=10,14,18,20"]
SWEEP = ["sweep", *(a for s in SHORT for a in ("--set", s)), *GRID, "--chunk", "2", "--no-plots"]
# Every wait of the test is bounded; the bound guards against a hang, it times
# nothing. The two-process Pareto run took 119 s in a quiet clean-clone suite
# here (2026-12-18) and over 180 s beside other compile jobs.
LIMIT_S = 600


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start(out, n=2, command=("sepjax", *SWEEP)):
    port = free_port()
    return [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                *command,
                "--out",
                str(out),
                "--coordinator",
                f"127.0.0.1:{port}",
                "--num-processes",
                str(n),
                "--process-id",
                str(i),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(n)
    ]


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def assert_rows_equal(got, want, rtol=1e-12):
    assert len(got) == len(want)
    for g, w in zip(got, want):
        assert g.keys() == w.keys()
        for k in w:
            try:
                a, b = float(g[k]), float(w[k])
            except ValueError:
                assert g[k] == w[k], k
                continue
            assert a == b or abs(a - b) <= rtol * max(abs(a), abs(b)), (k, a, b)


@pytest.fixture(scope="module")
def single(tmp_path_factory):
    out = tmp_path_factory.mktemp("single") / "run"
    assert cli.main([*SWEEP, "--out", str(out)]) == 0
    return rows(out / "sweep.csv")


@pytest.mark.slow
def test_two_processes_write_the_rows_of_one(tmp_path, single):
    procs = start(tmp_path / "two")
    outs = [p.communicate(timeout=LIMIT_S) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [e[-2000:] for _, e in outs]
    assert "process 0 writes them" in outs[1][0]
    assert_rows_equal(rows(tmp_path / "two" / "sweep.csv"), single)
    assert sorted(f.name for f in (tmp_path / "two").iterdir()) == [
        ".sepjax-written",
        "base.toml",
        "sweep.csv",
        "sweep.json",
    ]


@pytest.mark.slow
def test_a_killed_process_fails_the_other_fast_and_resume_completes(tmp_path, single):
    out = tmp_path / "killed"
    p0, p1 = start(out)
    deadline = time.monotonic() + LIMIT_S
    while not (out / "sweep.csv").exists():  # the first chunk's rows are written
        assert time.monotonic() < deadline and p0.poll() is None and p1.poll() is None
        time.sleep(0.01)
    p1.send_signal(signal.SIGKILL)
    killed = time.monotonic()
    _, err = p0.communicate(timeout=60)
    assert time.monotonic() - killed < 60
    p1.communicate(timeout=10)
    assert p0.returncode == common.EXIT_LOST, err[-2000:]
    assert "sepjax: error: lost the process group" in err and "--resume" in err
    kept = rows(out / "sweep.csv")
    assert 0 < len(kept) < len(single)  # interrupted mid-sweep, finished rows kept
    assert_rows_equal(kept, single[: len(kept)])
    assert cli.main(["sweep", "--resume", str(out), "--no-plots"]) == 0  # one process
    assert_rows_equal(rows(out / "sweep.csv"), single)


@pytest.mark.slow
def test_an_unreachable_coordinator_fails_within_the_timeout(tmp_path):
    code = (
        "import sys; from sepjax import distributed as d\n"
        "try:\n    d.start(d.Group(sys.argv[1], 2, 1), timeout=3)\n"
        "except d.JoinError as e:\n    print(e); sys.exit(5)\n"
    )
    t = time.monotonic()
    r = subprocess.run(
        [sys.executable, "-c", code, f"127.0.0.1:{free_port()}"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 5 and time.monotonic() - t < 30
    assert "could not join the process group at 127.0.0.1:" in r.stdout


@pytest.mark.parametrize(
    "group, words",
    [
        (("127.0.0.1:1234", None, 0), "give all three"),
        (("localhost", 2, 0), "HOST:PORT"),
        (("h:99999", 2, 0), "1..65535"),
        (("h:5000", 0, 0), "--num-processes = 0: must be >= 1"),
        (("h:5000", 2, 2), r"--process-id = 2: must be in [0, 1]"),
    ],
)
def test_bad_process_flags_get_one_line(group, words):
    with pytest.raises(ValueError) as e:
        distributed.Group(*group)
    assert words in str(e.value) and "\n" not in str(e.value)


def test_the_command_needs_a_shared_out_folder(capsys):
    assert (
        cli.main([*SWEEP, "--coordinator", "h:5000", "--num-processes", "2", "--process-id", "0"])
        == common.EXIT_USAGE
    )
    assert "--out: required across processes" in capsys.readouterr().err


@pytest.mark.slow
def test_a_pareto_front_over_two_processes_is_the_one_of_one(tmp_path, pareto):
    """Its weights' Adam steps and hard-mode blocks split over the two processes'
    devices (batch.spread); process 0 alone writes."""
    out = tmp_path / "two"
    sets = [a for s in SHORT for a in ("--set", s)]
    procs = start(out, command=("optimize", *PARETO, *sets))
    outs = [p.communicate(timeout=LIMIT_S) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [e[-2000:] for _, e in outs]
    assert "process 0 writes" in outs[1][0] and "wrote" not in outs[1][0]
    assert_rows_equal(rows(out / "pareto.csv"), rows(pareto / "pareto.csv"))
    assert sorted(f.name for f in out.iterdir()) == sorted(f.name for f in pareto.iterdir())
    got, want = (json.loads((d / "result.json").read_text())["front"] for d in (out, pareto))
    assert [r["design"] for r in got] == [r["design"] for r in want]


# Process 1 reaches its first collective this long after process 0: past gloo's
# 30 s for a collective's first use, as a peer still compiling a gradient does.
LAG_S = 35
LAGGING = """
import sys, time
import jax, jax.numpy as jnp, numpy as np
from sepjax import batch, distributed as d
d.start(d.Group(sys.argv[1], 2, int(sys.argv[2])))
jax.config.update("jax_enable_x64", True)
jax.devices()
if jax.process_index() == 1:
    time.sleep(float(sys.argv[3]))
x = np.arange(4.0)
total = batch.spread(jax.jit(jnp.sum), (x,), (True,), out_axis=None)  # an all-reduce inside
twice = batch.spread(jax.jit(jax.vmap(lambda v: 2 * v)), (x,), (True,))  # then a gather
batch.sync("the end")
print(float(total), np.asarray(twice).tolist())
"""
LAG_TEST = "test_a_process_that_lags_past_gloos_first_use_timeout_is_waited_for"


@pytest.fixture(scope="module", autouse=True)
def lagging_pair(request):
    """The lag test's two processes, started with the module's first test when that
    test is selected: the module's other tests run while process 1 sleeps."""
    if not any(item.name == LAG_TEST for item in request.session.items):
        yield None
        return
    port = free_port()
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", LAGGING, f"127.0.0.1:{port}", str(i), str(LAG_S)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(2)
    ]
    yield procs
    for p in procs:
        if p.poll() is None:
            p.kill()
            p.communicate()


@pytest.mark.slow
def test_a_process_that_lags_past_gloos_first_use_timeout_is_waited_for(lagging_pair):
    """Each spanning program runs after a coordination-service barrier (``distributed.
    barrier``): without it process 0 failed with "Gloo context initialization failed:
    DEADLINE_EXCEEDED" 30 s into its first collective."""
    outs = [p.communicate(timeout=LIMIT_S) for p in lagging_pair]
    assert [p.returncode for p in lagging_pair] == [0, 0], [e[-2000:] for _, e in outs]
    assert [o.splitlines()[-1] for o, _ in outs] == ["6.0 [0.0, 2.0, 4.0, 6.0]"] * 2
