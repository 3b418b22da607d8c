"""The companion computer's side of the link to the autopilot, sans-I/O: pose sources
(pose_sources.py), setpoint kinds (setpoint_kinds.py), the MAVLink link (link.py). Used by the
daemon, the in-process SITL flight and the tests alike."""
