"""Cost functions of thesis section 3.1: RMS dynamic tire force and Wk-weighted RMS acceleration.

Both are integrals over temporal frequency of a transfer function squared times the road PSD::

    F_tire^2 = int_{f1}^{f2} |kt Htire(f)|^2 Sg(f) df                       (Eq 3.6-3.8)
    a_comf^2 = int_{f1}^{f2} (2 pi f)^4 |Q2631(f) Hsprung(f)|^2 Sg(f) df      (Eq 3.9-3.14)

with f1 = 0.001 Hz, f2 = 100 Hz and Sg of Eq 2.26 (slope -2 below ``V/(2 pi)``, -1.5 above).

Quadrature: composite Simpson in ``ln f`` (the integrand spans decades), on segments joined at the
road's slope break and at the edges of a densely sampled band that holds the body and wheel-hop
resonances. Each cost also comes with an error estimate (the same rule on every second point), so
lightly damped designs that outrun the grid can be flagged instead of silently mis-scored.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from semiactive.analysis.network import Network
from semiactive.analysis.quarter_car import QuarterCar, Road
from semiactive.standards.iso2631 import wk_gain

FloatArray = npt.NDArray[np.float64]

F_LOW_HZ = 1e-3
F_HIGH_HZ = 100.0


@dataclass(frozen=True)
class Costs:
    """Both objectives of one design, with the quadrature's own error estimates."""

    comfort: float  # a_comf,RMS [m/s^2] (Eq 3.14)
    tire: float  # F_tire,RMS [N] (Eq 3.8)
    comfort_rel_error: float = 0.0
    tire_rel_error: float = 0.0


def _simpson_log(a: float, b: float, points_per_decade: float) -> tuple[FloatArray, FloatArray]:
    """Nodes and weights of composite Simpson in ln f on [a, b]; panels = multiple of 4."""
    panels = max(4, 4 * math.ceil(math.log10(b / a) * points_per_decade / 4.0))
    u = np.linspace(math.log(a), math.log(b), panels + 1)
    w = np.ones(panels + 1)
    w[1:-1:2] = 4.0
    w[2:-1:2] = 2.0
    w *= (u[1] - u[0]) / 3.0
    f = np.exp(u)
    return f, w * f  # d f = f d(ln f)


def _coarse_weights(n: int, h_fine: float) -> FloatArray:
    """Simpson weights on every second node of an ``n``-node fine segment (zeros elsewhere)."""
    w = np.zeros(n)
    m = (n - 1) // 2 + 1
    wc = np.ones(m)
    wc[1:-1:2] = 4.0
    wc[2:-1:2] = 2.0
    w[::2] = wc * (2.0 * h_fine) / 3.0
    return w


@dataclass(frozen=True)
class FrequencyGrid:
    """Quadrature nodes ``f`` [Hz] with fine and coarse (error-estimate) weights [Hz]."""

    f: FloatArray
    weights: FloatArray
    coarse_weights: FloatArray

    @classmethod
    def build(
        cls,
        breaks_hz: list[float],
        f_low: float = F_LOW_HZ,
        f_high: float = F_HIGH_HZ,
        dense_band_hz: tuple[float, float] | None = None,
        points_per_decade: float = 200.0,
        dense_points_per_decade: float = 1600.0,
    ) -> FrequencyGrid:
        """Segments between ``f_low``, ``f_high``, the ``breaks_hz`` and the dense band edges."""
        edges = {f_low, f_high}
        edges.update(b for b in breaks_hz if f_low < b < f_high)
        if dense_band_hz is not None:
            edges.update(min(max(b, f_low), f_high) for b in dense_band_hz)
        ordered = sorted(edges)
        fs, ws, cs = [], [], []
        for a, b in itertools.pairwise(ordered):
            dense = dense_band_hz is not None and dense_band_hz[0] <= a and b <= dense_band_hz[1]
            f, w = _simpson_log(a, b, dense_points_per_decade if dense else points_per_decade)
            h = math.log(f[1] / f[0])
            fs.append(f)
            ws.append(w)
            cs.append(_coarse_weights(f.size, h) * f)
        return cls(np.concatenate(fs), np.concatenate(ws), np.concatenate(cs))


@dataclass(frozen=True)
class CostModel:
    """A quarter car on a road with everything that does not depend on the strut precomputed.

    ``evaluate(network)`` costs one pass of complex arithmetic over the grid (~4000 points).
    """

    car: QuarterCar = field(default_factory=QuarterCar)
    road: Road = field(default_factory=Road)
    grid: FrequencyGrid | None = None
    _s: npt.NDArray[np.complex128] = field(init=False, repr=False)
    _comfort_kernel: FloatArray = field(init=False, repr=False)
    _tire_kernel: FloatArray = field(init=False, repr=False)
    _grid: FrequencyGrid = field(init=False, repr=False)

    def __post_init__(self) -> None:
        grid = self.grid or default_grid(self.car, self.road)
        f = grid.f
        sg = self.road.psd(f)
        object.__setattr__(self, "_grid", grid)
        object.__setattr__(self, "_s", 2j * np.pi * f)
        # (2 pi f)^4 |Q2631|^2 Sg and kt^2 Sg: the strut-independent factors of Eq 3.13 / 3.7.
        object.__setattr__(self, "_comfort_kernel", (2 * np.pi * f) ** 4 * wk_gain(f) ** 2 * sg)
        object.__setattr__(self, "_tire_kernel", self.car.tire_stiffness**2 * sg)

    @property
    def frequency_grid(self) -> FrequencyGrid:
        """The quadrature grid in use."""
        return self._grid

    def evaluate(self, network: Network) -> Costs:
        """Both costs of the strut ``network`` (the full strut admittance, main spring included)."""
        s = self._s
        y = network.admittance(s)
        hs2 = np.abs(self.car.h_sprung(s, y)) ** 2
        ht2 = np.abs(self.car.h_tire(s, y)) ** 2
        g = self._grid
        a2 = float(g.weights @ (self._comfort_kernel * hs2))
        f2 = float(g.weights @ (self._tire_kernel * ht2))
        a2c = float(g.coarse_weights @ (self._comfort_kernel * hs2))
        f2c = float(g.coarse_weights @ (self._tire_kernel * ht2))
        if not (math.isfinite(a2) and math.isfinite(f2)) or a2 <= 0.0 or f2 <= 0.0:
            return Costs(math.inf, math.inf, math.inf, math.inf)
        return Costs(
            comfort=math.sqrt(a2),
            tire=math.sqrt(f2),
            comfort_rel_error=abs(a2 - a2c) / a2 / 2.0,  # of the RMS, hence the /2
            tire_rel_error=abs(f2 - f2c) / f2 / 2.0,
        )


def default_grid(car: QuarterCar, road: Road) -> FrequencyGrid:
    """Grid dense from 0.2 Hz to three times the wheel-hop frequency ``sqrt(kt/mu)/(2 pi)``.

    That band holds the body mode and the wheel hop for any strut stiffer than nothing; the
    road's slope break is a node so the kink in Sg does not cost accuracy.
    """
    wheel_hop = math.sqrt(car.tire_stiffness / car.unsprung_mass) / (2.0 * math.pi)
    return FrequencyGrid.build(
        breaks_hz=[road.break_hz], dense_band_hz=(0.2, min(F_HIGH_HZ, 3.0 * wheel_hop))
    )
