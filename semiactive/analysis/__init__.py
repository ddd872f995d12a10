"""Frequency-domain analysis of suspension struts on a quarter car (thesis chapter 3).

``network`` (springs, dampers, inerters, shunted motors), ``struts`` (Y1-Y5, YS1, YS2),
``quarter_car`` (Eq 2.21-2.23, the road), ``costs`` (Eq 3.7, 3.13), ``optimize``, ``sweep``,
``pareto``, ``fallback`` (passive failsafe current), ``plots``; see docs/analysis.md.
"""
