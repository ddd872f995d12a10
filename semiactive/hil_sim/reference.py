"""The clipped-optimal reference: the LQR on the TRUE plant states, through the real actuator.

An oracle, not a product controller (no car measures the road height or the tire deflection):
it tells how far a semi-active law could get on this simulator -- same plant, same damper map
and inverse, same amplifier and coil lag -- if it knew the state exactly (issue 20 item 5).

Each control cycle, from the true ``x = [zs - zu, zs', zu - zr, zu']`` of the quarter car:

1. ``F* = -K x`` with ``K = lqr_gain(corner, 1, lqr_tire_weight, lqr_travel_weight)`` (the
   controller config's weights; the ride bound chooses the tire weight, analysis.ride_bound);
2. clipped to the dissipative set (``F* v <= 0``, else 0; :func:`passive_clip`);
3. the inverse map at the true rattle velocity (:meth:`DamperMap.current_for`) clips it to what
   the damper can reach there (0 A if weaker than the off-state force, ``i_max`` if stronger);
4. with ``coil_compensation: inverse`` the command is the exact inverse of the coil lag
   (:func:`coil_inverse`), as every other force law gets it; then the amplifier and the coil.
"""

from __future__ import annotations

import math

from semiactive.config import ControllerConfig, CornerConfig
from semiactive.control.controllers import lqr_gain, passive_clip
from semiactive.control.damper_map import DamperMap
from semiactive.control.estimator import CornerState
from semiactive.control.pipeline import CornerResult, coil_inverse

NAN = math.nan


class TrueStateLQR:
    """Clipped LQR of one corner on the true states (the ``clipped_optimal_reference``)."""

    __slots__ = ("_coil", "_coil_gain", "dmap", "gain", "name")

    def __init__(
        self,
        corner: CornerConfig,
        controller_cfg: ControllerConfig,
        damper_map: DamperMap,
        dt: float,
        coil_time_constant: float,
    ) -> None:
        self.name = "clipped_optimal_reference"
        self.gain = lqr_gain(
            corner,
            controller_cfg.lqr_accel_weight,
            controller_cfg.lqr_tire_weight,
            controller_cfg.lqr_travel_weight,
        )
        self.dmap = damper_map
        self._coil = 0.0
        self._coil_gain = 0.0
        if controller_cfg.coil_compensation == "inverse" and coil_time_constant > 0.0:
            self._coil_gain = -math.expm1(-dt / coil_time_constant)

    def force(self, zs: float, vs: float, zu: float, vu: float, zr: float) -> float:
        """Passivity-clipped LQR force [N] at the true state (positions [m], velocities [m/s])."""
        k0, k1, k2, k3 = self.gain
        f = -(k0 * (zs - zu) + k1 * vs + k2 * (zu - zr) + k3 * vu)
        return passive_clip(f, vs - vu)

    def step(
        self,
        zs: float,
        vs: float,
        zu: float,
        vu: float,
        zr: float,
        sprung_accel: float,
        tire_force: float,
    ) -> CornerResult:
        """One cycle on the true state; the result's state holds the truth (for the logs)."""
        force = self.force(zs, vs, zu, vu, zr)
        v = vs - vu
        dmap = self.dmap
        current = dmap.current_for(v, force)
        g = self._coil_gain
        if g > 0.0:
            current = coil_inverse(current, self._coil, g, dmap.i_max)
            self._coil += g * (current - self._coil)
        state = CornerState(sprung_accel, zs - zu, vs, v, NAN, vu, NAN, tire_force)
        return CornerResult(state, 0.0, 0.0, 0.0, force, current)
