"""Shared helpers: the `iaplan` binary the Python results are compared with, and the masking
of wall-clock fields (the only ones two runs of the same input may differ in)."""

import json
import os
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PYTHON_DIR = ROOT / "python"

# Fields that are wall-clock measurements: everything else is deterministic.
TIMING_KEYS = {"solve_ms", "heuristic_ms", "formulation_ms", "check_ms",
               "plan_p50_ms", "plan_p99_ms", "plan_max_ms"}
_TIMING_RE = re.compile(r'"(%s)":-?[0-9][0-9.eE+-]*' % "|".join(sorted(TIMING_KEYS)))


def mask_timing_text(line: str):
    """The JSON text with every timing value replaced by 0, and how many were replaced."""
    return _TIMING_RE.subn(lambda m: '"%s":0' % m.group(1), line)


def strip_timing(value):
    """A copy of a decoded JSON value without the timing fields."""
    if isinstance(value, dict):
        return {k: strip_timing(v) for k, v in value.items() if k not in TIMING_KEYS}
    if isinstance(value, list):
        return [strip_timing(v) for v in value]
    return value


def assert_timings_present(value):
    """Every timing field that was stripped is a finite non-negative number (or null)."""
    if isinstance(value, dict):
        for k, v in value.items():
            if k in TIMING_KEYS:
                assert v is None or (isinstance(v, (int, float)) and v >= 0), (k, v)
            else:
                assert_timings_present(v)
    elif isinstance(value, list):
        for v in value:
            assert_timings_present(v)


@pytest.fixture(scope="session")
def iaplan_bin() -> Path:
    """The release binary (built if missing); IAPLAN_BIN overrides."""
    if os.environ.get("IAPLAN_BIN"):
        return Path(os.environ["IAPLAN_BIN"])
    exe = ROOT / "target" / "release" / "iaplan"
    if not exe.exists():
        subprocess.run(["cargo", "build", "--release", "-p", "iaplan", "--bin", "iaplan"],
                       cwd=ROOT, check=True)
    return exe


@pytest.fixture(scope="session")
def cli(iaplan_bin):
    """Runs `iaplan ARGS...` and returns its stdout."""
    def run(*args, stdin=None):
        r = subprocess.run([str(iaplan_bin), *map(str, args)], input=stdin,
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        return r.stdout
    return run


@pytest.fixture(scope="session")
def cli_json(cli):
    return lambda *args: json.loads(cli(*args))
