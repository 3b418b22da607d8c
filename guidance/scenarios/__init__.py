"""Closed-loop scenarios of the thesis, run on the linear model (sans-I/O, deterministic).

``guidance.scenarios.box``: the 8 ft box room of section 4.3 (figures 4.1-4.3).
``guidance.scenarios.lwall``: the L-wall flights of section 6.4 with the whole stack;
``guidance.scenarios.watched``: the same, hiding from observers (issue 14), with exposure.
"""
