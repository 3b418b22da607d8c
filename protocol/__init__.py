"""Sans-I/O codecs and link state machines: MAVLink, motion capture, map payloads, worlds."""
