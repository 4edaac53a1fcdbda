"""Dataset readers: raw on-disk formats of Oxford RobotCar and nuScenes."""
