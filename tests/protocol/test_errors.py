"""Every protocol codec's error is a ProtocolError (one family to catch), and a ValueError."""

import importlib
import inspect
import pkgutil

import protocol
from protocol.errors import ProtocolError


def test_every_protocol_error_is_a_protocol_error():
    found = {}
    for info in pkgutil.iter_modules(protocol.__path__):
        module = importlib.import_module(f"protocol.{info.name}")
        for name, obj in inspect.getmembers(module, inspect.isclass):
            if issubclass(obj, Exception) and obj.__module__ == module.__name__:
                found[name] = obj
    assert {"MavlinkError", "OdometryError", "ViconError", "PointCloudError", "ModeError"} <= set(
        found
    )
    for name, cls in found.items():
        assert issubclass(cls, ProtocolError), name
    assert issubclass(ProtocolError, ValueError)
