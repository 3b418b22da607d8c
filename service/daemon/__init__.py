"""The guidance daemon (`tacguide run`): its configuration (config.py), parts (build.py),
mission (mission.py), clocks (schedule.py) and logic (core.py) are sans-I/O; runner.py is the
asyncio adapter that owns the sockets, the threads and the wall clock."""
