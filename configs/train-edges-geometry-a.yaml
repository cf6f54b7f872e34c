# Edge-refiner training data with other scope placements and another incision
# (set a of four, seeds 309-312): the shipped refiner leans into the shaft
# where its side is only a little brighter than the surround, most on scenes
# whose scope and incision it never saw (models/README.md, "Not good enough
# yet", point 5): the light rides on the scope, so where the shaft's lit and
# shadowed sides fall depends on the scope's place and the shaft's direction,
# and the eight training scopes with their three incisions cover few of
# those. Four new scopes here, none within 20 deg of azimuth of the test sets'
# scope, and an incision 70+ mm from the test sets'; 160 frames per scope (640).
#   ./build/lapose generate --config configs/train-edges-geometry-a.yaml --out data/train-edges-geometry-a
frames: 160
seed: 309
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
  incision_mm: [-100.0, -60.0, 190.0]
output:
  write_yolo: false
scopes:
  - {azimuth_deg: -140.0, elevation_deg: 60.0, distance_mm: 110.0, roll_deg: 10.0, hfov_deg: 68.0, distortion: [-0.08, 0.02, 0.0, 0.0, 0.0]}
  - {azimuth_deg: -40.0, elevation_deg: 52.0, distance_mm: 95.0, roll_deg: -15.0, hfov_deg: 78.0}
  - {azimuth_deg: 30.0, elevation_deg: 70.0, distance_mm: 125.0, roll_deg: 5.0, hfov_deg: 62.0, distortion: [-0.05, 0.01, 0.0, 0.0, 0.0]}
  - {azimuth_deg: 170.0, elevation_deg: 56.0, distance_mm: 100.0, roll_deg: 18.0, hfov_deg: 74.0}
