# Selection set for the detector recipe's seeds (scripts/train-detector.sh):
# the recipe trains the detector under several seeds and keeps the one whose
# poses are best here. Apart from every training and test set: two scopes,
# an incision point and a seed that no other config uses, half the
# sequences with their own instrument (finish and head), so that choosing on
# it does not tune the model to any set it is later measured on.
#   ./build/lapose generate --config configs/detector-select.yaml --out data/detector-select
#   /usr/bin/python3 train/select_detector.py --data data/detector-select --candidate runs/detector-s7 ...
frames: 240
seed: 9501
sequence_frames: 40
fps: 10.0
image_width: 1920
image_height: 1080
appearance:
  backgrounds: ["suturing_pad", "cholecystectomy", "abdomen"]
  paths: ["circle", "sinusoid"]
  schedule: "grid"
  instrument_variety: 0.5
workspace:
  incision_mm: [-80.0, 60.0, 190.0]
scopes:
  - {azimuth_deg: -45.0, elevation_deg: 60.0, distance_mm: 110.0, roll_deg: 15.0, hfov_deg: 72.0, distortion: [-0.08, 0.02, 0.0, 0.0, 0.0], circular_field_probability: 0.0}
  - {azimuth_deg: 110.0, elevation_deg: 64.0, distance_mm: 120.0, roll_deg: -8.0, hfov_deg: 66.0, circular_field_probability: 0.0}
