"""XLA:CPU's small-loop path: the flags, the switch, and the same results as XLA's default path."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import SHORT

from sepjax import xla_cpu
from sepjax.integrate import simulate

SMALL = "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold="


def test_flags_are_added_once_and_leave_a_users_own_settings():
    both = xla_cpu.flags("")
    assert both.split() == list(xla_cpu.FLAGS)
    assert xla_cpu.flags(both) == both
    mine = "--xla_force_host_platform_device_count=2 --xla_backend_optimization_level=3"
    out = xla_cpu.flags(mine).split()
    assert out[:2] == mine.split() and out[2].startswith(SMALL) and len(out) == 3
    own = "--xla_backend_extra_options=xla_cpu_disable_loop_unrolling"
    assert xla_cpu.flags(own).split() == [own, xla_cpu.FLAGS[1]]


def test_the_switch_leaves_xla_flags_alone(monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")
    for off in ("off", "0", "OFF "):
        monkeypatch.setenv(xla_cpu.ENV, off)
        assert not xla_cpu.configure()
        assert os.environ["XLA_FLAGS"] == "--xla_cpu_multi_thread_eigen=false"
    monkeypatch.delenv(xla_cpu.ENV)
    monkeypatch.setattr(xla_cpu, "ACCELERATOR_PLUGINS", ("os",))  # "installed"
    assert not xla_cpu.configure()
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    assert xla_cpu.configure()
    assert os.environ["XLA_FLAGS"].split()[1:] == list(xla_cpu.FLAGS)


_CHILD = """
import json, sys
import numpy as np
import pytest
from sepjax import xla_cpu
from sepjax.commands import cli, common
common.setup_process()
from sepjax.case import prepare
from sepjax.config import Config
from sepjax.integrate import simulate
r = simulate(prepare(Config.load(None, sys.argv[1:]))[0])
print(json.dumps({"small": xla_cpu.small_loops_active(), "y": np.asarray(r.trajectory.y).tolist(),
                  "pitch": float(r.metrics.pitch_sub), "load": float(r.metrics.peak_load)}))
"""


@pytest.mark.slow
def test_the_commands_path_gives_the_default_paths_results(short_params):
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", xla_cpu.ENV)}
    # short_params is smooth contact (the richer program); the child is told so
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, *SHORT, 'sim.contact="smooth"'],
        env=env,
        check=True,
        capture_output=True,
        text=True,
        timeout=300,
    )
    child = json.loads(out.stdout.strip().splitlines()[-1])
    assert child["small"]  # the loops ran as one function each
    here = simulate(short_params)
    y, y_ref = np.asarray(child["y"]), np.asarray(here.trajectory.y)
    span = np.ptp(y_ref, axis=0)
    # rounding only: the two paths emit the same arithmetic in a different order
    assert np.all(np.abs(y - y_ref) <= 1e-12 * np.maximum(span, 1e-300)), np.max(
        np.abs(y - y_ref) / np.maximum(span, 1e-300)
    )
    assert abs(child["pitch"] / float(here.metrics.pitch_sub) - 1) < 1e-12
    assert abs(child["load"] / float(here.metrics.peak_load) - 1) < 1e-12
    off = subprocess.run(
        [
            sys.executable,
            "-c",
            "from sepjax import xla_cpu; from sepjax.commands import common; "
            "common.setup_process(); print(xla_cpu.small_loops_active())",
        ],
        env=env | {xla_cpu.ENV: "off"},
        check=True,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert off.stdout.split()[-1] == "False"
