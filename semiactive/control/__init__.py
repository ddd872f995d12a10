"""semiactive.control: the pure control core (numbers in, numbers out; see docs/control.md).

Modules: :mod:`~.estimator` (Fig 4.5, Eq 4.4, Eq 5.1), :mod:`~.adaptation` (section 4.4.1),
:mod:`~.controllers` (Eq 2.29-2.33, 4.8, 4.10, 4.11), :mod:`~.damper_map` (section 5.3 map, its
inverse and the calibration file format), :mod:`~.damper_model` (analytic MR damper, default
map), :mod:`~.pipeline` (one control cycle per corner / per vehicle), :mod:`~.filters`.
"""
