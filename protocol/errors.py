"""The protocol package's errors: every malformed message or bad argument a codec meets.

ProtocolError(ValueError) is the base; each codec names its own subclass (MavlinkError,
OdometryError, ViconError, PointCloudError, ModeError), so a caller catches one family.
"""


class ProtocolError(ValueError):
    """Bytes or arguments a protocol codec cannot accept; the message says which and why."""
