"""Oxford RobotCar: strict readers of the raw on-disk formats (formats.md Part A)."""
