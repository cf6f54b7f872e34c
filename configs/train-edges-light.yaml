# Training data for the learned edge refiner under many light placements:
# configs/train-edges.yaml's eight scopes, phantoms and incision, each
# sequence with its scope's light somewhere within 8 mm of the lens
# (appearance.light_offset_jitter_mm about render.light_offset_mm [0, 0, 0];
# the renderer's default, which every other set keeps, is (5, -4, 0) mm).
# Why: a model trained under one light placement learns it (the unseen scope
# with its light at the lens: tip 0.9 mm too near; models/README.md).
# 160 frames per scope (1,280) in sequences of 8, so 20 light placements; seed 315.
#   ./build/lapose generate --config configs/train-edges-light.yaml --out data/train-edges-light
frames: 160
seed: 315
sequence_frames: 8
fps: 5.0
image_width: 1920
image_height: 1080
appearance:
  backgrounds: ["suturing_pad", "cholecystectomy", "abdomen", "plain_screen"]
  tool_absent_probability: 0.0
  instrument_variety: 0.5
  light_offset_jitter_mm: 8.0
motion:
  speed_mm_s: 25.0
  roll_amplitude_deg: 90.0
workspace:
  incision_mm: [20.0, 110.0, 190.0]
output:
  write_yolo: false
scopes:
  - {azimuth_deg: -75.0, elevation_deg: 58.0, distance_mm: 105.0, roll_deg: 0.0, hfov_deg: 70.0, distortion: [-0.12, 0.03, 0.0, 0.0, 0.0]}
  - {azimuth_deg: 10.0, elevation_deg: 62.0, distance_mm: 120.0, roll_deg: 8.0, hfov_deg: 60.0}
  - {azimuth_deg: 80.0, elevation_deg: 50.0, distance_mm: 90.0, roll_deg: -6.0, hfov_deg: 84.0, distortion: [-0.06, 0.01, 0.0, 0.0, 0.0]}
  - {azimuth_deg: -160.0, elevation_deg: 66.0, distance_mm: 140.0, roll_deg: 20.0, hfov_deg: 64.0, look_at_offset_mm: [10.0, -8.0, 0.0]}
  - {azimuth_deg: -100.0, elevation_deg: 55.0, distance_mm: 100.0, roll_deg: -10.0, hfov_deg: 72.0, distortion: [-0.10, 0.02, 0.0, 0.0, 0.0]}
  - {azimuth_deg: 40.0, elevation_deg: 68.0, distance_mm: 130.0, roll_deg: 4.0, hfov_deg: 62.0}
  - {azimuth_deg: 150.0, elevation_deg: 48.0, distance_mm: 85.0, roll_deg: 14.0, hfov_deg: 80.0, distortion: [-0.04, 0.0, 0.0, 0.0, 0.0]}
  - {azimuth_deg: -30.0, elevation_deg: 75.0, distance_mm: 115.0, roll_deg: -25.0, hfov_deg: 68.0, look_at_offset_mm: [-8.0, 6.0, 0.0]}
render:
  light_offset_mm: [0.0, 0.0, 0.0]
