"""Test doubles for the sweep engine: a fast analytic ``solve_point`` that counts its calls.

Workers of a LocalCluster cannot import this file (it is not on their path): tests call
``cloudpickle.register_pickle_by_value(sweep_helpers)`` so it travels by value.
"""

from __future__ import annotations

import os
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

from catjump_opt.sweep.spec import config_key

BASE_TOML = """
[problem]
name = "tiny"
[environment]
roof_y = 0.5
[limits]
tau_max = 10.0
[initial]
posture = "joints"             # a fixed crouch: skips the manipulability search (fast setup)
joints = [-1.9, 2.0, -2.4, 1.9, -2.0, 2.4]
[[phases]]
name = "push"
contact = "R:floor"
duration = { min = 0.05, max = 0.6 }
intervals = 3
[[phases]]
name = "flight"
contact = "flight"
duration = { min = 0.15, max = 0.6 }
intervals = 3
[[phases]]
name = "land"
contact = "R:floor"
duration = { min = 0.05, max = 0.05 }
intervals = 3
"""

ROOF_PHASES = """
[[phases]]
name = "push"
contact = "R:floor"
duration = { min = 0.05, max = 0.6 }
intervals = 3
[[phases]]
name = "flight"
contact = "flight"
duration = { min = 0.05, max = 0.8 }
intervals = 3
[[phases]]
name = "land"
contact = "F:roof"
duration = { min = 0.05, max = 0.05 }
intervals = 3
"""


def write_base(folder: Path) -> Path:
    """Write ``base.toml`` and ``roof.toml`` (another phase sequence) into ``folder``."""
    (folder / "roof.toml").write_text(ROOF_PHASES)
    path = folder / "base.toml"
    path.write_text(BASE_TOML)
    return path


def expected(config) -> dict:
    """The fake's answer, written differently from :class:`FakeSolver` (a closed form)."""
    y = config["environment"]["roof_y"]
    tau = config["limits"]["tau_max"]
    landing = config["phases"][-1]["contact"]
    return {"objective": (y - 0.4) ** 2 + 1.0 / tau + (0.5 if landing == "F:roof" else 0.0),
            "success": y < 0.7}


@dataclass(frozen=True)
class FakeSolver:
    """Analytic stand-in for a jump solve.

    Iterations are 40 cold and ``10 + int(100 * |dy|)`` warm (``dy``: roof height difference
    to the warm-start source, read back from the source's run folder).  Each call writes
    ``calls/<key>.<uuid>.start`` before and ``.done`` after the work; ``crash_key`` makes the
    first call for that point kill its process (``os._exit``), or every call with
    ``crash_always``.
    """

    root: str
    crash_key: str = ""
    crash_always: bool = False
    delay_s: float = 0.05

    def __call__(self, config, warm_dir=None) -> dict:
        key = config_key(config)
        calls = Path(self.root) / "calls"
        calls.mkdir(parents=True, exist_ok=True)
        tag = uuid.uuid4().hex
        (calls / f"{key}.{tag}.start").write_text(str(os.getpid()))
        if key == self.crash_key:
            marker = Path(self.root) / f"crashed.{key}"
            if self.crash_always or not marker.exists():
                marker.write_text("x")
                os._exit(3)
        time.sleep(self.delay_s)
        y = float(config["environment"]["roof_y"])
        tau = float(config["limits"]["tau_max"])
        roof = config["phases"][-1]["contact"] == "F:roof"
        if warm_dir is None:
            iterations = 40
        else:
            y_src = float((Path(warm_dir) / "y.txt").read_text())
            iterations = 10 + int(100 * abs(y - y_src))
        run = Path(self.root) / "runs" / key
        run.mkdir(parents=True, exist_ok=True)
        (run / "y.txt").write_text(repr(y))
        (calls / f"{key}.{tag}.done").write_text("")
        obj = (y - 0.4) * (y - 0.4) + 1.0 / tau + 0.5 * roof
        return {"success": y < 0.7, "status": "Solve_Succeeded" if y < 0.7 else
                "Infeasible_Problem_Detected", "objective": obj, "iterations": iterations,
                "solve_time_s": self.delay_s, "peak_torque_Nm": tau, "run_dir": str(run)}


def count_calls(root: Path, suffix: str) -> dict[str, int]:
    """Calls per point key: files ``calls/<key>.<uuid>.<suffix>``."""
    out: dict[str, int] = {}
    for f in (Path(root) / "calls").glob(f"*.{suffix}"):
        k = f.name.split(".")[0]
        out[k] = out.get(k, 0) + 1
    return out
