"""Write the systemd tier's calibration input: the simulated car's calibration run as an MCAP.

``python tests/systemd/calibration_log.py OUT.mcap``: two currents (0 and 2.1 A) x 4 s of
pitching after a quiet start, frames at the DBC rates, made by tests/unit's generator (the same
one the calibration round-trip test uses). ``make test-systemd`` runs it on the host, so the
guest only has to fit it (with the real ``semiactive calibrate fit``, as root).
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "unit"))

from test_calibration_simlog import SMALL_PLAN, write_sim_log


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: calibration_log.py OUT.mcap", file=sys.stderr)
        return 2
    out = Path(argv[0])
    tmp = out.with_suffix(".tmp")
    write_sim_log(tmp, SMALL_PLAN)
    tmp.replace(out)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
