"""train.threads: the command line leaves numpy one BLAS thread per process unless the user set one."""

import os
import subprocess
import sys

from train.threads import THREAD_VARS


def _env_seen_by_a_command(extra: dict[str, str]) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARS} | extra
    code = "import os, wheelnav.cli, train.threads as t; print(*(os.environ[k] for k in t.THREAD_VARS))"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return dict(zip(THREAD_VARS, out.stdout.split(), strict=True))


def test_the_command_line_sets_one_thread_before_numpy_and_keeps_a_value_the_user_set():
    assert set(_env_seen_by_a_command({}).values()) == {"1"}
    assert _env_seen_by_a_command({"OPENBLAS_NUM_THREADS": "2"})["OPENBLAS_NUM_THREADS"] == "2"


def test_the_command_line_module_loads_without_numpy():
    code = "import sys, wheelnav.cli; print('numpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"  # else the thread variables would be read too late
