"""One pass simulated and judged: the only place the mission calls the simulator and metrics.

Keep every call into :mod:`vinespray.sim` and the spray metrics here, so a change of that layer
is adapted in one function.
"""

from __future__ import annotations

from typing import Any

from vinespray.config import RunConfig
from vinespray.row.model import Row

#: the keys :func:`run_pass` returns
PASS_METRICS = ("time_s", "finished", "liquid_l", "coverage", "waste", "overdose")


def run_pass(row: Row, config: RunConfig) -> dict[str, Any]:
    """Spray ``row`` (driving +x) in simulation with ``config`` and return :data:`PASS_METRICS`:
    the row time [s], whether the controller finished the row, the liquid sprayed [L] and the
    coverage, waste and overdose shares."""
    from vinespray.evaluation import evaluate
    from vinespray.sim.loop import simulate

    metrics, _ = evaluate(simulate(config, row))
    spray = metrics["spray"]
    return {
        "time_s": float(metrics["duration_s"]),
        "finished": bool(metrics["finished"]),
        "liquid_l": float(spray["liquid_l"]),
        "coverage": float(spray["coverage"]),
        "waste": float(spray["waste"]),
        "overdose": float(spray["overdose"]),
    }
