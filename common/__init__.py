"""What every layer may import: world geometry, rotations and frames (the vehicle description
to follow). Nothing here imports guidance, protocol, sitl or service."""
