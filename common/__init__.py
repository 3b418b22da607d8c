"""What every layer may import: world geometry (world.py, worlds/), rotations and frames
(rotations.py), the vehicle description (vehicle.py, vehicles/), the JSON resource loader and
the field checks they share. Nothing here imports guidance, protocol, sitl or service
(tests/test_layers.py)."""
