"""The daemon's hook: a ``[live]`` section and a world -> the runner's ``on_tick`` (or None).

    view = attach_live_view(core, cfg.live, world, log_dir=cfg.log.dir, scene=world.name)
    run_daemon(core, ..., on_tick=view)   ...   finally: view.close()

The server runs when ``enabled``; the recording when ``record`` and a directory is known
(``mcap_dir``, else ``log_dir``: beside the tlog). Neither: None (no thread, no socket).
``core`` is not read yet (the view reads it at every tick); it is taken so that the call site
does not change when the view needs something from it at start. Raises ``LiveError`` (a port
in use, a recording that exists): one line for the command to print before exiting 2.
"""

from __future__ import annotations

from service.live.config import LiveSection
from service.live.track import recording_path
from service.live.view import LiveView


def attach_live_view(core, cfg: LiveSection, world, *, log_dir: str = "",
                     scene: str | None = None) -> LiveView | None:
    directory = cfg.mcap_dir or log_dir
    path = recording_path(directory, scene or world.name) if cfg.record and directory else None
    if not cfg.enabled and path is None:
        return None
    return LiveView(world, host=cfg.host, port=cfg.port, serve=cfg.enabled, mcap_path=path,
                    scene_name=scene or world.name)
