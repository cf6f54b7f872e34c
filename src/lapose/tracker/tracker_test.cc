#include "lapose/tracker/tracker.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>

#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <set>
#include <thread>

#include "lapose/synth/test_scene.h"
#include "lapose/tracker/bounded_queue.h"
#include "lapose/tracker/outputs.h"
#include "lapose/util/error.h"

namespace lapose {
namespace {
namespace fs = std::filesystem;

TEST(BoundedQueue, KeepNewestDropsTheOldestAndCountsIt) {
  BoundedQueue<int> q(2, BoundedQueue<int>::Policy::kKeepNewest);
  std::optional<int> dropped;
  EXPECT_TRUE(q.Push(1));
  EXPECT_TRUE(q.Push(2));
  EXPECT_TRUE(q.Push(3, &dropped));
  EXPECT_EQ(dropped.value_or(-1), 1);
  EXPECT_EQ(q.drops(), 1);
  int v = 0;
  ASSERT_TRUE(q.Pop(&v));
  EXPECT_EQ(v, 2);
  q.Close();
  ASSERT_TRUE(q.Pop(&v));  // drains what is left after Close
  EXPECT_EQ(v, 3);
  EXPECT_FALSE(q.Pop(&v));
  EXPECT_FALSE(q.Push(4));
}

TEST(BoundedQueue, BlockingPolicyLosesNothing) {
  BoundedQueue<int> q(1, BoundedQueue<int>::Policy::kBlock);
  std::thread producer([&] {
    for (int i = 0; i < 500; ++i) q.Push(i);
    q.Close();
  });
  int v = 0, expected = 0;
  while (q.Pop(&v)) EXPECT_EQ(v, expected++);
  producer.join();
  EXPECT_EQ(expected, 500);
  EXPECT_EQ(q.drops(), 0);
}

// Ground-truth points looked up by the frame's content, so that the
// detector is right whichever frames the live mode drops.
class LookupDetector final : public PixelDetector {
 public:
  void Add(const cv::Mat& bgr, const GroundTruthRow& gt) {
    PixelDetection d;
    for (int k = 0; k < 5; ++k)
      if (gt.points[k].present) d.points[k] = {{gt.points[k].u_px, gt.points[k].v_px}, 0.9, true};
    table_[Key(bgr)] = d;
  }
  // A second instrument's tip in this frame (the table entry must exist).
  void AddOtherTip(const cv::Mat& bgr, const cv::Point2d& px) { table_.at(Key(bgr)).other_tips.push_back({px, 0.5, true}); }
  PixelDetection Detect(const cv::Mat& bgr) override {
    auto it = table_.find(Key(bgr));
    return it == table_.end() ? PixelDetection() : it->second;
  }
  double point_spacing_mm() const override { return 10.0; }
  std::string Describe() const override { return "lookup"; }

