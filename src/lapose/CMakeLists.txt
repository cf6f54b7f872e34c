# One library; one folder per area. Tests sit beside the sources they test.
set(LAPOSE_SOURCES
  util/config.cc
  util/progress.cc
  util/memory.cc
  camera/camera.cc
  camera/working_resolution.cc
  synth/tool_model.cc
  synth/motion.cc
  synth/background.cc
  synth/renderer.cc
  synth/generator.cc
  dataset/dataset.cc
  calibrate/calibrate.cc
  annotate/annotate.cc
  pixel_detection/pixel_detection.cc
  pixel_detection/fast_layers.cc
  pixel_detection/area_resize.cc
  pose_estimation/incision.cc
  pose_estimation/depth_smoothing.cc
  pose_estimation/pose_estimation.cc
  contour_detection/contour_detection.cc
  edge_detection/edge_detection.cc
  edge_detection/edge_refiner.cc
  tip_detection/tip_detection.cc
  eval/evaluation.cc
  tracker/frame_source.cc
  tracker/tracker.cc
  tracker/outputs.cc
  tracker/igtl_server.cc
  metrics/metrics.cc
  metrics/report.cc
  eval/plots.cc
)
add_library(lapose_lib ${LAPOSE_SOURCES})
target_include_directories(lapose_lib PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_include_directories(lapose_lib SYSTEM PUBLIC ${OpenIGTLink_INCLUDE_DIRS})
target_link_directories(lapose_lib PUBLIC ${OpenIGTLink_LIBRARY_DIRS})
target_link_libraries(lapose_lib PUBLIC ${OpenCV_LIBS} Eigen3::Eigen nlohmann_json::nlohmann_json Threads::Threads
                      ${OpenIGTLink_LIBRARIES} qhull_r)
target_compile_definitions(lapose_lib PUBLIC LAPOSE_VERSION="${PROJECT_VERSION}"
                           PRIVATE LAPOSE_MODEL_DIR="${PROJECT_SOURCE_DIR}/models")
set_target_properties(lapose_lib PROPERTIES OUTPUT_NAME lapose)

if(LAPOSE_BUILD_TESTS)
  set(LAPOSE_TESTS
    util/config_test.cc
    util/memory_test.cc
    camera/camera_test.cc
    synth/tool_model_test.cc
    synth/motion_test.cc
    synth/renderer_test.cc
    synth/generator_test.cc
    dataset/dataset_test.cc
    calibrate/calibrate_test.cc
    annotate/annotate_test.cc
    pose_estimation/incision_test.cc
    pose_estimation/depth_smoothing_test.cc
    pose_estimation/pose_estimation_test.cc
    contour_detection/contour_detection_test.cc
    tip_detection/tip_detection_test.cc
    edge_detection/edge_detection_test.cc
    eval/evaluation_test.cc
    pixel_detection/pixel_detection_test.cc
    pixel_detection/fast_layers_test.cc
    pixel_detection/area_resize_test.cc
    tracker/tracker_test.cc
    pixel_detection/shipped_model_test.cc
    tracker/igtl_server_test.cc
    metrics/metrics_test.cc
  )
  add_executable(lapose_tests ${LAPOSE_TESTS})
  target_link_libraries(lapose_tests PRIVATE lapose_lib GTest::gtest_main)
  gtest_discover_tests(lapose_tests DISCOVERY_TIMEOUT 60
                       PROPERTIES ENVIRONMENT "OPENCV_LOG_LEVEL=ERROR")
endif()

if(LAPOSE_BUILD_TESTS)
  # The trainer, ONNX export and PyTorch-vs-C++ parity, end to end (needs
  # Debian's python3-torch and python3-onnx; scripts/install-deps.sh).
  add_test(NAME DetectorTrainingSmokeAndParity
           COMMAND bash ${PROJECT_SOURCE_DIR}/train/smoke_test.sh $<TARGET_FILE:lapose>)
  set_tests_properties(DetectorTrainingSmokeAndParity PROPERTIES TIMEOUT 900 ENVIRONMENT "OPENCV_LOG_LEVEL=ERROR")
  # The shipped models' recipe, scripts/train-detector.sh, run whole at a
  # few frames and steps into a scratch folder, then twice more resuming on
  # it (one candidate; no seed passing the guard): 2 min 20 s in the CI
  # run here, 5.5 min beside a training run, so the time limit has room.
  add_test(NAME DetectorRecipeEndToEnd
           COMMAND bash ${PROJECT_SOURCE_DIR}/train/recipe_smoke_test.sh $<TARGET_FILE:lapose>)
  set_tests_properties(DetectorRecipeEndToEnd PROPERTIES TIMEOUT 1200 ENVIRONMENT "OPENCV_LOG_LEVEL=ERROR")
  # train/eval_invivo.py --track (the whole pipeline scored in 2D, as on the
  # real in-vivo frames) on generated frames with annotations from their truth.
  add_test(NAME InvivoScorerOnKnownFrames
           COMMAND bash ${PROJECT_SOURCE_DIR}/train/eval_invivo_test.sh $<TARGET_FILE:lapose>)
  set_tests_properties(InvivoScorerOnKnownFrames PROPERTIES TIMEOUT 300 ENVIRONMENT "OPENCV_LOG_LEVEL=ERROR")
  # The YOLO-style detector contract (docs/detector.md): stand-in models of
  # both output layouts exported by PyTorch, decoded through lapose detect.
  add_test(NAME YoloDetectorContract
           COMMAND bash ${PROJECT_SOURCE_DIR}/train/yolo_contract_test.sh $<TARGET_FILE:lapose>)
  set_tests_properties(YoloDetectorContract PROPERTIES TIMEOUT 300 ENVIRONMENT "OPENCV_LOG_LEVEL=ERROR")
  # train/compare_models.py (the recipe's check of each new file against the
  # shipped one): every verdict and exit status on known copies.
  add_test(NAME ModelComparison COMMAND bash ${PROJECT_SOURCE_DIR}/train/compare_models_test.sh)
  set_tests_properties(ModelComparison PROPERTIES TIMEOUT 120)
endif()

if(LAPOSE_BUILD_TESTS)
  # lapose track --two-pass --smooth-depth-s through the CLI: the same poses as
  # lapose eval with the matching flags, and misuse of both refused with a message.
  add_test(NAME TrackRecordingFlagsCli
           COMMAND bash ${PROJECT_SOURCE_DIR}/src/exe/track_cli_test.sh $<TARGET_FILE:lapose>)
  set_tests_properties(TrackRecordingFlagsCli PROPERTIES TIMEOUT 300 ENVIRONMENT "OPENCV_LOG_LEVEL=ERROR")
  # lapose train's flags reach scripts/train-detector.sh as its settings
  # (a stand-in recipe), and misuse is refused before anything runs.
  add_test(NAME TrainCommandCli COMMAND bash ${PROJECT_SOURCE_DIR}/src/exe/train_cli_test.sh $<TARGET_FILE:lapose>)
  set_tests_properties(TrainCommandCli PROPERTIES TIMEOUT 60)
  # The README's main job, lapose demo, on a shorter clip: its outputs, its
  # errors within the pose targets, and the skills report.
  add_test(NAME DemoEndToEnd COMMAND bash ${PROJECT_SOURCE_DIR}/src/exe/demo_cli_test.sh $<TARGET_FILE:lapose>)
  set_tests_properties(DemoEndToEnd PROPERTIES TIMEOUT 300 ENVIRONMENT "OPENCV_LOG_LEVEL=ERROR")
endif()

if(LAPOSE_BUILD_TESTS)
  # report.html rendered by headless Chromium; screenshots land in build/report_screenshots/.
  add_test(NAME ReportRendersInChromium
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/metrics/report_browser_test.sh $<TARGET_FILE:lapose>
                   ${PROJECT_BINARY_DIR}/report_screenshots)
  set_tests_properties(ReportRendersInChromium PROPERTIES TIMEOUT 600)
endif()
