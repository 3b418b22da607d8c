"""Guidance algorithms: pure, deterministic, sans-I/O.

Arrays and dataclasses in, dataclasses out; time is always a parameter.
Frames are NED (world) and FRD (body), units SI.
"""
