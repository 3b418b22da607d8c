"""``tacguide demo`` and ``tacguide report``: the thesis scenes flown by the deployed processes.

    scenes.py    the four scenes and the two flights of each
    flights.py   one flight: ``tacguide sitl`` + ``tacguide run`` over loopback UDP
    metrics.py   a flight's figures from its tlog, the SITL's status lines and the daemon's log
    record.py    metrics.json: what it names, recomputing it, comparing it
    picture.py   the scene pictures and the overview
    runner.py    all of it, side by side, and the summary table
"""
