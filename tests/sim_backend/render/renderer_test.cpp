// Headless MuJoCo rendering against the projection::Camera model: colours, pixel positions, depth,
// segmentation, backend selection. A tiny inline scene: a floor plane, a red box, a small emissive
// green sphere at a known world point.
#include "spacevla/sim_backend/renderer.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <unistd.h>

namespace spacevla::sim_backend {
namespace {

using projection::Isometry3d;
using projection::Vector2d;
using projection::Vector3d;

const Vector3d kSphereCentre(-0.2, 0.15, 0.25);
constexpr double kSphereRadius = 0.01;
const Vector3d kBoxCentre(0.3, 0.0, 0.1);
constexpr double kBoxHalf = 0.1;

constexpr const char* kSceneXml = R"(
<mujoco model="render_test">
  <visual>
    <global offwidth="32" offheight="32"/>
    <map znear="0.01" zfar="50"/>
  </visual>
  <statistic extent="2" center="0 0 0.2"/>
  <asset>
    <material name="red" rgba="1 0 0 1" specular="0"/>
    <material name="glow" rgba="0 1 0 1" emission="1" specular="0" shininess="0" reflectance="0"/>
  </asset>
  <worldbody>
    <light pos="0.5 -0.5 2.5" dir="-0.2 0.2 -1" castshadow="true"/>
    <geom name="floor" type="plane" size="3 3 0.1" rgba="0.6 0.6 0.6 1"/>
    <body name="box" pos="0.3 0 0.1">
      <geom name="box" type="box" size="0.1 0.1 0.1" material="red"/>
      <site name="tag" pos="0 0 0.13" size="0.03" rgba="0 0 1 1"/>
    </body>
    <body name="marker" pos="-0.2 0.15 0.25">
      <geom name="marker" type="sphere" size="0.01" material="glow" contype="0" conaffinity="0"/>
    </body>
    <camera name="overview" pos="1.4 -0.3 0.9" xyaxes="0.2 0.98 0 -0.55 0.11 0.83" fovy="50"/>
  </worldbody>
</mujoco>
)";

struct ModelDeleter {
  void operator()(mjModel* m) const { mj_deleteModel(m); }
};
struct DataDeleter {
  void operator()(mjData* d) const { mj_deleteData(d); }
};

struct Scene {
  std::unique_ptr<mjModel, ModelDeleter> model;
  std::unique_ptr<mjData, DataDeleter> data;
};

Scene load_scene() {
  // One file per process: ctest may run these tests in parallel.
  const std::string path =
      ::testing::TempDir() + "spacevla_render_test_scene_" + std::to_string(getpid()) + ".xml";
  std::ofstream(path) << kSceneXml;
  char error[1000] = "";
  Scene s;
  s.model.reset(mj_loadXML(path.c_str(), nullptr, error, sizeof error));
  std::remove(path.c_str());
  if (!s.model) throw std::runtime_error(std::string("mj_loadXML: ") + error);
  s.data.reset(mj_makeData(s.model.get()));
  mj_forward(s.model.get(), s.data.get());
  return s;
}

bool is_marker_green(const cv::Vec3b& c) { return c[1] > 160 && c[0] < 100 && c[2] < 100; }
// The box is pure red under white light: any lit or shaded face has G = B = 0 (floor: R = G = B).
bool is_box_red(const cv::Vec3b& c) { return c[0] > 40 && 4 * c[1] < c[0] && 4 * c[2] < c[0]; }

// Centroid (u, v) of the marker's pixels; false when fewer than 3.
bool marker_centroid(const cv::Mat3b& rgb, Vector2d* uv, int* count) {
  double su = 0, sv = 0;
  int n = 0;
  for (int v = 0; v < rgb.rows; ++v) {
    for (int u = 0; u < rgb.cols; ++u) {
      if (is_marker_green(rgb(v, u))) {
        su += u;
        sv += v;
        ++n;
      }
    }
  }
  *count = n;
  if (n < 3) return false;
  *uv = Vector2d(su / n, sv / n);
  return true;
}

// z (camera frame) of the first hit of the ray through pixel uv with the marker sphere; NaN if none.
double sphere_hit_depth(const projection::Camera& cam, const Vector2d& uv) {
  const Vector3d dir = cam.ray_cam(uv);
  const Vector3d c = cam.T_world_cam.inverse() * kSphereCentre;
  const double b = dir.dot(c);
  const double disc = b * b - (c.squaredNorm() - kSphereRadius * kSphereRadius);
  if (disc < 0) return std::nan("");
  return (b - std::sqrt(disc)) * dir.z();
}

// Five moving cameras (one rolled), all seeing the marker unoccluded.
std::vector<Isometry3d> moving_poses() {
  std::vector<Isometry3d> poses;
  const Vector3d targets[5] = {{0, 0, 0.15}, {-0.1, 0.1, 0.2}, {0.1, -0.1, 0.1}, {-0.3, 0.3, 0.3}, {0, 0.2, 0.2}};
  for (int i = 0; i < 5; ++i) {
    const double az = -0.6 + 0.45 * i;
    const double radius = 1.1 + 0.1 * i, height = 0.6 + 0.1 * i;
    const Vector3d eye(radius * std::cos(az), radius * std::sin(az), height);
    Isometry3d T = projection::look_at(eye, targets[i]);
    if (i == 3) T.linear() = T.linear() * Eigen::AngleAxisd(0.4, Vector3d::UnitZ()).toRotationMatrix();  // roll
    poses.push_back(T);
  }
  return poses;
}

class RendererTest : public ::testing::Test {
 protected:
  // The default backend here; SPACEVLA_GL=osmesa runs the same checks on OSMesa.
  void SetUp() override { scene_ = load_scene(); }
  Scene scene_;
};

TEST_F(RendererTest, DefaultBackendRendersTheBoxColour) {
  Renderer renderer(scene_.model.get());
  EXPECT_EQ(renderer.width(), 224);
  EXPECT_EQ(renderer.height(), 224);
  EXPECT_NE(renderer.backend(), GlBackend::kAuto);
  std::printf("GL backend %s: %s\n", to_string(renderer.backend()), renderer.gl_renderer().c_str());
  const RenderCamera cam = RenderCamera::free_camera(
      projection::look_at(Vector3d(1.3, -0.4, 0.9), Vector3d(0.1, 0, 0.1)), 45.0);
  const Frame f = renderer.render(scene_.data.get(), cam);
  ASSERT_EQ(f.rgb.rows, 224);
  ASSERT_EQ(f.rgb.cols, 224);
  cv::Scalar mean, stddev;
  cv::meanStdDev(f.rgb, mean, stddev);
  EXPECT_GT(stddev[0] + stddev[1] + stddev[2], 20.0) << "image looks blank";
  // The top face's centre, and the face facing the camera.
  const projection::Camera model = renderer.camera_model(scene_.data.get(), cam);
  for (const Vector3d& p : {Vector3d(kBoxCentre + Vector3d(0, 0, kBoxHalf)),
                            Vector3d(kBoxCentre + Vector3d(kBoxHalf, 0, 0))}) {
    Vector2d uv;
    ASSERT_TRUE(model.project_world(p, &uv));
    const cv::Vec3b c = f.rgb(static_cast<int>(std::lround(uv.y())), static_cast<int>(std::lround(uv.x())));
    EXPECT_TRUE(is_box_red(c)) << "pixel " << uv.transpose() << " is (" << int(c[0]) << "," << int(c[1]) << ","
                               << int(c[2]) << "), expected the box's red (R first: RGB order, top-left origin)";
  }
  // A second renderer (own context) in between does not disturb the first.
  {
    Renderer other(scene_.model.get(), 64, 48);
    const Frame g = other.render(scene_.data.get(), cam);
    EXPECT_EQ(g.rgb.cols, 64);
    const Frame again = renderer.render(scene_.data.get(), cam);
    EXPECT_EQ(cv::norm(again.rgb, f.rgb, cv::NORM_INF), 0.0);
  }
  // Top-left origin: the floor is in the lower part of the image, the black background above the horizon.
  const cv::Vec3b top = f.rgb(2, 112), bottom = f.rgb(221, 112);
  EXPECT_LT(top[0] + top[1] + top[2], bottom[0] + bottom[1] + bottom[2]) << "image looks upside down";
}

// Sites are code markers: hidden unless asked for (a policy must not see the grasp sites).
TEST_F(RendererTest, SitesAreHiddenUnlessAskedFor) {
  const RenderCamera cam = RenderCamera::free_camera(
      projection::look_at(Vector3d(1.3, -0.4, 0.9), Vector3d(0.1, 0, 0.1)), 45.0);
  const Vector3d tag = kBoxCentre + Vector3d(0, 0, 0.13);
  auto tag_pixel = [&](bool show_sites) {
    RendererOptions options;
    options.show_sites = show_sites;
    Renderer renderer(scene_.model.get(), options);
    const Frame f = renderer.render(scene_.data.get(), cam);
    Vector2d uv;
    EXPECT_TRUE(renderer.camera_model(scene_.data.get(), cam).project_world(tag, &uv));
    return f.rgb(static_cast<int>(std::lround(uv.y())), static_cast<int>(std::lround(uv.x())));
  };
  const cv::Vec3b shown = tag_pixel(true), hidden = tag_pixel(false);
  EXPECT_TRUE(shown[2] > 100 && shown[0] < 60 && shown[1] < 60)
      << "site not drawn with show_sites: (" << int(shown[0]) << "," << int(shown[1]) << "," << int(shown[2]) << ")";
  EXPECT_FALSE(hidden[2] > 100 && hidden[0] < 60 && hidden[1] < 60)
      << "site drawn by default: (" << int(hidden[0]) << "," << int(hidden[1]) << "," << int(hidden[2]) << ")";
}

TEST_F(RendererTest, MarkerLandsWhereTheCameraModelProjectsItAndDepthIsOpticalZ) {
  RendererOptions options;
  options.width = 320;  // non-square on purpose: checks the aspect ratio and cx != cy
  options.height = 240;
  Renderer renderer(scene_.model.get(), options);
  Frame f;
  const RenderRequest what{true, true, false, {}};
  int i = 0;
  for (const Isometry3d& T_world_cam : moving_poses()) {
    const RenderCamera cam = RenderCamera::free_camera(T_world_cam, 40.0 + 5.0 * i);
    renderer.render(scene_.data.get(), cam, &f, what);
    const projection::Camera model = renderer.camera_model(scene_.data.get(), cam);
    Vector2d expected, found;
    ASSERT_TRUE(model.project_world(kSphereCentre, &expected)) << "pose " << i;
    ASSERT_GT(expected.x(), 5);
    ASSERT_LT(expected.x(), 315);
    ASSERT_GT(expected.y(), 5);
    ASSERT_LT(expected.y(), 235);
    int count = 0;
    ASSERT_TRUE(marker_centroid(f.rgb, &found, &count)) << "pose " << i << ": marker not found (" << count << " px)";
    EXPECT_LT((found - expected).norm(), 1.0)
        << "pose " << i << ": marker at " << found.transpose() << ", camera model says " << expected.transpose();
    const int u = static_cast<int>(std::lround(found.x())), v = static_cast<int>(std::lround(found.y()));
    const double z_centre = (T_world_cam.inverse() * kSphereCentre).z();
    const double z_hit = sphere_hit_depth(model, Vector2d(u, v));
    const float depth = f.depth_m(v, u);
    EXPECT_NEAR(depth, z_centre, kSphereRadius + 0.01) << "pose " << i;
    if (std::isfinite(z_hit)) {
      EXPECT_NEAR(depth, z_hit, 0.01) << "pose " << i << " (ray/sphere hit)";
    }
    // A floor pixel: the depth there is the ray/plane hit's camera z.
    const Vector2d floor_uv(160, 230);
    const Vector3d d_world = model.ray_world(floor_uv);
    const Vector3d o = T_world_cam.translation();
    if (d_world.z() < -1e-3) {
      const Vector3d hit = o + d_world * (-o.z() / d_world.z());
      const double z_floor = (T_world_cam.inverse() * hit).z();
      if (!is_box_red(f.rgb(230, 160))) {
        EXPECT_NEAR(f.depth_m(230, 160), z_floor, 0.01) << "pose " << i << " floor pixel";
      }
    }
    std::printf("pose %d: marker %6.2f %6.2f (model %6.2f %6.2f, %d px), depth %.4f m, optical z %.4f, ray hit %.4f\n",
                i, found.x(), found.y(), expected.x(), expected.y(), count, depth, z_centre, z_hit);
    ++i;
  }
  // Background (nothing drawn) is +inf.
  renderer.render(scene_.data.get(), RenderCamera::free_camera(projection::look_at(Vector3d(0, 0, 1), Vector3d(0, 0, 5)), 45), &f, what);
  EXPECT_TRUE(std::isinf(f.depth_m(120, 160)));
}

TEST_F(RendererTest, OffCentrePinholeCameraMatches) {
  Renderer renderer(scene_.model.get(), 320, 240);
  projection::Camera pinhole;
  pinhole.intrinsics = projection::Intrinsics{320, 240, 300.0, 300.0, 159.5 + 17.0, 119.5 - 11.0};
  Frame f;
  int i = 0;
  for (const Isometry3d& T_world_cam : moving_poses()) {
    pinhole.T_world_cam = T_world_cam;
    const RenderCamera cam = RenderCamera::from_camera(pinhole);
    renderer.render(scene_.data.get(), cam, &f, RenderRequest{true, true, false, {}});
    const projection::Camera model = renderer.camera_model(scene_.data.get(), cam);
    EXPECT_EQ(model.intrinsics.cx, pinhole.intrinsics.cx);
    Vector2d expected, found;
    int count = 0;
    ASSERT_TRUE(pinhole.project_world(kSphereCentre, &expected));
    ASSERT_TRUE(marker_centroid(f.rgb, &found, &count)) << "pose " << i;
    EXPECT_LT((found - expected).norm(), 1.0) << "pose " << i << ": " << found.transpose() << " vs "
                                              << expected.transpose();
    const int u = static_cast<int>(std::lround(found.x())), v = static_cast<int>(std::lround(found.y()));
    EXPECT_NEAR(f.depth_m(v, u), (T_world_cam.inverse() * kSphereCentre).z(), kSphereRadius + 0.01);
    ++i;
  }
  projection::Camera bad = pinhole;
  bad.intrinsics.fy = 310.0;
  EXPECT_THROW(renderer.render(scene_.data.get(), RenderCamera::from_camera(bad)), std::invalid_argument);
  bad = pinhole;
  bad.intrinsics.width = 640;
  EXPECT_THROW(renderer.render(scene_.data.get(), RenderCamera::from_camera(bad)), std::invalid_argument);
  bad = pinhole;
  bad.distortion.k1 = 0.1;
  EXPECT_THROW(RenderCamera::from_camera(bad), std::invalid_argument);
}

TEST_F(RendererTest, ModelCameraMatchesItsCameraModel) {
  Renderer renderer(scene_.model.get(), 320, 240);
  const int cam_id = mj_name2id(scene_.model.get(), mjOBJ_CAMERA, "overview");
  ASSERT_GE(cam_id, 0);
  const RenderCamera cam = RenderCamera::model_camera(cam_id);
  const Frame f = renderer.render(scene_.data.get(), cam);
  const projection::Camera model = renderer.camera_model(scene_.data.get(), cam);
  EXPECT_NEAR(model.intrinsics.fy, 120.0 / std::tan(25.0 * M_PI / 180.0), 1e-9);
  Vector2d expected, found;
  int count = 0;
  ASSERT_TRUE(model.project_world(kSphereCentre, &expected));
  ASSERT_TRUE(marker_centroid(f.rgb, &found, &count));
  EXPECT_LT((found - expected).norm(), 1.0) << found.transpose() << " vs " << expected.transpose();
  EXPECT_THROW(renderer.render(scene_.data.get(), RenderCamera::model_camera(7)), std::invalid_argument);
}

TEST_F(RendererTest, SegmentationLabelsTheBoxWithItsGeomAndBody) {
  Renderer renderer(scene_.model.get());
  const RenderCamera cam = RenderCamera::free_camera(
      projection::look_at(Vector3d(1.2, 0.5, 0.8), Vector3d(0.1, 0, 0.1)), 50.0);
  const Frame f = renderer.render(scene_.data.get(), cam, RenderRequest{true, false, true, {}});
  const int box_geom = mj_name2id(scene_.model.get(), mjOBJ_GEOM, "box");
  const int box_body = mj_name2id(scene_.model.get(), mjOBJ_BODY, "box");
  const int floor_geom = mj_name2id(scene_.model.get(), mjOBJ_GEOM, "floor");
  ASSERT_GE(box_geom, 0);
  ASSERT_GE(box_body, 0);
  int red = 0, red_labelled_box = 0, labelled_box = 0, labelled_floor = 0, invalid = 0;
  for (int v = 0; v < f.rgb.rows; ++v) {
    for (int u = 0; u < f.rgb.cols; ++u) {
      const int g = f.geom_id(v, u);
      if (g == box_geom) {
        ++labelled_box;
        EXPECT_EQ(f.body_id(v, u), box_body);
      }
      if (g == floor_geom) ++labelled_floor;
      if (g < -1 || g >= scene_.model->ngeom) ++invalid;
      if (is_box_red(f.rgb(v, u))) {
        ++red;
        if (g == box_geom) ++red_labelled_box;
      }
    }
  }
  std::printf("segmentation: %d red px, %d of them labelled box; %d box px, %d floor px\n", red, red_labelled_box,
              labelled_box, labelled_floor);
  EXPECT_EQ(invalid, 0);
  ASSERT_GT(red, 500);
  EXPECT_GE(red_labelled_box, 0.99 * red);
  EXPECT_LE(labelled_box, 1.1 * red + 200);  // the box's edges may be darker than "red" but no more
  EXPECT_GT(labelled_floor, 1000);
  // Segmentation alone skips the RGB pass.
  Frame only;
  renderer.render(scene_.data.get(), cam, &only, RenderRequest{false, false, true, {}});
  EXPECT_TRUE(only.rgb.empty());
  EXPECT_EQ(cv::countNonZero(only.geom_id != f.geom_id), 0);
}

TEST_F(RendererTest, SegmentationIsNotBlendedByMultisampling) {
  const RenderCamera cam = RenderCamera::free_camera(
      projection::look_at(Vector3d(1.2, 0.5, 0.8), Vector3d(0.1, 0, 0.1)), 50.0);
  const RenderRequest seg{false, false, true, {}};
  Frame msaa, plain;
  {
    RendererOptions o;
    o.multisamples = 4;
    Renderer r(scene_.model.get(), o);
    r.render(scene_.data.get(), cam, &msaa, seg);
  }
  {
    RendererOptions o;
    o.multisamples = 0;
    Renderer r(scene_.model.get(), o);
    r.render(scene_.data.get(), cam, &plain, seg);
  }
  const int differ = cv::countNonZero(msaa.geom_id != plain.geom_id);
  std::printf("segmentation with 4x MSAA vs none: %d of %d pixels differ\n", differ, 224 * 224);
  EXPECT_LE(differ, 0.002 * 224 * 224);
}

TEST_F(RendererTest, BadBackendNamesAreRejectedClearly) {
  RendererOptions options;
  options.gl_backend = "vulkan";
  try {
    Renderer r(scene_.model.get(), options);
    FAIL() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("RendererOptions.gl_backend"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("'vulkan'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("auto, egl or osmesa"), std::string::npos) << e.what();
  }
  const char* old = std::getenv("SPACEVLA_GL");
  const std::string saved = old ? old : "";
  setenv("SPACEVLA_GL", "glx", 1);
  try {
    Renderer r(scene_.model.get());
    FAIL() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("SPACEVLA_GL: 'glx'"), std::string::npos) << e.what();
  }
  if (old) setenv("SPACEVLA_GL", saved.c_str(), 1); else unsetenv("SPACEVLA_GL");
  EXPECT_EQ(parse_gl_backend("EGL"), GlBackend::kEgl);
  EXPECT_EQ(parse_gl_backend("OSMesa"), GlBackend::kOsmesa);
  EXPECT_EQ(parse_gl_backend("auto"), GlBackend::kAuto);
  RendererOptions tiny;
  tiny.width = 0;
  EXPECT_THROW(Renderer(scene_.model.get(), tiny), std::invalid_argument);
}

TEST_F(RendererTest, Timing) {
  const RenderCamera cam = RenderCamera::free_camera(
      projection::look_at(Vector3d(1.3, -0.4, 0.9), Vector3d(0.1, 0, 0.1)), 45.0);
  for (const auto& [w, h] : {std::pair<int, int>{224, 224}, std::pair<int, int>{640, 480}}) {
    for (const int shadow_map : {4096, 1024}) {
      RendererOptions o;
      o.width = w;
      o.height = h;
      o.shadow_map_size = shadow_map;
      Renderer renderer(scene_.model.get(), o);
      Frame f;
      double ms[2];
      for (int shadows = 1; shadows >= 0; --shadows) {
        renderer.set_shadows(shadows == 1);
        renderer.render(scene_.data.get(), cam, &f);  // warm-up
        const int frames = 10;
        const auto t0 = std::chrono::steady_clock::now();
        for (int k = 0; k < frames; ++k) renderer.render(scene_.data.get(), cam, &f);
        ms[shadows] =
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() / frames;
      }
      std::printf("timing %dx%d (%s, shadow map %d): %.2f ms/frame with shadows, %.2f without (ratio %.2f)\n", w, h,
                  to_string(renderer.backend()), shadow_map, ms[1], ms[0], ms[1] / ms[0]);
      const std::string key = "ms_" + std::to_string(w) + "x" + std::to_string(h) + "_map" + std::to_string(shadow_map);
      RecordProperty(key + "_shadows", std::to_string(ms[1]));
      RecordProperty(key + "_noshadows", std::to_string(ms[0]));
      if (shadow_map == 1024) {
        renderer.set_shadows(false);
        const int frames = 5;
        const auto t0 = std::chrono::steady_clock::now();
        for (int k = 0; k < frames; ++k) renderer.render(scene_.data.get(), cam, &f, RenderRequest{true, true, true, {}});
        const double all =
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() / frames;
        std::printf("timing %dx%d: rgb + depth + segmentation, no shadows: %.2f ms/frame\n", w, h, all);
      }
    }
  }
}

struct ChildResult {
  int status = -1;
  std::string output;
};

// Runs this test binary again in a fresh process with `env` (shell assignments) and only `filter`.
ChildResult run_self(const std::string& env, const std::string& filter) {
  char self[4096];
  const ssize_t n = readlink("/proc/self/exe", self, sizeof self - 1);
  ChildResult r;
  if (n <= 0) return r;
  self[n] = '\0';
  const std::string cmd = env + " '" + std::string(self) + "' --gtest_filter=" + filter + " 2>&1";
  FILE* pipe = popen(cmd.c_str(), "r");
  if (!pipe) return r;
  char buf[512];
  while (fgets(buf, sizeof buf, pipe)) r.output += buf;
  r.status = pclose(pipe);
  return r;
}

// Backend selection when EGL has no vendor (glvnd told to load none): auto falls back to OSMesa, an
// explicit egl request fails with a message naming what was tried.
TEST(RendererBackendSelection, AutoFallsBackToOsmesaAndExplicitEglNamesWhatFailed) {
  if (std::getenv("SPACEVLA_GL")) GTEST_SKIP() << "SPACEVLA_GL is set; this test drives it itself";
  const std::string no_egl = "__EGL_VENDOR_LIBRARY_FILENAMES=/nonexistent/vendor.json";
  const ChildResult fallback = run_self(no_egl, "RendererTest.DefaultBackendRendersTheBoxColour");
  if (fallback.output.find("GL backend egl") != std::string::npos) {
    GTEST_SKIP() << "this libEGL ignores __EGL_VENDOR_LIBRARY_FILENAMES (not glvnd); cannot hide EGL";
  }
  if (fallback.output.find("osmesa: ") != std::string::npos && fallback.status != 0) {
    GTEST_SKIP() << "neither backend works without EGL here:\n" << fallback.output;
  }
  EXPECT_EQ(fallback.status, 0) << fallback.output;
  EXPECT_NE(fallback.output.find("GL backend osmesa"), std::string::npos) << fallback.output;

  const ChildResult refused = run_self(no_egl + " SPACEVLA_GL=egl", "RendererTest.DefaultBackendRendersTheBoxColour");
  EXPECT_NE(refused.status, 0) << refused.output;
  EXPECT_NE(refused.output.find("no headless GL context (backend 'egl'"), std::string::npos) << refused.output;
  EXPECT_NE(refused.output.find("Tried egl (surfaceless Mesa platform): "), std::string::npos) << refused.output;
}

// OSMesa cannot share a process with libEGL (docs/DESIGN.md §8). In a process that already loaded libEGL
// (the other tests here), the check re-runs itself in a fresh child process with only this test.
TEST(RendererOsmesa, ExplicitOsmesaWorksOrSkipsWithReason) {
  if (const char* env = std::getenv("SPACEVLA_GL"); env && *env && std::string(env) != "osmesa") {
    GTEST_SKIP() << "SPACEVLA_GL=" << env << " overrides the requested osmesa backend";
  }
  if (libegl_is_loaded()) {
    const ChildResult child = run_self("SPACEVLA_GL=osmesa", "RendererOsmesa.ExplicitOsmesaWorksOrSkipsWithReason");
    if (child.output.find("[  SKIPPED ]") != std::string::npos && child.status == 0) {
      GTEST_SKIP() << "child process skipped:\n" << child.output;
    }
    EXPECT_EQ(child.status, 0) << "child process (fresh, libEGL not loaded) failed:\n" << child.output;
    EXPECT_NE(child.output.find("[  PASSED  ] 1 test"), std::string::npos) << child.output;
    std::printf("%s", child.output.c_str());
    return;
  }
  Scene scene = load_scene();
  std::unique_ptr<Renderer> renderer;
  try {
    renderer = std::make_unique<Renderer>(scene.model.get(), 320, 240, "osmesa");
  } catch (const std::runtime_error& e) {
    GTEST_SKIP() << "OSMesa is not usable here: " << e.what();
  }
  ASSERT_EQ(renderer->backend(), GlBackend::kOsmesa);
  EXPECT_FALSE(libegl_is_loaded()) << "the OSMesa path must not load libEGL";
  std::printf("OSMesa: %s\n", renderer->gl_renderer().c_str());
  const RenderCamera cam = RenderCamera::free_camera(moving_poses()[1], 45.0);
  const Frame f = renderer->render(scene.data.get(), cam, RenderRequest{true, true, true, {}});
  Vector2d expected, found;
  int count = 0;
  ASSERT_TRUE(renderer->camera_model(scene.data.get(), cam).project_world(kSphereCentre, &expected));
  ASSERT_TRUE(marker_centroid(f.rgb, &found, &count)) << "OSMesa render has no marker";
  EXPECT_LT((found - expected).norm(), 1.0) << found.transpose() << " vs " << expected.transpose();
  const int box_geom = mj_name2id(scene.model.get(), mjOBJ_GEOM, "box");
  EXPECT_GT(cv::countNonZero(f.geom_id == box_geom), 100);
  // The process is now an OSMesa process: EGL is refused with a reason (SPACEVLA_GL would override).
  const char* old = std::getenv("SPACEVLA_GL");
  const std::string saved = old ? old : "";
  unsetenv("SPACEVLA_GL");
  try {
    Renderer egl(scene.model.get(), 64, 64, "egl");
    ADD_FAILURE() << "expected a refusal to mix backends";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("already renders with 'osmesa'"), std::string::npos) << e.what();
  }
  if (old) setenv("SPACEVLA_GL", saved.c_str(), 1);
}

}  // namespace
}  // namespace spacevla::sim_backend
