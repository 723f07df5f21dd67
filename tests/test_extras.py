"""Optional extras: the core imports none of their libraries, and a missing one is named.

Each check runs in a fresh interpreter, where a library is made missing by putting ``None`` in
``sys.modules`` (Python's own way to make an import fail with ``ModuleNotFoundError``).
"""

from __future__ import annotations

import pickle
import subprocess
import sys
from pathlib import Path

import pytest

from physics.extras import MissingExtraError, requires_extra

ROOT = Path(__file__).resolve().parents[1]
OPTIONAL = (
    "gymnasium",
    "torch",
    "matplotlib",
    "stable_baselines3",
    "dask",
    "distributed",
    "plotly",
)  # not pyyaml: numba reads its config file with it when it is installed


def run_python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300
    )


def test_physics_and_the_core_layers_import_no_optional_library():
    """Every module of ``physics`` (walked, so new modules are covered), the sweeps and
    studies, the classical aiming methods and the CLI's module."""
    code = f"""
import importlib, pkgutil, sys
import physics
names = [m.name for m in pkgutil.walk_packages(physics.__path__, "physics.")]
names += ["studies.sweep", "studies.beam_study", "studies.paper_study", "agents.base",
          "agents.classical", "agents.preferred_hit", "agents.records", "catapult_cli.main"]
for name in names:
    importlib.import_module(name)
print(len(names), sorted(set({OPTIONAL!r}) & {{m.split(".")[0] for m in sys.modules}}))
"""
    out = run_python(code)
    assert out.returncode == 0, out.stderr
    count, loaded = out.stdout.split(" ", 1)
    assert int(count) > 20
    assert loaded.strip() == "[]"


@pytest.mark.parametrize(
    ("blocked", "module", "extra"),
    [
        ("gymnasium", "catapult_env", "env"),
        ("gymnasium", "catapult_env.vector", "env"),
        ("stable_baselines3", "agents.training", "rl"),
        ("rl_zoo3", "agents.training", "rl"),
        ("yaml", "agents.policy_solver", "rl"),
        ("stable_baselines3", "agents.vec_env", "rl"),
    ],
)
def test_a_missing_library_names_its_extra(blocked, module, extra):
    code = f"""
import importlib, sys
sys.modules[{blocked!r}] = None
try:
    importlib.import_module({module!r})
except ImportError as exc:
    print(type(exc).__name__, exc.name.split(".")[0], exc.extra)
    print(exc)
"""
    out = run_python(code)
    assert out.returncode == 0, out.stderr
    kind, message = out.stdout.splitlines()
    assert kind == f"MissingExtraError {blocked} {extra}"
    assert f'pip install "elastic-catapult[{extra}]"' in message


def test_the_cli_says_which_extra_a_plot_needs(tmp_path):
    plot = tmp_path / "launch.png"
    code = f"""
import sys
sys.modules["matplotlib"] = None
from catapult_cli.main import main
main(["launch", "--scene", "beam", "--pull", "0.2", "--angle", "20", "--plot", {str(plot)!r}])
"""
    out = run_python(code)
    assert out.returncode == 1
    assert 'pip install "elastic-catapult[plot]"' in out.stderr
    assert "Traceback" not in out.stderr and not plot.exists()


def test_requires_extra_keeps_the_innermost_extra_and_pickles():
    with pytest.raises(MissingExtraError) as caught:
        with requires_extra("rl"):
            with requires_extra("plot"):
                import catapult_no_such_module  # noqa: F401
    error = caught.value
    assert error.extra == "plot" and error.name == "catapult_no_such_module"
    assert isinstance(error, ModuleNotFoundError)
    again = pickle.loads(pickle.dumps(error))
    assert (type(again), str(again), again.name, again.extra) == (
        MissingExtraError,
        str(error),
        error.name,
        "plot",
    )


def test_requires_extra_lets_other_errors_through():
    with pytest.raises(ValueError, match="not an import"):
        with requires_extra("plot"):
            raise ValueError("not an import")
