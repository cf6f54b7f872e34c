# Edge-refiner training data with other scope placements and another incision
# (set c of four, seeds 309-312): the shipped refiner leans into the shaft
# where its side is only a little brighter than the surround, most on scenes
# whose scope and incision it never saw (models/README.md, "Not good enough
# yet", point 5): the light rides on the scope, so where the shaft's lit and
# shadowed sides fall depends on the scope's place and the shaft's direction,
# and the eight training scopes with their three incisions cover few of
# those. Four new scopes here, none within 20 deg of azimuth of the test sets'
# scope, and an incision 70+ mm from the test sets'; 160 frames per scope (640).
#   ./build/lapose generate --config configs/train-edges-geometry-c.yaml --out data/train-edges-geometry-c
frames: 160
seed: 311
sequence_frames: 40
fps: 5.0
image_width: 1920
image_height: 1080
appearance:
  backgrounds: ["suturing_pad", "cholecystectomy", "abdomen", "plain_screen"]
  tool_absent_probability: 0.0
  instrument_variety: 0.5
motion:
  speed_mm_s: 25.0
  roll_amplitude_deg: 90.0
workspace:
  incision_mm: [-110.0, 80.0, 190.0]
output:
  write_yolo: false
scopes:
  - {azimuth_deg: -170.0, elevation_deg: 54.0, distance_mm: 92.0, roll_deg: 14.0, hfov_deg: 80.0, distortion: [-0.07, 0.01, 0.0, 0.0, 0.0]}
  - {azimuth_deg: -60.0, elevation_deg: 66.0, distance_mm: 120.0, roll_deg: -4.0, hfov_deg: 64.0}
  - {azimuth_deg: 20.0, elevation_deg: 48.0, distance_mm: 100.0, roll_deg: 20.0, hfov_deg: 76.0, distortion: [-0.11, 0.03, 0.0, 0.0, 0.0]}
  - {azimuth_deg: 155.0, elevation_deg: 62.0, distance_mm: 110.0, roll_deg: -12.0, hfov_deg: 70.0}