 private:
  static uint64_t Key(const cv::Mat& m) {
    uint64_t h = 1469598103934665603ull ^ (static_cast<uint64_t>(m.cols) << 20 | m.rows);
    for (int y = 0; y < m.rows; y += 7) {
      const uint8_t* p = m.ptr<uint8_t>(y);
      for (int x = 0; x < m.cols * 3; x += 13) h = (h ^ p[x]) * 1099511628211ull;
    }
    return h;
  }
  std::map<uint64_t, PixelDetection> table_;
};

struct Scene {
  std::vector<TestFrame> frames;
  CameraModel camera;
};
const Scene& TestScene() {
  static Scene s = [] {
#if defined(__SANITIZE_THREAD__)
    // OpenCV's worker pool (TBB) is not instrumented: ThreadSanitizer cannot
    // see its synchronisation and reports races inside it. Run it inline, so
    // that every access the tracker's own threads make is checked.
    cv::setNumThreads(0);
#endif
    Scene sc;
    sc.frames = CleanTestFrames(14, 77, &sc.camera);
    return sc;
  }();
  return s;
}

TrackerOptions TestOptions(const std::string& mode) {
  TrackerOptions o;
  o.mode = mode;
  o.geometry.contour.variant = ContourVariant::kCannyChroma;
  o.geometry.edges.impl = EdgeSearchImpl::kMap;
  return o;
}

std::vector<TrackRecord> RunOn(const TrackerOptions& o, const std::vector<cv::Mat>& frames, TrackSummary* summary) {
  auto det = std::make_unique<LookupDetector>();
  const Scene& sc = TestScene();
  for (const auto& f : sc.frames) det->Add(f.bgr, f.gt);
  Tracker t(o, sc.camera, std::move(det));
  auto src = MemoryFrameSource(frames, 30.0);
  std::vector<TrackRecord> out;
  *summary = t.Run(*src, [&](const TrackRecord& r, const cv::Mat&) { out.push_back(r); });
  return out;
}

TEST(Tracker, OfflineProcessesEveryFrameInOrderWithAccuratePoses) {
  const Scene& sc = TestScene();
  ASSERT_GE(sc.frames.size(), 8u);
  std::vector<cv::Mat> frames;
  for (const auto& f : sc.frames) frames.push_back(f.bgr);
  TrackSummary s;
  const auto recs = RunOn(TestOptions("offline"), frames, &s);
  ASSERT_EQ(recs.size(), frames.size());
  EXPECT_EQ(s.frames_dropped, 0);
  int ok = 0;
  std::vector<double> pose_point_err_px;
  for (size_t i = 0; i < recs.size(); ++i) {
    EXPECT_EQ(recs[i].frame_id, static_cast<int64_t>(i));
    EXPECT_GE(recs[i].latency_ms, recs[i].detect_ms);
    if (recs[i].status != "ok") continue;
    ++ok;
    EXPECT_LT((recs[i].tip_in_cam_mm - sc.frames[i].gt.tip_in_cam_mm).norm(), 3.0) << i;
    // All five points as the pose places them, against the true ones (the
    // test frames' spacing is the lookup detector's, 10 mm).
    for (int k = 0; k < 5; ++k) {
      const auto& t = sc.frames[i].gt.points[k];
      if (!recs[i].pose_points_px[k] || !t.present) continue;
      pose_point_err_px.push_back(std::hypot(recs[i].pose_points_px[k]->x - t.u_px, recs[i].pose_points_px[k]->y - t.v_px));
    }
    // A true point outside the frame is never placed there.
    for (int k = 0; k < 5; ++k)
      if (recs[i].pose_points_px[k]) {
        EXPECT_GE(recs[i].pose_points_px[k]->x, 0.0);
        EXPECT_LE(recs[i].pose_points_px[k]->x, frames[i].cols - 1.0);
      }
  }
  EXPECT_GE(ok, static_cast<int>(recs.size()) - 1);
  ASSERT_GE(pose_point_err_px.size(), 3u * ok);
  std::sort(pose_point_err_px.begin(), pose_point_err_px.end());
  RecordProperty("pose_point_median_px", std::to_string(pose_point_err_px[pose_point_err_px.size() / 2]));
  RecordProperty("pose_point_max_px", std::to_string(pose_point_err_px.back()));
  EXPECT_LE(pose_point_err_px[pose_point_err_px.size() / 2], 0.5);  // measured 0.02 px (clean frames, true points)
  EXPECT_EQ(s.frames_with_pose, ok);
}

TEST(Tracker, LiveModeGivesTheOfflinePoseForEveryFrameItProcesses) {
  const Scene& sc = TestScene();
  std::vector<cv::Mat> frames;
  for (int loop = 0; loop < 3; ++loop)
    for (const auto& f : sc.frames) frames.push_back(f.bgr);
  TrackSummary off_s, live_s;
  // Without the incision prior: with it, a pose depends on which earlier
  // frames were measured, and live mode measures fewer. (The detector here
  // looks up the truth: the real one's jump recheck, docs/detector.md, is
  // the other exception.)
  TrackerOptions offline = TestOptions("offline");
  offline.geometry.incision.prior_sigma_deg = 0;
  const auto off = RunOn(offline, frames, &off_s);
  TrackerOptions live = TestOptions("live");
  live.geometry.incision.prior_sigma_deg = 0;
  live.queue_capacity = 1;  // unpaced source, small queues: frames will be dropped
  const auto on = RunOn(live, frames, &live_s);
  EXPECT_EQ(live_s.frames_read, static_cast<int64_t>(frames.size()));
  EXPECT_EQ(live_s.frames_processed + live_s.frames_dropped, live_s.frames_read);
  ASSERT_FALSE(on.empty());
  int64_t prev = -1;
  for (const auto& r : on) {
    EXPECT_GT(r.frame_id, prev);  // in order, each at most once
    prev = r.frame_id;
    const auto& ref = off[r.frame_id];
    EXPECT_EQ(r.status, ref.status);
    if (r.has_pose && ref.has_pose) {
      EXPECT_EQ((r.tip_in_cam_mm - ref.tip_in_cam_mm).norm(), 0.0) << r.frame_id;
    }
  }
}

// The pose thread learns the incision from the poses it measures and, once
// placed, fuses it: flagged per frame, counted and located in the summary.
TEST(Tracker, LearnsTheIncisionFromItsOwnPosesAndUsesIt) {
  const Scene& sc = TestScene();
  std::vector<cv::Mat> frames;
  for (int loop = 0; loop < 6; ++loop)
    for (const auto& f : sc.frames) frames.push_back(f.bgr);
  TrackSummary s;
  const auto recs = RunOn(TestOptions("offline"), frames, &s);
  ASSERT_EQ(recs.size(), frames.size());
  const int n = static_cast<int>(frames.size()), warm_up = IncisionOptions().min_frames;
  ASSERT_GT(n, warm_up + 10);
  int with_prior = 0, first_with_prior = -1;
  for (const auto& r : recs)
    if (r.incision_prior) {
      ++with_prior;
      if (first_with_prior < 0) first_with_prior = static_cast<int>(r.frame_id);
      EXPECT_EQ(r.status, "ok");
    }
  RecordProperty("frames_with_prior", with_prior);
  EXPECT_EQ(first_with_prior, warm_up);  // from the first frame after the warm-up on ...
  EXPECT_GE(with_prior, n - warm_up - 1);  // ... on (nearly) every frame
  EXPECT_EQ(s.frames_with_incision_prior, with_prior);
  ASSERT_TRUE(s.has_incision);
  // All the scene's frames pivot about one point: the one nearest their true axes.
  Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (const auto& f : sc.frames) {
    const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - f.gt.axis_in_cam * f.gt.axis_in_cam.transpose();
    M += P;
    b += P * f.gt.tip_in_cam_mm;
  }
  const Eigen::Vector3d truth = M.ldlt().solve(b);
  RecordProperty("incision_error_mm", std::to_string((s.incision_in_cam_mm - truth).norm()));
  EXPECT_LT((s.incision_in_cam_mm - truth).norm(), 15.0);
  EXPECT_NE(TrackCsvRow(recs.back()).find(",1,"), std::string::npos);
  EXPECT_NE(TrackJsonLine(recs.back()).find("\"incision_prior\":true"), std::string::npos);
}

// Without the points' spacing (as with the learned detector) and with the
// pair's recheck off, decoyed frames (a dark band under the shaft: a pose
// tens of mm too near) after the warm-up are withheld by
// max_pose_incision_cost, with the reason and their cost, and still learned
// from: the run's incision estimate is the same with the rule and without.
TEST(Tracker, WithholdsAPoseAtOddsWithTheIncisionAndStillLearnsFromIt) {
  const Scene& sc = TestScene();
  auto det = std::make_unique<LookupDetector>();
  std::vector<cv::Mat> frames;
  std::set<int> decoyed;
  for (int loop = 0; loop < 4; ++loop)
    for (size_t i = 0; i < sc.frames.size(); ++i) {
      const TestFrame& f = sc.frames[i];
      if (loop >= 2 && i % 3 == 1) {
        decoyed.insert(static_cast<int>(frames.size()));
        frames.push_back(WithDecoyBand(f));
      } else {
        frames.push_back(f.bgr);
      }
    }
  for (const auto& f : sc.frames) det->Add(f.bgr, f.gt);
  for (const auto& f : sc.frames) det->Add(WithDecoyBand(f), f.gt);
  auto run = [&](double max_cost, TrackSummary* s) {
    TrackerOptions o = TestOptions("offline");
    o.geometry.use_point_spacing = false;
    o.geometry.incision_pair_recheck_cost = 0;
    o.geometry.max_pose_incision_cost = max_cost;
    auto d = std::make_unique<LookupDetector>(*det);
    Tracker t(o, sc.camera, std::move(d));
    auto src = MemoryFrameSource(frames, 30.0);
    std::vector<TrackRecord> out;
    *s = t.Run(*src, [&](const TrackRecord& r, const cv::Mat&) { out.push_back(r); });
    return out;
  };
  TrackSummary s_off, s_on;
  const auto off = run(0, &s_off), on = run(50, &s_on);
  ASSERT_EQ(off.size(), frames.size());
  ASSERT_EQ(on.size(), frames.size());
  int withheld = 0;
  for (size_t i = 0; i < on.size(); ++i) {
    const bool decoy = decoyed.count(static_cast<int>(i)) > 0;
    if (on[i].status == "no_pose" && on[i].reason.find("at odds with the incision") != std::string::npos) {
      ++withheld;
      EXPECT_TRUE(decoy) << "frame " << i;
      EXPECT_GT(on[i].incision_cost, 50.0);
      EXPECT_EQ(off[i].status, "ok");  // without the rule: a pose, far off
      EXPECT_GT((off[i].tip_in_cam_mm - sc.frames[i % sc.frames.size()].gt.tip_in_cam_mm).norm(), 10.0);
      EXPECT_NE(TrackJsonLine(on[i]).find("\"incision_cost\""), std::string::npos);
    } else if (!decoy) {
      EXPECT_EQ(on[i].status, off[i].status) << "frame " << i;
      EXPECT_EQ((on[i].tip_in_cam_mm - off[i].tip_in_cam_mm).norm(), 0.0) << "frame " << i;
    }
  }
  RecordProperty("withheld", withheld);
  EXPECT_GE(withheld, static_cast<int>(decoyed.size()) - 1);
  EXPECT_EQ(s_on.frames_rejected_by_incision, withheld);
  EXPECT_EQ(s_off.frames_rejected_by_incision, 0);
  ASSERT_TRUE(s_on.has_incision && s_off.has_incision);
  EXPECT_EQ((s_on.incision_in_cam_mm - s_off.incision_in_cam_mm).norm(), 0.0);  // learned from alike
}

// Two passes over a recording: the second reads the first's incision, so
// the frames of the warm-up are fused too, and nothing is learned anew.
TEST(Tracker, ASecondPassFusesEveryFrameWithTheFirstPassIncision) {
  const Scene& sc = TestScene();
  std::vector<cv::Mat> frames;
  for (int loop = 0; loop < 6; ++loop)
    for (const auto& f : sc.frames) frames.push_back(f.bgr);
  auto det = std::make_unique<LookupDetector>();
  for (const auto& f : sc.frames) det->Add(f.bgr, f.gt);
  Tracker t(TestOptions("offline"), sc.camera, std::move(det));
  EXPECT_THROW(t.UseIncision(t.learned_incision()), std::logic_error);  // no pass yet
  std::vector<TrackRecord> first, second;
  auto src = MemoryFrameSource(frames, 30.0);
  const TrackSummary s1 = t.Run(*src, [&](const TrackRecord& r, const cv::Mat&) { first.push_back(r); });
  ASSERT_TRUE(s1.has_incision);
  EXPECT_FALSE(s1.incision_from_earlier_pass);
  t.UseIncision(t.learned_incision());
  src = MemoryFrameSource(frames, 30.0);
  const TrackSummary s2 = t.Run(*src, [&](const TrackRecord& r, const cv::Mat&) { second.push_back(r); });
  ASSERT_EQ(first.size(), frames.size());
  ASSERT_EQ(second.size(), frames.size());
  const int warm_up = IncisionOptions().min_frames;
  int fused_early = 0;
  double err_first = 0, err_second = 0;
  for (int i = 0; i < warm_up; ++i) {
    EXPECT_FALSE(first[i].incision_prior) << i;
    if (second[i].status != "ok") continue;
    fused_early += second[i].incision_prior;
    const Eigen::Vector3d& truth = sc.frames[i % sc.frames.size()].gt.axis_in_cam;
    err_first += std::acos(std::clamp(first[i].axis_in_cam.dot(truth), -1.0, 1.0));
    err_second += std::acos(std::clamp(second[i].axis_in_cam.dot(truth), -1.0, 1.0));
  }
  EXPECT_GE(fused_early, warm_up - 1);
  RecordProperty("warm_up_axis_error_deg_first_pass", std::to_string(err_first / warm_up * 180 / M_PI));
  RecordProperty("warm_up_axis_error_deg_second_pass", std::to_string(err_second / warm_up * 180 / M_PI));
  // One prior for the whole stretch: a frame's pose no longer depends on
  // where in the run it comes (the scene repeats every sc.frames.size()
  // frames; in the first pass the prior grows with the run).
  const size_t period = sc.frames.size();
  int same = 0, compared = 0;
  for (size_t i = period; i < second.size(); ++i) {
    if (second[i].status != "ok" || second[i - period].status != "ok") continue;
    ++compared;
    same += (second[i].tip_in_cam_mm - second[i - period].tip_in_cam_mm).norm() == 0.0 &&
            (second[i].axis_in_cam - second[i - period].axis_in_cam).norm() == 0.0;
  }
  EXPECT_GT(compared, static_cast<int>(second.size() - period) - 5);
  EXPECT_EQ(same, compared);
  EXPECT_TRUE(s2.incision_from_earlier_pass);
  EXPECT_EQ(s2.incision_stretches, 1);
  EXPECT_GE(s2.frames_with_incision_prior, static_cast<int64_t>(frames.size()) - 1);
  ASSERT_TRUE(s2.has_incision);
  EXPECT_EQ((s2.incision_in_cam_mm - s1.incision_in_cam_mm).norm(), 0.0);  // read, not relearned
}

TEST(Tracker, ReportsFramesWithoutToolOrWithAnotherSizeAndHoldsTheLastPose) {
  const Scene& sc = TestScene();
  cv::Mat empty(sc.frames[0].bgr.size(), CV_8UC3, cv::Scalar(90, 120, 90));
  cv::Mat small;
  cv::resize(sc.frames[1].bgr, small, cv::Size(), 0.5, 0.5);
  TrackerOptions o = TestOptions("offline");
  o.hold_last_good_frames = 1;
  TrackSummary s;
  const auto recs = RunOn(o, {sc.frames[0].bgr, empty, empty, small}, &s);
  ASSERT_EQ(recs.size(), 4u);
  EXPECT_EQ(recs[0].status, "ok");
  EXPECT_EQ(recs[1].status, "held");  // within the hold: last good pose, flagged
  EXPECT_EQ((recs[1].tip_in_cam_mm - recs[0].tip_in_cam_mm).norm(), 0.0);
  EXPECT_EQ(recs[2].status, "no_tool");
  EXPECT_FALSE(recs[2].has_pose);
  EXPECT_EQ(recs[3].status, "no_tool");  // the lookup has no entry for a resized frame
  EXPECT_EQ(s.frames_held, 1);
}

TEST(Tracker, SaysSoWhenSeveralInstrumentsAreInView) {
  const Scene& sc = TestScene();
  auto det = std::make_unique<LookupDetector>();
  for (const auto& f : sc.frames) det->Add(f.bgr, f.gt);
  det->AddOtherTip(sc.frames[0].bgr, {300, 200});
  Tracker t(TestOptions("offline"), sc.camera, std::move(det));
  auto src = MemoryFrameSource({sc.frames[0].bgr, sc.frames[1].bgr}, 30.0);
  std::vector<TrackRecord> recs;
  const TrackSummary s = t.Run(*src, [&](const TrackRecord& r, const cv::Mat&) { recs.push_back(r); });
  ASSERT_EQ(recs.size(), 2u);
  EXPECT_EQ(recs[0].status, "ok");  // the tracked instrument still gets its pose
  EXPECT_EQ(recs[0].instruments, 2);
  EXPECT_NE(recs[0].reason.find("2 instruments in view"), std::string::npos) << recs[0].reason;
  EXPECT_NE(recs[0].reason.find("300, 200"), std::string::npos) << recs[0].reason;
  EXPECT_EQ(recs[1].instruments, 1);
  EXPECT_TRUE(recs[1].reason.empty()) << recs[1].reason;
  EXPECT_EQ(s.frames_with_several_instruments, 1);
  EXPECT_NE(TrackCsvRow(recs[0]).find(",2,0,\""), std::string::npos) << TrackCsvRow(recs[0]);  // instruments, incision_prior, reason
}

TEST(Tracker, PredictsThePointsFromThePreviousPoseWhenTheDetectorMissesAFrame) {
  const Scene& sc = TestScene();
  // The same frame again with one pixel changed: the lookup detector finds
  // nothing there, the tool has not moved.
  cv::Mat missed = sc.frames[0].bgr.clone();
  missed.at<cv::Vec3b>(0, 0)[0] ^= 1;
  cv::Mat empty(sc.frames[0].bgr.size(), CV_8UC3, cv::Scalar(90, 120, 90));
  for (int predict : {3, 0}) {
    TrackerOptions o = TestOptions("offline");
    o.predict_from_last_pose_frames = predict;
    TrackSummary s;
    const auto recs = RunOn(o, {sc.frames[0].bgr, missed, empty}, &s);
    ASSERT_EQ(recs.size(), 3u);
    ASSERT_EQ(recs[0].status, "ok");
    EXPECT_EQ(recs[2].status, "no_tool");  // nothing there to measure: no pose is made up
    if (predict == 0) {
      EXPECT_EQ(recs[1].status, "no_tool");
      continue;
    }
    ASSERT_EQ(recs[1].status, "tracked") << recs[1].reason;
    EXPECT_NE(recs[1].reason.find("pose of frame 0"), std::string::npos) << recs[1].reason;
    EXPECT_LT((recs[1].tip_in_cam_mm - sc.frames[0].gt.tip_in_cam_mm).norm(), 1.0);
    EXPECT_LT(std::acos(std::min(1.0, recs[1].axis_in_cam.dot(sc.frames[0].gt.axis_in_cam))) * 180 / M_PI, 1.0);
    EXPECT_EQ(s.frames_tracked, 1);
    EXPECT_EQ(s.frames_with_pose, 2);
  }
}

// Real frames often give a confident point 1 and nothing else (points 2-5
// just under the threshold): the points are predicted from the last pose,
// moved onto this frame's point 1, and the pose is this frame's.
TEST(Tracker, MeasuresAFrameWithOnlyPointOneAroundThePointsPredictedFromTheLastPose) {
  const Scene& sc = TestScene();
  const TestFrame& moved = sc.frames[1];
  // Far enough apart that the last pose is not an answer for this frame.
  ASSERT_GT((moved.gt.tip_in_cam_mm - sc.frames[0].gt.tip_in_cam_mm).norm(), 3.0);
  cv::Mat tip_only = moved.bgr.clone();
  tip_only.at<cv::Vec3b>(0, 0)[0] ^= 1;
  for (int predict : {3, 0}) {
    auto det = std::make_unique<LookupDetector>();
    det->Add(sc.frames[0].bgr, sc.frames[0].gt);
    GroundTruthRow only_1 = moved.gt;
    for (int k = 1; k < 5; ++k) only_1.points[k].present = false;
    det->Add(tip_only, only_1);
    TrackerOptions o = TestOptions("offline");
    o.predict_from_last_pose_frames = predict;
    Tracker t(o, sc.camera, std::move(det));
    auto src = MemoryFrameSource({sc.frames[0].bgr, tip_only}, 30.0);
    std::vector<TrackRecord> recs;
    const TrackSummary s = t.Run(*src, [&](const TrackRecord& r, const cv::Mat&) { recs.push_back(r); });
    ASSERT_EQ(recs.size(), 2u);
    ASSERT_EQ(recs[0].status, "ok");
    if (predict == 0) {
      EXPECT_EQ(recs[1].status, "no_pose");  // a point was found: not "no_tool"
      continue;
    }
    ASSERT_EQ(recs[1].status, "tracked") << recs[1].reason;
    EXPECT_NE(recs[1].reason.find("only point 1 detected"), std::string::npos) << recs[1].reason;
    EXPECT_NE(recs[1].reason.find("pose of frame 0"), std::string::npos) << recs[1].reason;
    EXPECT_LT((recs[1].tip_in_cam_mm - moved.gt.tip_in_cam_mm).norm(), 1.0);
    // The shaft turned 3.1 deg between the frames; measured 0.12 deg off
    // (judged by the last pose's spacing instead, the pair was 13 deg off).
    EXPECT_LT(std::acos(std::min(1.0, recs[1].axis_in_cam.dot(moved.gt.axis_in_cam))) * 180 / M_PI, 1.0);
    EXPECT_EQ(s.frames_tracked, 1);
  }
}

TEST(PredictPoints, MovesThePointsOntoTheOneDetectedAndHalvesTheSpacingAtTheBorder) {
  const CameraModel cam = CameraModel::FromHorizontalFov(1920, 1080, 70.0);
  const cv::Size frame(1920, 1080);
  const Eigen::Vector3d tip(0, 0, 100), axis = Eigen::Vector3d(1, 0.2, 0.1).normalized();
  PixelDetection none;
  // Nothing detected: the last pose's axis points as they project.
  const PredictedPoints all = PredictPoints(cam, frame, tip, axis, 10.0, none);
  ASSERT_EQ(all.px.size(), 5u);
  EXPECT_EQ(all.anchor, -1);
  EXPECT_EQ(all.spacing_mm, 10.0);
  for (int k = 0; k < 5; ++k) {
    EXPECT_EQ(all.index[k], k);
    const cv::Point2d q = cam.Project(tip + 10.0 * k * axis);
    EXPECT_NEAR(all.px[k].x, q.x, 1e-9);
    EXPECT_NEAR(all.px[k].y, q.y, 1e-9);
  }
  // Point 1 found 40 px left and 25 px down of its prediction: all move so.
  PixelDetection one;
  one.points[0] = {all.px[0] + cv::Point2d(-40, 25), 0.6, true};
  const PredictedPoints moved = PredictPoints(cam, frame, tip, axis, 10.0, one);
  ASSERT_EQ(moved.px.size(), 5u);
  EXPECT_EQ(moved.anchor, 0);
  for (int k = 0; k < 5; ++k) {
    EXPECT_NEAR(moved.px[k].x, all.px[k].x - 40, 1e-9);
    EXPECT_NEAR(moved.px[k].y, all.px[k].y + 25, 1e-9);
  }
  // Point 1 found 0.4 of the points' step from the right border: only a
  // quarter of the spacing keeps two points in view.
  const double step_px = all.px[1].x - all.px[0].x;
  ASSERT_GT(step_px, 60.0);
  one.points[0].px = {frame.width - 1 - 0.4 * step_px, 540};
  const PredictedPoints border = PredictPoints(cam, frame, tip, axis, 10.0, one);
  ASSERT_GE(border.px.size(), 2u);
  EXPECT_EQ(border.spacing_mm, 2.5);
  EXPECT_EQ(border.anchor, 0);
  EXPECT_NEAR(border.px[0].x, frame.width - 1 - 0.4 * step_px, 1e-9);
  for (const auto& q : border.px) EXPECT_LE(q.x, frame.width - 1.0);
  // Nowhere to go: point 1 on the border itself, the shaft running out.
  one.points[0].px = {frame.width - 1.0, 540};
  EXPECT_LT(PredictPoints(cam, frame, tip, axis, 10.0, one).px.size(), 2u);
}

TEST(TrackerOptions, PrintedConfigReadsBackToTheSameOptions) {
  TrackerOptions o;
  o.mode = "offline";
  o.predict_from_last_pose_frames = 7;
  o.hold_last_good_frames = 2;
  o.detector.max_instruments = 1;
  o.detector.min_instrument_offset_px = 44;
  o.detector.refiner = "none";
  o.detector.refiner_views = 4;
  o.detector.detector_views = 2;
  o.detector.recheck_jump_fraction = 0.1;
  o.detector.input_width = 384;
  o.detector.input_height = 224;
  o.geometry.mask_width_floor = 0.5;
  o.geometry.mirror_retry_residual_px = 7;
  o.geometry.edges.refine_gamma = 1.8;
  o.geometry.incision.prior_sigma_deg = 0.8;
  o.geometry.incision.window_frames = 400;
  o.geometry.mirror_asymmetry_px = 5;
  o.geometry.second_chance_asymmetry_px = 7;
  o.geometry.tip.rim_fit = false;
  o.geometry.reflect_retry = false;
  o.geometry.tip.rim_gamma = 2.4;
  o.output_queue_capacity = 5;
  o.detector.yolo_input_width = 512;
  o.detector.yolo_point_spacing_mm = 12.5;
  TrackerOptions back;
  back.UpdateFromJson(o.ToJson(), "test");
  EXPECT_EQ(back.ToJson().dump(), o.ToJson().dump());
  EXPECT_EQ(back.predict_from_last_pose_frames, 7);
  EXPECT_EQ(back.detector.max_instruments, 1);
  EXPECT_EQ(back.detector.refiner, "none");
  EXPECT_EQ(back.detector.refiner_views, 4);
  EXPECT_EQ(back.detector.detector_views, 2);
  EXPECT_EQ(back.detector.recheck_jump_fraction, 0.1);
  EXPECT_EQ(back.detector.input_width, 384);
  EXPECT_EQ(back.detector.input_height, 224);
  EXPECT_FALSE(back.geometry.reflect_retry);
  EXPECT_DOUBLE_EQ(back.geometry.mask_width_floor, 0.5);
  EXPECT_DOUBLE_EQ(back.geometry.mirror_retry_residual_px, 7);
  EXPECT_DOUBLE_EQ(back.geometry.edges.refine_gamma, 1.8);
  EXPECT_DOUBLE_EQ(back.geometry.incision.prior_sigma_deg, 0.8);
  EXPECT_EQ(back.geometry.incision.window_frames, 400);
  EXPECT_DOUBLE_EQ(back.geometry.mirror_asymmetry_px, 5);
  EXPECT_DOUBLE_EQ(back.geometry.second_chance_asymmetry_px, 7);
  EXPECT_FALSE(back.geometry.tip.rim_fit);
  EXPECT_DOUBLE_EQ(back.geometry.tip.rim_gamma, 2.4);
  EXPECT_EQ(back.output_queue_capacity, 5);
  EXPECT_EQ(back.detector.yolo_input_width, 512);
  EXPECT_DOUBLE_EQ(back.detector.yolo_point_spacing_mm, 12.5);
  TrackerOptions no_outputs;
  no_outputs.output_queue_capacity = 0;
  EXPECT_THROW(no_outputs.Check(), InputError);
  Json bad = o.ToJson();
  bad["predict_frames"] = 3;  // not a key: refused by name
  EXPECT_THROW(back.UpdateFromJson(bad, "test"), InputError);
  // The small-frame edge refiner's keys round-trip; a config that names an
  // edge refiner without one gets that model on every frame, as
  // --edge-refiner PATH.onnx alone does.
  o.geometry.edge_refiner.small_frame_model = "small.onnx";
  o.geometry.edge_refiner.small_frame_min_upscale = 3;
  TrackerOptions small_back;
  small_back.UpdateFromJson(o.ToJson(), "test");
  EXPECT_EQ(small_back.geometry.edge_refiner.small_frame_model, "small.onnx");
  EXPECT_DOUBLE_EQ(small_back.geometry.edge_refiner.small_frame_min_upscale, 3);
  TrackerOptions named;
  named.UpdateFromJson(Json{{"edge_refiner", {{"model", "mine.onnx"}}}}, "test");
  EXPECT_EQ(named.geometry.edge_refiner.model, "mine.onnx");
  EXPECT_EQ(named.geometry.edge_refiner.small_frame_model, "none");
  TrackerOptions shipped;
  shipped.UpdateFromJson(Json{{"edge_refiner", {{"model", "model"}}}}, "test");
  EXPECT_EQ(shipped.geometry.edge_refiner.small_frame_model, "model");
  Json bad_upscale = o.ToJson();
  bad_upscale["edge_refiner"]["small_frame_min_upscale"] = 0.5;
  TrackerOptions refused;
  refused.UpdateFromJson(bad_upscale, "test");
  EXPECT_THROW(refused.Check(), InputError);
}

TEST(Tracker, SinkErrorsStopTheRunAndReachTheCaller) {
  const Scene& sc = TestScene();
  auto det = std::make_unique<LookupDetector>();
  Tracker t(TestOptions("offline"), sc.camera, std::move(det));
  std::vector<cv::Mat> frames(20, sc.frames[0].bgr);
  auto src = MemoryFrameSource(frames, 30.0);
  EXPECT_THROW(t.Run(*src, [](const TrackRecord&, const cv::Mat&) { throw std::runtime_error("disk full"); }),
               std::runtime_error);
}

// The segmentation contour reads the detector's shaft mask: a detector
// without one (a YOLO model; this lookup) is refused before any frame,
// and the shipped model has one.
TEST(Tracker, RefusesTheSegmentationContourWithoutAShaftMask) {
  const Scene& sc = TestScene();
  TrackerOptions o = TestOptions("offline");
  o.geometry.contour.variant = ContourVariant::kSegmentation;
  try {
    Tracker t(o, sc.camera, std::make_unique<LookupDetector>());
    ADD_FAILURE() << "accepted a detector without a shaft mask";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("use --contour canny_chroma"), std::string::npos) << e.what();
  }
  EXPECT_TRUE(MakePixelDetector(DetectorOptions())->has_shaft_mask());
}

TEST(FrameSource, RefusesWhatItCannotOpenAndSurvivesATruncatedVideo) {
  const fs::path dir = fs::temp_directory_path() / "lapose_source_test";
  fs::remove_all(dir);
  fs::create_directories(dir);
  EXPECT_THROW(OpenFrameSource((dir / "nope.mp4").string()), InputError);
  std::ofstream((dir / "garbage.mp4").string()) << "this is not a video";
  EXPECT_THROW(OpenFrameSource((dir / "garbage.mp4").string()), InputError);
  EXPECT_THROW(OpenFrameSource(dir.string()), InputError);  // a folder without images
  // A 40-frame video cut to half its bytes: frames until the cut, then the end.
  const std::string video = (dir / "clip.mp4").string();
  {
    cv::VideoWriter w(video, cv::VideoWriter::fourcc('m', 'p', '4', 'v'), 30, cv::Size(320, 240));
    ASSERT_TRUE(w.isOpened());
    for (int i = 0; i < 40; ++i) {
      cv::Mat m(240, 320, CV_8UC3, cv::Scalar(i * 5, 100, 200 - i * 3));
      cv::circle(m, cv::Point(20 + 7 * i, 120), 15, cv::Scalar(255, 255, 255), -1);
      w.write(m);
    }
  }
  const auto size = fs::file_size(video);
  fs::resize_file(video, size / 2);
  try {
    auto src = OpenFrameSource(video);
    SourceFrame f;
    int n = 0;
    while (src->Read(&f)) {
      ASSERT_FALSE(f.bgr.empty());
      ++n;
    }
    EXPECT_LT(n, 40);
  } catch (const InputError&) {
    // Also acceptable: FFmpeg may refuse a file whose index (moov) was cut off.
  }
  fs::remove_all(dir);
}

TEST(Tracker, ACameraThatStopsDeliveringEndsTheRunWithTheReason) {
  // A video file read as a camera: at its end every grab comes back empty,
  // exactly as from an unplugged V4L2 device.
  const fs::path dir = fs::temp_directory_path() / "lapose_camera_gone_test";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string video = (dir / "camera.avi").string();
  {
    cv::VideoWriter w(video, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 30, cv::Size(320, 240));
    ASSERT_TRUE(w.isOpened());
    for (int i = 0; i < 12; ++i) w.write(cv::Mat(240, 320, CV_8UC3, cv::Scalar(i * 10, 90, 160)));
  }
  auto source = CameraFrameSource(cv::VideoCapture(video, cv::CAP_FFMPEG), "camera (test)");
  EXPECT_TRUE(source->is_camera());
  const Scene& sc = TestScene();
  Tracker t(TestOptions("live"), sc.camera, std::make_unique<LookupDetector>());
  int64_t records = 0;
  const TrackSummary s = t.Run(*source, [&](const TrackRecord& r, const cv::Mat&) {
    ++records;
    EXPECT_FALSE(r.has_pose);  // 320x240 frames against a 1080p calibration: refused, not guessed
  });
  EXPECT_EQ(s.end_reason, "the camera stopped delivering frames");
  EXPECT_EQ(s.frames_read, 12);
  EXPECT_EQ(s.unreadable_frames, 30);  // the empty grabs it waited through
  EXPECT_EQ(records, s.frames_processed);
  EXPECT_EQ(s.frames_processed + s.frames_dropped, 12);
  EXPECT_THROW(CameraFrameSource(cv::VideoCapture(), "camera (none)"), InputError);
  fs::remove_all(dir);
}

TEST(TrackWriter, WritesCsvAndJsonLinesWithoutInventingPoses) {
  const fs::path dir = fs::temp_directory_path() / "lapose_writer_test";
  fs::create_directories(dir);
  TrackRecord ok;
  ok.status = "ok";
  ok.has_pose = true;
  ok.tip_in_cam_mm = {1, 2, 90};
  ok.axis_in_cam = {0, 0.6, 0.8};
  ok.has_tip_px = true;
  ok.tip_px = {640.5, 360.25};
  ok.pose_points_px[0] = ok.pose_points_px[1] = cv::Point2d();
  ok.pose_points_px[2] = cv::Point2d(700.25, 420.5);
  TrackRecord lost;
  lost.frame_id = 1;
  lost.status = "no_pose";
  lost.reason = "edges: \"no pair\"";
  {
    TrackWriter csv((dir / "p.csv").string(), "auto"), js((dir / "p.jsonl").string(), "auto");
    for (const auto* r : {&ok, &lost}) {
      csv.Write(*r);
      js.Write(*r);
    }
  }
  std::ifstream c((dir / "p.csv").string()), j((dir / "p.jsonl").string());
  std::string header, row0, row1, l0, l1;
  std::getline(c, header);
  std::getline(c, row0);
  std::getline(c, row1);
  EXPECT_EQ(header + "\n", TrackCsvHeader());
  EXPECT_NE(row0.find(",ok,1.0000,2.0000,90.0000,"), std::string::npos) << row0;
  EXPECT_NE(row1.find(",no_pose,,,,,,,"), std::string::npos) << row1;  // no numbers for a frame without pose
  EXPECT_EQ(row0.substr(row0.size() - 14), ",640.50,360.25") << row0;
  EXPECT_EQ(row1.substr(row1.size() - 2), ",,") << row1;
  std::getline(j, l0);
  std::getline(j, l1);
  EXPECT_DOUBLE_EQ(Json::parse(l0)["tip_in_cam_mm"][2].get<double>(), 90.0);
  EXPECT_FALSE(Json::parse(l1).contains("tip_in_cam_mm"));
  EXPECT_DOUBLE_EQ(Json::parse(l0)["tip_px"][1].get<double>(), 360.25);
  EXPECT_FALSE(Json::parse(l1).contains("tip_px"));
  const Json pose_points = Json::parse(l0)["pose_points_px"];
  ASSERT_EQ(pose_points.size(), 5u);
  EXPECT_DOUBLE_EQ(pose_points[2][0].get<double>(), 700.25);
  EXPECT_TRUE(pose_points[3].is_null());
  EXPECT_FALSE(Json::parse(l1).contains("pose_points_px"));
  EXPECT_THROW(TrackWriter((dir / "no" / "such" / "dir.csv").string(), "csv"), InputError);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace lapose

namespace lapose {
namespace {

// Small drawn frames (a dark bar on grey) so that the threaded runner can be
// exercised many times, fast enough for ThreadSanitizer (the rendered
// fixture above is too slow under it). Poses are not checked here, only the
// runner's bookkeeping under both queue policies.
// The streaming smoother gives what the whole-sequence function gives, in
// frame order, each record with its own frame, none lost or invented.
// The overlay marks points 2-5 where the pose places them, and only where
// they are placed.
TEST(TrackOverlay, MarksThePosePointsOnTheAxis) {
  const Scene& sc = TestScene();
  TrackRecord r;
  r.status = "ok";
  r.has_pose = true;
  r.tip_in_cam_mm = {0, 0, 100};
  r.axis_in_cam = {1, 0, 0};
  r.pose_points_px[0] = cv::Point2d();
  r.pose_points_px[1] = cv::Point2d(400.0, 300.0);
  r.pose_points_px[2] = cv::Point2d(500.0, 500.0);  // off the drawn axis, to tell the tick from the line
  cv::Mat img(sc.camera.height(), sc.camera.width(), CV_8UC3, cv::Scalar::all(0));
  DrawTrackOverlay(img, r, sc.camera, 30.0, 2.5);
  EXPECT_EQ(img.at<cv::Vec3b>(500, 500), cv::Vec3b(60, 60, 255));
  EXPECT_EQ(img.at<cv::Vec3b>(300, 400), cv::Vec3b(60, 60, 255));
  r.pose_points_px[2].reset();
  img.setTo(cv::Scalar::all(0));
  DrawTrackOverlay(img, r, sc.camera, 30.0, 2.5);
  EXPECT_EQ(img.at<cv::Vec3b>(500, 500), cv::Vec3b(0, 0, 0));
}

TEST(DepthSmoothingSink, StreamsTheWholeSequenceResultInOrderWithEachFrame) {
  DepthSmoothingOptions o;
  o.half_window_s = 0.1;
  std::vector<TrackRecord> in;
  std::vector<DepthSample> samples;
  for (int i = 0; i < 40; ++i) {
    TrackRecord r;
    r.frame_id = r.input_index = i;
    r.input_time_s = i / 30.0;  // 30 fps: three frames a side
    r.status = i == 17 ? "no_pose" : i == 18 ? "held" : "ok";
    r.has_pose = r.status != "no_pose";
    r.input_sequence = i < 30 ? 0 : 1;  // a dataset's next sequence: windows stop at it
    r.tip_in_cam_mm = Eigen::Vector3d(10 + 0.3 * i, -5, 110 - 0.5 * i + (i % 2 ? 1.5 : -1.5));
    in.push_back(r);
    samples.push_back({r.input_time_s, r.input_sequence, r.status == "ok", r.tip_in_cam_mm});
  }
  const std::vector<Eigen::Vector3d> expected = SmoothDepths(samples, o);
  std::vector<TrackRecord> out;
  std::vector<int> frame_marks;
  DepthSmoothingSink sink(o, [&](const TrackRecord& r, const cv::Mat& bgr) {
    out.push_back(r);
    frame_marks.push_back(bgr.at<uint8_t>(0, 0));
  });
  for (const TrackRecord& r : in) sink(r, cv::Mat(2, 2, CV_8UC1, cv::Scalar(static_cast<int>(r.frame_id))));
  EXPECT_LT(out.size(), in.size());  // the last ones wait for their window
  sink.Finish();
  ASSERT_EQ(out.size(), in.size());
  int moved = 0;
  for (size_t i = 0; i < out.size(); ++i) {
    EXPECT_EQ(out[i].frame_id, static_cast<int64_t>(i));
    EXPECT_EQ(frame_marks[i], static_cast<int>(i));
    EXPECT_EQ(out[i].status, in[i].status);
    EXPECT_LT((out[i].tip_in_cam_mm - expected[i]).norm(), 1e-9) << i;
    moved += (out[i].tip_in_cam_mm - in[i].tip_in_cam_mm).norm() > 0;
  }
  EXPECT_EQ(out[18].tip_in_cam_mm, in[18].tip_in_cam_mm);  // a held pose passes unchanged
  EXPECT_EQ(out[0].tip_in_cam_mm, in[0].tip_in_cam_mm);    // no left side
  EXPECT_EQ(out[29].tip_in_cam_mm, in[29].tip_in_cam_mm);  // the sequence ends after it
  EXPECT_EQ(out[30].tip_in_cam_mm, in[30].tip_in_cam_mm);  // and the next begins
  EXPECT_EQ(sink.frames_smoothed(), moved);
  EXPECT_GE(moved, 30);
  // Frames out of time order are refused, saying which.
  DepthSmoothingSink strict(o, [](const TrackRecord&, const cv::Mat&) {});
  strict(in[3], cv::Mat());
  EXPECT_THROW(strict(in[2], cv::Mat()), InputError);
}

TEST(Tracker, ThreadedRunnerBookkeepingOnManySmallFrames) {
  // OpenCV's own worker pool is not instrumented for ThreadSanitizer, whose
  // reports inside cv::Canny would hide ours: run OpenCV's loops inline here.
  const int opencv_threads = cv::getNumThreads();
  cv::setNumThreads(0);
  const CameraModel cam = CameraModel::FromHorizontalFov(320, 180, 70);
  auto det = std::make_unique<LookupDetector>();
  std::vector<cv::Mat> frames;
  for (int i = 0; i < 40; ++i) {
    cv::Mat m(180, 320, CV_8UC3, cv::Scalar(140, 150, 160));
    const cv::Point a(60 + i, 120), b(260, 30 + i);
    cv::line(m, a, b, cv::Scalar(30, 30, 30), 14, cv::LINE_AA);
    GroundTruthRow gt;
    for (int k = 0; k < 5; ++k) {
      gt.points[k].present = true;
      gt.points[k].u_px = a.x + (b.x - a.x) * 0.2 * k;
      gt.points[k].v_px = a.y + (b.y - a.y) * 0.2 * k;
    }
    det->Add(m, gt);
    frames.push_back(m);
  }
  for (const char* mode : {"offline", "live"}) {
    TrackerOptions o = TestOptions(mode);
    o.queue_capacity = 1;
    o.geometry.use_point_spacing = false;
    auto d = std::make_unique<LookupDetector>(*det);
    Tracker t(o, cam, std::move(d));
    auto src = MemoryFrameSource(frames, 30.0, 5);
    int64_t n = 0, last = -1;
    const TrackSummary s = t.Run(*src, [&](const TrackRecord& r, const cv::Mat&) {
      EXPECT_GT(r.frame_id, last);
      last = r.frame_id;
      ++n;
    });
    EXPECT_EQ(s.frames_read, 200) << mode;
    EXPECT_EQ(s.frames_processed, n) << mode;
    EXPECT_EQ(s.frames_processed + s.frames_dropped, s.frames_read) << mode;
    if (std::string(mode) == "offline") {
      EXPECT_EQ(s.frames_dropped, 0);
    }
  }
  cv::setNumThreads(opencv_threads);
}

}  // namespace
}  // namespace lapose
