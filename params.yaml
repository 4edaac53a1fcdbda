# PromptMono parameters: the single source of truth (parsed by pipeline/config.py; unknown keys are
# errors). Override with `promptmono <stage> --set key=value` or `dvc exp run -S key=value`.

synth:
  # The embedded synthetic driving world (issue 2). Same seed -> byte-identical raw trees.
  seed: 0
  profile: default          # which entry of `profiles` `dvc repro` renders
  workers: 2                # processes; outputs do not depend on it
  world:                    # street layout (metres); ranges are [low, high] of uniform draws
    road_half_width_m: 6.0  # 3.5 m lane + 2 m parking strip (+ 0.5 m) each side of the centre line
    pavement_width_m: 3.5
    kerb_height_m: 0.14
    curve_amplitude_m: 14.0 # gentle turns: min curve radius ~ 300 m
    curve_wavelength_m: 420.0
    building_width_m: [7.0, 22.0]
    building_depth_m: [8.0, 16.0]
    building_height_m: [6.0, 22.0]
    building_setback_m: [0.3, 5.0]
    building_gap_m: [0.0, 5.0]
    parked_car_probability: 0.55
    lamp_spacing_m: 28.0
    trees_per_lamp_gap: 2
    moving_cars_per_km: 14.0
    moving_speed_mps: [7.0, 13.0]
    oncoming_lane_offset_m: 1.75
    moving_span_m: 300.0
    margin_m: 220.0
  drive:
    speed_mps: [5.0, 15.0]  # urban driving (issue 2)
    speed_period_s: 9.0
    lane_offset_m: -1.75    # right-hand lane centre
    camera_height_m: 1.5
    yaw_wobble_rad: 0.006
    pitch_wobble_rad: 0.003
  profiles:
    tiny:                   # for tests: a few frames of everything, <= 20 s on 2 cores
      render_scale: 0.2
      robotcar:
        chunks: 6
        frames_per_chunk: 3
        lidar_margin_s: 4.5 # covers the +-4 s GT accumulation window
      nuscenes:
        scenes_per_condition: {train: 1, val: 1}
        keyframes_per_scene: 2
        lidar_azimuth_steps: 542
    default:                # the demo: <= 3 min on 2 cores
      render_scale: 0.4
      robotcar:
        chunks: 6
        frames_per_chunk: 30
        lidar_margin_s: 5.0
        stop_s: 0.8         # a short stop in chunk 2 (training) so static-frame filtering has work to do
      nuscenes:
        scenes_per_condition: {train: 2, val: 1}
        keyframes_per_scene: 6
        lidar_azimuth_steps: 1084
