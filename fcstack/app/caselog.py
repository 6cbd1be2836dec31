"""Flight logs of ``fcstack case`` runs: one MCAP per simulated run, replayable like a flight's."""

from __future__ import annotations

import json
from pathlib import Path

from fcstack.logs import default_log_path
from fcstack.runtime.record import Recorder, open_log


class CaseLogs:
    """Opens a log per run of a case; ``paths`` lists them; ``close()`` finishes them all."""

    def __init__(self, base: str | None, case: str, vehicle, gains, scenario_source: str, control_hz: int,
                 mode: str, trajectory):
        self.base = Path(base) if base else default_log_path(f"case-{case.lower()}")
        self.case, self.vehicle, self.gains = case, vehicle, gains
        self.scenario_source, self.control_hz, self.mode, self.trajectory = scenario_source, control_hz, mode, trajectory
        self.writers = []

    def recorder(self, label: str, attitude_law: str, structure: str) -> Recorder:
        single = self.case == "B"
        path = self.base if single else self.base.with_name(f"{self.base.stem}-{label}{self.base.suffix or '.mcap'}")
        config = {"case": self.case, "run": label, "control_hz": self.control_hz, "mode": self.mode,
                  "attitude_law": attitude_law, "structure": structure, "trajectory": self.trajectory.kind,
                  "trajectory_params": json.dumps(self.trajectory.params)}
        w = open_log(path, "case", config, {"vehicle.toml": self.vehicle.source_text,
                                           "gains.toml": self.gains.source_text,
                                           "scenario.toml": self.scenario_source}, lockstep=True)
        self.writers.append(w)
        return Recorder(w, lockstep=True)

    @property
    def paths(self) -> list[str]:
        return [str(w.path) for w in self.writers]

    def close(self) -> None:
        for w in self.writers:
            w.close()
