"""Pure geometry: rigid transforms, rotations and pinhole cameras. Imports nothing of ours."""
