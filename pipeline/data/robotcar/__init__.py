"""Oxford RobotCar: strict readers of the raw on-disk formats (docs/reference/raw_formats.md Part A)."""
