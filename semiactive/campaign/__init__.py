"""Evaluation campaigns at scale: many simulation runs as pure tasks on Dask distributed.

The batch layer above :mod:`semiactive.hil_sim`: a campaign file (:mod:`.spec_file`) expands to
:class:`~semiactive.hil_sim.evaluate.RunSpec` runs, the engine (:mod:`.engine`) sends each run
as one task ``evaluate(spec)`` to a Dask cluster (an embedded ``LocalCluster`` or a scheduler's
address), and the results stream into a Parquet table (:mod:`.store`), one row per run, keyed by
``spec.key()`` so that re-running a campaign resumes it. :mod:`.report` turns the table into
grouped tables and plots.

Nothing under daemon, hil_sim or control imports this package, and importing it (or its CLI
module) does not import Dask or pyarrow: those load inside the functions that need them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from semiactive.campaign.engine import run_specs as run_specs


def __getattr__(name: str) -> Any:
    # run_specs lives in the engine, which imports dask: load it on first use only.
    if name == "run_specs":
        from semiactive.campaign.engine import run_specs

        return run_specs
    raise AttributeError(name)


__all__ = ["run_specs"]
