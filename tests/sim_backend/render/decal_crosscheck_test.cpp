// Two independent renderers checking each other: the anchor server's Embree DECAL masks against masks
// computed from MuJoCo's own depth and segmentation buffers for the same meshes, poses and cameras;
// then whole expert episodes of the Simulator, the robot arm in the frame: the server's ray scene
// lacks the arm, the Simulator's depth sent with RenderMasks supplies it.
#include <gtest/gtest.h>
#include <unistd.h>

#include <fstream>
#include <iostream>

#include "spacevla/anchor_server/engine.hpp"
#include "spacevla/projection/anchor_mask.hpp"
#include "spacevla/projection/asset_catalog.hpp"
#include "spacevla/projection/overlay.hpp"
#include "spacevla/loop/episode_runner.hpp"
#include "spacevla/sim_backend/renderer.hpp"
#include "spacevla/wire/convert.hpp"

namespace spacevla {
namespace {

namespace pj = projection;

struct Placed {
  const char* id;
  pj::Vector3d position;
  double yaw_rad;
};
const Placed kObjects[] = {{"table", {0.40, 0.0, 0.0}, 0.0}, {"mug", {0.42, 0.08, 0.0}, 0.9}, {"pot", {0.24, -0.13, 0.0}, 0.3}};

pj::Isometry3d pose_of(const Placed& o) {
  return pj::make_pose(o.position, pj::Quaterniond(Eigen::AngleAxisd(o.yaw_rad, pj::Vector3d::UnitZ())));
}

// The same meshes as static MuJoCo mesh geoms (MuJoCo renders the mesh itself, not its hull).
std::string scene_mjcf() {
  std::ostringstream x;
  x << "<mujoco><compiler meshdir=\"" << SPACEVLA_ASSETS_DIR << "/meshes\" angle=\"radian\"/>"
    << "<visual><map znear=\"0.005\" zfar=\"20\"/></visual><asset>";
  for (const Placed& o : kObjects) x << "<mesh name=\"" << o.id << "\" file=\"" << o.id << ".obj\"/>";
  x << "</asset><worldbody><light pos=\"0 0 3\" dir=\"0 0 -1\"/>";
  for (const Placed& o : kObjects) {
    const pj::QuatWxyz q = pj::to_wxyz(pj::Quaterniond(Eigen::AngleAxisd(o.yaw_rad, pj::Vector3d::UnitZ())));
    x << "<body name=\"" << o.id << "\" pos=\"" << o.position.x() << " " << o.position.y() << " " << o.position.z()
      << "\" quat=\"" << q.qw << " " << q.qx << " " << q.qy << " " << q.qz << "\"><geom type=\"mesh\" mesh=\"" << o.id
      << "\"/></body>";
  }
  x << "</worldbody></mujoco>";
  return x.str();
}

double iou(const cv::Mat1b& a, const cv::Mat1b& b) {
  int both = 0, either = 0;
  for (int i = 0; i < a.rows * a.cols; ++i) {
    both += a.data[i] && b.data[i];
    either += a.data[i] || b.data[i];
  }
  return either ? static_cast<double>(both) / either : 1.0;
}

TEST(DecalCrossCheck, EmbreeMasksAgreeWithMujocoDepthAndSegmentation) {
  const std::string path = ::testing::TempDir() + "spacevla_crosscheck_" + std::to_string(getpid()) + ".xml";
  std::ofstream(path) << scene_mjcf();
  char error[1000] = "";
  mjModel* model = mj_loadXML(path.c_str(), nullptr, error, sizeof error);
  ASSERT_NE(model, nullptr) << error;
  mjData* data = mj_makeData(model);
  mj_forward(model, data);
  constexpr int W = 320, H = 240;
  sim_backend::RendererOptions ro;
  ro.width = W;
  ro.height = H;
  ro.shadows = false;
  ro.multisamples = 0;  // one sample per pixel, like one ray per pixel
  sim_backend::Renderer renderer(model, ro);

  // The anchor server over the same scene, with a grasp anchor on the mug handle and one on the table.
  anchor_server::EngineOptions eo;
  eo.db_path = ":memory:";
  eo.assets_dir = SPACEVLA_ASSETS_DIR;
  anchor_server::AnchorEngine engine(eo);
  v1::CreateSceneRequest create;
  create.set_scene_id("x");
  for (const Placed& o : kObjects) {
    v1::SceneObject* so = create.add_objects();
    so->set_object_id(o.id);
    so->set_asset(o.id);
    wire::to_proto(pose_of(o), so->mutable_t_world_object());
  }
  v1::Scene scene;
  ASSERT_TRUE(engine.CreateScene(create, &scene).ok());
  const pj::AssetCatalog catalog(SPACEVLA_ASSETS_DIR);
  const pj::GraspAffordance& handle = catalog.object("mug").grasp("handle");
  const pj::Vector3d anchors_world[] = {pose_of(kObjects[1]) * handle.p_object, pj::Vector3d(0.50, -0.12, 0.0)};
  const double radii[] = {0.02, 0.03};
  for (int k = 0; k < 2; ++k) {
    v1::CreateAnchorRequest req;
    req.set_scene_id("x");
    req.set_kind(k == 0 ? v1::GRASP : v1::PLACE);
    req.set_radius_m(radii[k]);
    wire::to_proto(anchors_world[k], req.mutable_explicit_pose()->mutable_t_parent_anchor()->mutable_translation());
    v1::Anchor out;
    ASSERT_TRUE(engine.CreateAnchor(req, &out).ok());
  }

  int compared = 0;
  double min_iou = 1.0;
  for (int view = 0; view < 6; ++view) {
    const double theta = -1.2 + 0.45 * view;
    pj::Camera camera;
    camera.intrinsics = pj::Intrinsics{W, H, 280.0, 280.0, 0.5 * W - 0.5, 0.5 * H - 0.5};
    camera.T_world_cam = pj::look_at(pj::Vector3d(0.42 + 0.45 * std::cos(theta), 0.05 + 0.45 * std::sin(theta), 0.32),
                                     pj::Vector3d(0.42, 0.0, 0.03));
    sim_backend::Frame frame;
    sim_backend::RenderRequest what;
    what.depth = true;
    what.segmentation = true;
    renderer.render(data, sim_backend::RenderCamera::from_camera(camera), &frame, what);

    v1::RenderMasksRequest req;
    req.set_scene_id("x");
    wire::to_proto(camera, req.mutable_camera());
    v1::RenderMasksResponse resp;
    ASSERT_TRUE(engine.RenderMasks(req, &resp).ok());
    ASSERT_EQ(resp.masks_size(), 2);
    for (int k = 0; k < 2; ++k) {
      const v1::AnchorMask& m = resp.masks(k);
      cv::Mat1b embree(H, W, uint8_t{0});
      if (m.pixel_count() > 0) {
        const cv::Rect box(m.bbox().x(), m.bbox().y(), m.bbox().width(), m.bbox().height());
        pj::rle_decode(box, {m.rle_runs().begin(), m.rle_runs().end()}).copyTo(embree(box));
      }
      // MuJoCo's: the visible surface point of each pixel, from its depth, within r of the anchor.
      cv::Mat1b mujoco(H, W, uint8_t{0});
      for (int v = 0; v < H; ++v) {
        for (int u = 0; u < W; ++u) {
          const float z = frame.depth_m(v, u);
          if (!std::isfinite(z) || frame.geom_id(v, u) < 0) continue;
          const pj::Vector2d xy = camera.normalized_from_pixel(pj::Vector2d(u, v));
          const pj::Vector3d p = camera.T_world_cam * (z * pj::Vector3d(xy.x(), xy.y(), 1.0));
          if ((p - anchors_world[k]).norm() <= radii[k]) mujoco(v, u) = 255;
        }
      }
      const int mujoco_count = cv::countNonZero(mujoco);
      if (mujoco_count < 30) {  // hidden or tiny in this view: both must agree it is (nearly) empty
        EXPECT_LT(static_cast<int>(m.pixel_count()), 60) << "view " << view << " anchor " << k;
        continue;
      }
      ++compared;
      min_iou = std::min(min_iou, iou(embree, mujoco));
      EXPECT_GE(iou(embree, mujoco), 0.9) << "view " << view << " anchor " << k << ": embree " << m.pixel_count()
                                          << " px, mujoco " << mujoco_count << " px";
    }
  }
  EXPECT_GE(compared, 6);  // most views see both anchors
  std::cout << "compared " << compared << " visible anchor masks, lowest IoU " << min_iou << "\n";
  mj_deleteData(data);
  mj_deleteModel(model);
}


cv::Mat1b decode(const v1::PixelBox& b, uint32_t count, const google::protobuf::RepeatedField<uint32_t>& runs, int W,
                 int H) {
  cv::Mat1b out(H, W, uint8_t{0});
  if (count == 0) return out;
  const cv::Rect box(b.x(), b.y(), b.width(), b.height());
  pj::rle_decode(box, {runs.begin(), runs.end()}).copyTo(out(box));
  return out;
}

// Expert episodes of the Simulator (UR3, gripper, table, object; static and orbiting cameras). Per
// frame the server renders the two anchors with the frame's depth; MuJoCo's truth is the DECAL rule
// applied to its own depth and segmentation: pixel on iff the surface it shows is the table's or the
// object's (not the robot's) and lies within r of the anchor. The arm
// passes in front of the marks (frames where the depth-less mask puts >= 5 of its pixels on robot
// pixels, by MuJoCo's segmentation): there too the visible masks must agree (IoU >= 0.9), and the
// pixels the arm covers must come back as hidden, not lost (visible + hidden = the depth-less mask).
// Robot pixels of the mark's footprint whose surface lies inside the mark's sphere are left out of
// the comparison: the pads at the grasp, which the server keeps marked by design. Seed 8's side
// grasp, since side handles come in pitched 40 deg, puts 7-12 such pixels over its grasp mark at
// steps 54-64 (IoU 0.62-0.75 with them counted).
TEST(DecalCrossCheck, SimulatorDepthHidesMarksBehindTheArm) {
  namespace sb = sim_backend;
  sb::Simulator sim;
  anchor_server::EngineOptions eo;
  eo.db_path = ":memory:";
  eo.assets_dir = SPACEVLA_ASSETS_DIR;
  anchor_server::AnchorEngine engine(eo);
  sb::ExpertConfig expert;
  int compared = 0, arm_in_front = 0, arm_compared = 0, footprint_mismatch = 0, touching_pixels = 0;
  double min_iou = 1.0, min_iou_arm = 1.0;
  struct Ep {
    uint64_t seed;
    sb::CameraMotion camera;
  };
  for (const Ep& ep : {Ep{3, sb::CameraMotion::kOrbit}, Ep{11, sb::CameraMotion::kStatic}, Ep{6, sb::CameraMotion::kOrbit}, Ep{8, sb::CameraMotion::kJitter}}) {
    sb::EpisodeConfig config;
    config.seed = ep.seed;
    config.camera_motion = ep.camera;
    config.want_depth = true;
    config.want_segmentation = true;
    config.width = 320;  // larger marks than at the default 224x224: partial occlusions to compare
    config.height = 240;
    const std::string scene_id = "ep" + std::to_string(ep.seed);
    v1::RenderMasksRequest req;
    req.set_scene_id(scene_id);
    v1::ObjectState* object_pose = req.add_object_poses();
    object_pose->set_object_id("object");
    pj::Vector3d anchors_world[2];
    double radii[2];
    loop::ExpertSource expert_source(expert);
    loop::RunOptions run;
    run.max_steps = 400;
    loop::EpisodeRunner(sim, nullptr).run(config, expert_source, run, [&](const loop::StepRecord& step) {
      const sb::SimObservation& obs = step.obs;
      const sb::EpisodeInfo& e = sim.episode();
      if (obs.step_index == 0) {  // the scene the anchor server holds: table + object, no robot
        v1::CreateSceneRequest create;
        create.set_scene_id(scene_id);
        v1::SceneObject* table = create.add_objects();
        table->set_object_id("table");
        table->set_asset("table");
        wire::to_proto(pj::make_pose(pj::Vector3d(sb::kTableFramePos[0], sb::kTableFramePos[1], sb::kTableFramePos[2]),
                                     pj::Quaterniond::Identity()),
                       table->mutable_t_world_object());
        v1::SceneObject* object = create.add_objects();
        object->set_object_id("object");
        object->set_asset(e.object);
        wire::to_proto(obs.T_world_object, object->mutable_t_world_object());
        v1::Scene scene;
        ASSERT_TRUE(engine.CreateScene(create, &scene).ok());
        for (int k = 0; k < 2; ++k) {
          v1::CreateAnchorRequest a;
          a.set_scene_id(scene_id);
          a.set_kind(k == 0 ? v1::GRASP : v1::PLACE);
          radii[k] = k == 0 ? e.anchors.grasp_radius_m : e.anchors.place_radius_m;
          a.set_radius_m(radii[k]);
          a.mutable_explicit_pose()->set_parent_object_id(k == 0 ? "object" : "");
          wire::to_proto(k == 0 ? e.anchors.p_object_grasp : e.anchors.p_world_place,
                         a.mutable_explicit_pose()->mutable_t_parent_anchor()->mutable_translation());
          v1::Anchor out;
          ASSERT_TRUE(engine.CreateAnchor(a, &out).ok());
        }
      }
      if (obs.step_index % 2 && obs.step_index % 5) return;  // a subset keeps the test within seconds
      anchors_world[0] = obs.T_world_object * e.anchors.p_object_grasp;
      anchors_world[1] = e.anchors.p_world_place;
      const int W = obs.frame.depth_m.cols, H = obs.frame.depth_m.rows;
      wire::to_proto(obs.camera, req.mutable_camera());
      wire::to_proto(obs.T_world_object, object_pose->mutable_t_world_object());
      req.clear_depth();
      v1::RenderMasksResponse without_depth, with_depth;
      ASSERT_TRUE(engine.RenderMasks(req, &without_depth).ok());
      v1::Image* depth = req.mutable_depth();
      depth->set_width(W);
      depth->set_height(H);
      depth->set_encoding(v1::Image::RAW_DEPTH32F);
      depth->set_data(obs.frame.depth_m.data, obs.frame.depth_m.total() * sizeof(float));
      ASSERT_TRUE(engine.RenderMasks(req, &with_depth).ok());
      ASSERT_EQ(with_depth.masks_size(), 2);
      for (int k = 0; k < 2; ++k) {
        const v1::AnchorMask& m = with_depth.masks(k);
        const v1::AnchorMask& m0 = without_depth.masks(k);
        const cv::Mat1b visible = decode(m.bbox(), m.pixel_count(), m.rle_runs(), W, H);
        const cv::Mat1b hidden = decode(m.hidden_bbox(), m.hidden_pixel_count(), m.hidden_rle_runs(), W, H);
        const cv::Mat1b visible0 = decode(m0.bbox(), m0.pixel_count(), m0.rle_runs(), W, H);
        const cv::Mat1b hidden0 = decode(m0.hidden_bbox(), m0.hidden_pixel_count(), m0.hidden_rle_runs(), W, H);
        footprint_mismatch += cv::countNonZero((visible | hidden) != (visible0 | hidden0));
        cv::Mat1b mujoco(H, W, uint8_t{0}), touching(H, W, uint8_t{0});
        int on_robot = 0;
        for (int v = 0; v < H; ++v) {
          for (int u = 0; u < W; ++u) {
            const int body = obs.frame.body_id(v, u);
            const bool robot = body > 0 && body != sim.indices().object_body && body != sim.indices().table_body;
            on_robot += robot && visible0(v, u);
            const float z = obs.frame.depth_m(v, u);
            if (!std::isfinite(z) || body < 0) continue;
            const pj::Vector2d xy = obs.camera.normalized_from_pixel(pj::Vector2d(u, v));
            const pj::Vector3d p = obs.camera.T_world_cam * (z * pj::Vector3d(xy.x(), xy.y(), 1.0));
            const double r_m = (p - anchors_world[k]).norm();
            // A mark belongs on the table or the object, never on the robot that covers them; but
            // a robot surface inside the mark's sphere (a pad at the grasp) may lie within the
            // server's depth tolerance of the surface it covers, which by design (anchor_mask.hpp:
            // "a gripper pad touching the surface should not hide the anchor it is grasping")
            // still shows the mark. Depth alone cannot tell those pixels apart: the footprint's
            // ones are left out of the comparison.
            if (robot) {
              if (r_m <= radii[k] && (visible0(v, u) || hidden0(v, u))) touching(v, u) = 255;
              continue;
            }
            if (r_m <= radii[k]) mujoco(v, u) = 255;
          }
        }
        touching_pixels += cv::countNonZero(touching);
        const cv::Mat1b compared_px = ~touching;
        const cv::Mat1b visible_cmp = visible & compared_px;
        const int mujoco_count = cv::countNonZero(mujoco);
        const bool arm = on_robot >= 5;
        if (std::max<int>(mujoco_count, m.pixel_count()) < 20) {  // hidden or tiny: too few pixels for an IoU
          EXPECT_LE(std::abs(mujoco_count - cv::countNonZero(visible_cmp)), 8)
              << "seed " << ep.seed << " step " << obs.step_index << " anchor " << k;
          arm_in_front += arm && m.hidden_pixel_count() > 0;
          continue;
        }
        const double score = iou(visible_cmp, mujoco);
        ++compared;
        min_iou = std::min(min_iou, score);
        if (arm) {
          ++arm_in_front;
          ++arm_compared;
          min_iou_arm = std::min(min_iou_arm, score);
          EXPECT_GT(m.hidden_pixel_count(), 0u);
        }
        EXPECT_GE(score, 0.9) << "seed " << ep.seed << " step " << obs.step_index << " anchor " << k << ": server "
                              << m.pixel_count() << " px (+" << m.hidden_pixel_count() << " hidden), mujoco "
                              << mujoco_count << " px, " << on_robot << " depth-less pixels on the robot";
      }
    });
    v1::DeleteSceneRequest del;
    del.set_scene_id(scene_id);
    v1::DeleteSceneResponse deleted;
    ASSERT_TRUE(engine.DeleteScene(del, &deleted).ok());
  }
  EXPECT_EQ(footprint_mismatch, 0) << "depth moves pixels from visible to hidden, never drops or adds one";
  EXPECT_GE(compared, 60);
  EXPECT_GE(arm_in_front, 20) << "the episodes must put the arm in front of a mark";
  EXPECT_GE(arm_compared, 5) << "... and some of those marks must stay partly visible";
  std::cout << "simulator episodes: compared " << compared << " visible masks, lowest IoU " << min_iou << "; "
            << arm_in_front << " with the arm in front of the mark (" << arm_compared
            << " of them partly visible, lowest IoU there " << min_iou_arm << "); " << touching_pixels
            << " robot pixels of a footprint inside its mark's sphere left out\n";
}

}  // namespace
}  // namespace spacevla
