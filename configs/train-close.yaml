# Detector training frames with the scope close to the tool (an experiment,
# not in the recipe; models/README.md, "Close-up frames in a third cycle").
# The four scopes of configs/train-a.yaml moved to 55-65 mm from a 40 mm
# cube and aimed 9-25 mm away from an incision no other set uses, so that
# the head looks long and the shaft leaves the frame soon after it, as on
# configs/detector-test-close.yaml (whose placement, seed and incision it
# does not share). About a quarter of the frames show no tip (the view
# aimed past it): they train as tool-free frames.
#   ./build/lapose generate --config configs/train-close.yaml --out data/train-close
frames: 400
seed: 131
sequence_frames: 40
fps: 5.0
image_width: 960
image_height: 540
appearance:
  backgrounds: ["suturing_pad", "cholecystectomy", "abdomen", "plain_screen"]
  tool_absent_probability: 0.06
motion:
  speed_mm_s: 25.0
  roll_amplitude_deg: 90.0
workspace:
  incision_mm: [100.0, 90.0, 190.0]
  cube_size_mm: 40.0
output:
  write_yolo: false
scopes:
  - {azimuth_deg: -75.0, elevation_deg: 58.0, distance_mm: 60.0, roll_deg: 0.0, hfov_deg: 70.0, distortion: [-0.12, 0.03, 0.0, 0.0, 0.0], look_at_offset_mm: [-18.6, -16.7, 0.0]}
  - {azimuth_deg: 10.0, elevation_deg: 62.0, distance_mm: 65.0, roll_deg: 8.0, hfov_deg: 60.0, look_at_offset_mm: [-12.0, -10.8, 0.0]}
  - {azimuth_deg: 80.0, elevation_deg: 50.0, distance_mm: 55.0, roll_deg: -6.0, hfov_deg: 84.0, distortion: [-0.06, 0.01, 0.0, 0.0, 0.0], look_at_offset_mm: [-18.6, -16.7, 0.0]}
  - {azimuth_deg: -160.0, elevation_deg: 66.0, distance_mm: 62.0, roll_deg: 20.0, hfov_deg: 64.0, look_at_offset_mm: [-7.0, -6.0, 0.0]}
