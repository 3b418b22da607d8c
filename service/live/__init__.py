"""The live 3D view (Foxglove WebSocket protocol) and MCAP recordings of a daemon flight."""
