// Two independent renderers checking each other: the anchor server's Embree DECAL masks against masks
// computed from MuJoCo's own depth and segmentation buffers for the same meshes, poses and cameras.
#include <gtest/gtest.h>
#include <unistd.h>

#include <fstream>
#include <iostream>

#include "spacevla/anchor_server/engine.hpp"
#include "spacevla/projection/asset_catalog.hpp"
#include "spacevla/projection/overlay.hpp"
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

}  // namespace
}  // namespace spacevla
