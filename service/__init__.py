"""The I/O side: the console script, asyncio adapters, sockets and zenoh sessions."""
