#include "scene_view.hpp"

#include <mujoco/mujoco.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <stdexcept>

#include "spacevla/sim_backend/renderer.hpp"
#include "spacevla/sim_backend/tabletop.hpp"
#include "spacevla/sim_backend/ur3_model.hpp"
#include "spacevla/wire/convert.hpp"

namespace spacevla::xr_client {

namespace sb = spacevla::sim_backend;

namespace {

std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

// Body names of the view: "obj_<object_id>" (object ids are [A-Za-z0-9_.-]{1,64}, valid MJCF names).
std::string body_name(const std::string& object_id) { return "obj_" + object_id; }

// The object's pose as the server sent it (it validated it on the way in; identity if it will not parse).
projection::Isometry3d pose_of(const v1::SceneObject& o) {
  projection::Isometry3d T = projection::Isometry3d::Identity();
  if (!wire::from_proto(o.t_world_object(), "t_world_object", &T).empty()) T = projection::Isometry3d::Identity();
  return T;
}

const char* colour_of(const std::string& asset) {
  if (asset == "table") return "0.55 0.4 0.28 1";  // the simulator's table colour
  return "0.85 0.85 0.8 1";                         // and its objects'
}

// The simulator's tabletop: its table asset at the table frame (then the robot stands where it does there).
bool is_sim_tabletop(const v1::Scene& scene) {
  for (const v1::SceneObject& o : scene.objects()) {
    if (o.asset() != "table") continue;
    const Eigen::Vector3d t = pose_of(o).translation();
    if (std::abs(t.x() - sb::kTableFramePos[0]) < 0.01 && std::abs(t.y() - sb::kTableFramePos[1]) < 0.01 &&
        std::abs(t.z() - sb::kTableFramePos[2]) < 0.01)
      return true;
  }
  return false;
}

}  // namespace

std::string SceneView::mjcf(const v1::Scene& scene, const SceneViewOptions& options, std::vector<std::string>* shown,
                            std::vector<std::string>* skipped, bool* robot) {
  *robot = is_sim_tabletop(scene);
  std::ostringstream x;
  x << "<mujoco model=\"xr_view_" << scene.scene_id() << "\">\n";
  x << "  <compiler angle=\"radian\"/>\n";
  x << "  <visual><headlight ambient=\"0.3 0.3 0.3\" diffuse=\"0.4 0.4 0.4\" specular=\"0.1 0.1 0.1\"/>"
       "<quality shadowsize=\"2048\"/><map znear=\"0.01\"/></visual>\n";
  if (*robot) x << "  <include file=\"../robots/ur3_robot.xml\"/>\n";
  x << "  <asset>\n";
  x << "    <texture name=\"floor_tex\" type=\"2d\" builtin=\"checker\" rgb1=\"0.35 0.35 0.38\" rgb2=\"0.28 0.28 0.3\" "
       "width=\"256\" height=\"256\"/>\n";
  x << "    <material name=\"floor_mat\" texture=\"floor_tex\" texrepeat=\"6 6\"/>\n";
  x << "    <texture name=\"sky\" type=\"skybox\" builtin=\"gradient\" rgb1=\"0.55 0.6 0.68\" rgb2=\"0.12 0.13 0.16\" "
       "width=\"256\" height=\"256\"/>\n";
  for (const v1::SceneObject& o : scene.objects()) {
    if (o.geometry_case() != v1::SceneObject::kAsset) continue;
    const double s = o.scale() > 0 ? o.scale() : 1.0;
    x << "    <mesh name=\"mesh_" << o.object_id() << "\" file=\"../meshes/" << o.asset() << ".obj\" scale=\"" << num(s)
      << " " << num(s) << " " << num(s) << "\"/>\n";
  }
  x << "  </asset>\n";
  x << "  <worldbody>\n";
  x << "    <light directional=\"true\" pos=\"0.4 -0.6 2.0\" dir=\"0 0.3 -1\" diffuse=\"0.6 0.6 0.6\"/>\n";
  x << "    <light pos=\"1.2 0.6 1.5\" dir=\"-0.6 -0.3 -1\" diffuse=\"0.3 0.3 0.3\" castshadow=\"false\"/>\n";
  x << "    <geom name=\"floor\" type=\"plane\" pos=\"0 0 " << num(options.floor_z)
    << "\" size=\"3 3 0.05\" material=\"floor_mat\" contype=\"0\" conaffinity=\"0\"/>\n";
  for (const v1::SceneObject& o : scene.objects()) {
    if (o.geometry_case() != v1::SceneObject::kAsset) {
      skipped->push_back(o.object_id());
      continue;
    }
    shown->push_back(o.object_id());
    const projection::Isometry3d T = pose_of(o);
    const Eigen::Vector3d t = T.translation();
    const Eigen::Quaterniond q(T.rotation());
    x << "    <body name=\"" << body_name(o.object_id()) << "\" mocap=\"true\" pos=\"" << num(t.x()) << " " << num(t.y())
      << " " << num(t.z()) << "\" quat=\"" << num(q.w()) << " " << num(q.x()) << " " << num(q.y()) << " " << num(q.z())
      << "\">\n";
    x << "      <geom type=\"mesh\" mesh=\"mesh_" << o.object_id() << "\" rgba=\"" << colour_of(o.asset())
      << "\" contype=\"0\" conaffinity=\"0\"/>\n";
    x << "    </body>\n";
  }
  x << "  </worldbody>\n";
  x << "</mujoco>\n";
  return x.str();
}

struct SceneView::Impl {
  sb::MjModelPtr model;
  mjData* data = nullptr;
  std::unique_ptr<sb::Renderer> renderer;
  sb::Frame frame;
  ~Impl() {
    renderer.reset();
    if (data) mj_deleteData(data);
  }
};

SceneView::SceneView(const v1::Scene& scene, const SceneViewOptions& options) : impl_(std::make_unique<Impl>()) {
  const std::string xml = mjcf(scene, options, &shown_, &skipped_, &robot_);
  // The virtual file sits in assets/scenes/ so that "../meshes" and "../robots" resolve (tabletop.hpp).
  impl_->model = sb::load_mjcf_text(xml, options.assets_dir + "/scenes/xr_view_" + scene.scene_id() + ".xml",
                                    "cannot build the headset view of scene '" + scene.scene_id() + "': ");
  impl_->data = mj_makeData(impl_->model.get());
  if (robot_) {
    // The arm at home, behind the table's back edge (the pose the simulator starts from).
    const sb::Ur3Indices ur3 = sb::Ur3Indices::find(impl_->model.get());
    for (int j = 0; j < 6; ++j) impl_->data->qpos[ur3.arm_qpos[j]] = sb::kUr3HomeQ[j];
  }
  update_poses(scene);
  sb::RendererOptions ro;
  ro.width = options.width;
  ro.height = options.height;
  ro.shadows = options.shadows;
  ro.multisamples = 0;
  impl_->renderer = std::make_unique<sb::Renderer>(impl_->model.get(), ro);
}

SceneView::~SceneView() = default;

void SceneView::update_poses(const v1::Scene& scene) {
  const mjModel* m = impl_->model.get();
  for (const v1::SceneObject& o : scene.objects()) {
    const int body = mj_name2id(m, mjOBJ_BODY, body_name(o.object_id()).c_str());
    if (body < 0 || m->body_mocapid[body] < 0) continue;
    const int k = m->body_mocapid[body];
    const projection::Isometry3d T = pose_of(o);
    const Eigen::Quaterniond q(T.rotation());
    for (int i = 0; i < 3; ++i) impl_->data->mocap_pos[3 * k + i] = T.translation()[i];
    impl_->data->mocap_quat[4 * k + 0] = q.w();  // MuJoCo's order: w first
    impl_->data->mocap_quat[4 * k + 1] = q.x();
    impl_->data->mocap_quat[4 * k + 2] = q.y();
    impl_->data->mocap_quat[4 * k + 3] = q.z();
  }
  mj_kinematics(impl_->model.get(), impl_->data);
}

namespace {

// One marker geom at the end of the scene, or none when the scene is full.
mjvGeom* add_geom(mjvScene* scene) {
  if (scene->ngeom >= scene->maxgeom) return nullptr;
  return &scene->geoms[scene->ngeom++];
}

void add_sphere(mjvScene* scene, const Eigen::Vector3d& p, double radius_m, const float rgba[4]) {
  mjvGeom* g = add_geom(scene);
  if (!g) return;
  const mjtNum size[3] = {radius_m, radius_m, radius_m};
  const mjtNum pos[3] = {p.x(), p.y(), p.z()};
  mjv_initGeom(g, mjGEOM_SPHERE, size, pos, nullptr, rgba);
  g->emission = 0.6f;  // markers read at a glance whatever the lighting
}

}  // namespace

const cv::Mat3b& SceneView::render(const projection::Isometry3d& T_world_eye, const projection::Intrinsics& K,
                                   const ViewOverlay& overlay) {
  sb::RenderCamera camera;
  camera.T_world_cam = T_world_eye;
  camera.intrinsics = K;
  sb::RenderRequest what;
  what.decorate = [&overlay](mjvScene* scene) {
    static constexpr float kGrasp[4] = {0.0f, 1.0f, 0.0f, 0.55f};   // the mask colours (anchor.proto)
    static constexpr float kPlace[4] = {0.0f, 0.0f, 1.0f, 0.55f};
    static constexpr float kRayHit[4] = {1.0f, 0.85f, 0.1f, 1.0f};  // amber: the ray is on something
    static constexpr float kRayMiss[4] = {0.8f, 0.8f, 0.8f, 0.6f};
    static constexpr float kHit[4] = {1.0f, 1.0f, 1.0f, 1.0f};
    for (const ViewOverlay::Mark& a : overlay.anchors) {
      add_sphere(scene, a.p_world, a.radius_m, a.kind == v1::PLACE ? kPlace : kGrasp);
    }
    if (overlay.ray) {
      const Eigen::Vector3d a = overlay.ray_origin_world;
      const Eigen::Vector3d b =
          overlay.hit_world ? *overlay.hit_world : Eigen::Vector3d(a + 2.0 * overlay.ray_direction_world.normalized());
      if (mjvGeom* g = add_geom(scene)) {
        const mjtNum size[3] = {0.002, 0.002, 0.002};
        mjv_initGeom(g, mjGEOM_CAPSULE, size, nullptr, nullptr, overlay.hit_world ? kRayHit : kRayMiss);
        mjv_makeConnector(g, mjGEOM_CAPSULE, 0.002, a.x(), a.y(), a.z(), b.x(), b.y(), b.z());
        g->emission = 0.6f;
      }
      if (overlay.hit_world) add_sphere(scene, *overlay.hit_world, 0.006, kHit);
    }
  };
  impl_->renderer->render(impl_->data, camera, &impl_->frame, what);
  return impl_->frame.rgb;
}

std::string SceneView::gl_renderer() const { return impl_->renderer->gl_renderer(); }

void eye_camera(const Eigen::Isometry3d& T_world_stage, const Eigen::Isometry3d& T_stage_view, double angle_left,
                double angle_right, double angle_up, double angle_down, int width, int height,
                projection::Isometry3d* T_world_eye, projection::Intrinsics* K) {
  // OpenXR views have MuJoCo's camera axes (look down -z, y up): one conversion to the optical frame.
  *T_world_eye = projection::T_world_cam_from_mujoco(T_world_stage * T_stage_view);
  const double tl = std::tan(angle_left), tr = std::tan(angle_right), tu = std::tan(angle_up), td = std::tan(angle_down);
  K->width = width;
  K->height = height;
  K->fx = width / (tr - tl);
  K->fy = K->fx;
  // Pixel centres at integer coordinates: the image's left edge (x = -0.5) is at the left fov angle.
  K->cx = -tl * K->fx - 0.5;
  // Vertically about the fov's own centre line (exact when the fov's aspect is the image's).
  const double centre_v = 0.5 * (tu + td);  // tan of the centre line, y up
  K->cy = 0.5 * height - 0.5 + centre_v * K->fy;
}

}  // namespace spacevla::xr_client
