defaults:
  - robot_schema
  - _self_

# kinematic stand-in for the 3-cm Rovable (SPEC 2-3)
n: 4
radius_m: 0.015
speed_mps: 0.0276816
track_m: 0.027
sensor_range_mm: 150.0
sensor_noise_mm: 2.0
heading: cardinal
