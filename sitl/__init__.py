"""The simulated vehicle: nonlinear physics, a PX4-like autopilot, and its MAVLink endpoint.

Sans-I/O and deterministic: the clock is a parameter and no module here opens a socket.
"""
