// Shared helpers of the anchor server integration tests: a temp directory, an in-process engine +
// gRPC server on loopback with a real SQLite file, a client stub with a deadline on every call, and
// the standard test scene (DESIGN.md §4 frames).
//
// Standard scene (world frame, z up, metres):
//   table  at identity: its frame's origin is the centre of the top surface, so the top is z = 0
//   mug    at (0.1, 0, 0): body radius 0.04, height 0.095, handle along +x, handle grasp point at
//          object (0.075, 0, 0.05) = world (0.175, 0, 0.05)
//   pot    at (-0.2, 0.1, 0)
#pragma once

#include <gtest/gtest.h>
#include <grpcpp/grpcpp.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "spacevla/anchor_server/engine.hpp"
#include "spacevla/anchor_server/service.hpp"
#include "spacevla/projection/camera.hpp"
#include "spacevla/v1/anchor.grpc.pb.h"
#include "spacevla/wire/convert.hpp"

namespace spacevla::anchor_server::testing {

namespace fs = std::filesystem;
namespace pj = spacevla::projection;
using grpc::Status;
using grpc::StatusCode;

inline const pj::Vector3d kMugPosition{0.1, 0.0, 0.0};
inline const pj::Vector3d kPotPosition{-0.2, 0.1, 0.0};
inline const pj::Vector3d kMugHandleWorld{0.175, 0.0, 0.05};  // objects.json handle point + mug pose
constexpr double kMugRadius = 0.04;
constexpr double kMugHeight = 0.095;

// A fresh directory under $TMPDIR (or /tmp), removed with everything in it on destruction.
class TempDir {
 public:
  TempDir() {
    const char* base = std::getenv("TMPDIR");
    std::string tmpl = std::string(base && *base ? base : "/tmp") + "/anchor_server_test_XXXXXX";
    std::vector<char> buf(tmpl.begin(), tmpl.end());
    buf.push_back('\0');
    if (::mkdtemp(buf.data()) == nullptr) throw std::runtime_error("mkdtemp failed for " + tmpl);
    path_ = buf.data();
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const fs::path& path() const { return path_; }
  std::string file(const std::string& name) const { return (path_ / name).string(); }

 private:
  fs::path path_;
};

inline std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

inline void write_file(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

// A client context with a deadline: every test call has one.
class Ctx : public grpc::ClientContext {
 public:
  explicit Ctx(int seconds = 10) { set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(seconds)); }
};

// ---- proto builders --------------------------------------------------------------------------------

inline v1::Vec3 vec3(double x, double y, double z) {
  v1::Vec3 v;
  v.set_x(x);
  v.set_y(y);
  v.set_z(z);
  return v;
}
inline v1::Vec3 vec3(const pj::Vector3d& p) { return vec3(p.x(), p.y(), p.z()); }
inline pj::Vector3d eig(const v1::Vec3& v) { return {v.x(), v.y(), v.z()}; }

inline v1::Pose pose_at(double x, double y, double z) {
  v1::Pose p;
  *p.mutable_translation() = vec3(x, y, z);
  p.mutable_rotation()->set_qw(1.0);
  return p;
}

inline v1::SceneObject asset_object(const std::string& id, const std::string& asset, const v1::Pose& pose) {
  v1::SceneObject o;
  o.set_object_id(id);
  o.set_asset(asset);
  *o.mutable_t_world_object() = pose;
  return o;
}

inline v1::ObjectState object_state(const std::string& id, const pj::Vector3d& p) {
  v1::ObjectState s;
  s.set_object_id(id);
  *s.mutable_t_world_object() = pose_at(p.x(), p.y(), p.z());
  return s;
}

inline v1::CreateSceneRequest standard_scene_request(const std::string& scene_id) {
  v1::CreateSceneRequest req;
  req.set_scene_id(scene_id);
  *req.add_objects() = asset_object("table", "table", pose_at(0, 0, 0));
  *req.add_objects() = asset_object("mug", "mug", pose_at(kMugPosition.x(), kMugPosition.y(), kMugPosition.z()));
  *req.add_objects() = asset_object("pot", "pot", pose_at(kPotPosition.x(), kPotPosition.y(), kPotPosition.z()));
  return req;
}

// Pinhole camera at `eye` looking at `target` (pj::look_at), no distortion.
inline pj::Camera make_camera(const pj::Vector3d& eye, const pj::Vector3d& target, int width = 224, int height = 224,
                              double f = 200.0) {
  pj::Camera c;
  c.intrinsics = pj::Intrinsics{width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0};
  c.T_world_cam = pj::look_at(eye, target);
  return c;
}
inline v1::CameraModel camera_proto(const pj::Camera& c) {
  v1::CameraModel m;
  wire::to_proto(c, &m);
  return m;
}

// Independent pinhole projection (no distortion), for checking mask centres.
inline pj::Vector2d pinhole(const pj::Camera& c, const pj::Vector3d& p_world) {
  const pj::Vector3d p = c.T_world_cam.inverse() * p_world;
  return {c.intrinsics.fx * p.x() / p.z() + c.intrinsics.cx, c.intrinsics.fy * p.y() / p.z() + c.intrinsics.cy};
}

// The mask camera: 224x224, f = 200, looking at the mug's mid-height from 0.5 m, from +x (the
// handle side), a little -y, and above.
inline pj::Vector3d mask_camera_eye() {
  const pj::Vector3d target = kMugPosition + pj::Vector3d(0, 0, 0.05);
  return target + 0.5 * pj::Vector3d(1.0, -0.35, 0.55).normalized();
}
inline pj::Camera mask_camera() { return make_camera(mask_camera_eye(), kMugPosition + pj::Vector3d(0, 0, 0.05)); }

// A binary STL of the axis-aligned box [lo, hi] (12 triangles, outward normals).
inline std::string binary_stl_box(const pj::Vector3d& lo, const pj::Vector3d& hi) {
  auto corner = [&](int i) {
    return Eigen::Vector3f(static_cast<float>((i & 1) ? hi.x() : lo.x()), static_cast<float>((i & 2) ? hi.y() : lo.y()),
                           static_cast<float>((i & 4) ? hi.z() : lo.z()));
  };
  const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  std::string out(80, '\0');
  out.replace(0, 20, "spacevla test cube  ");
  auto put_u32 = [&](uint32_t v) { out.append(reinterpret_cast<const char*>(&v), 4); };
  auto put_vec = [&](const Eigen::Vector3f& v) {
    for (int k = 0; k < 3; ++k) {
      const float f = v[k];
      out.append(reinterpret_cast<const char*>(&f), 4);
    }
  };
  put_u32(12);
  for (const auto& q : quads) {
    const int tris[2][3] = {{q[0], q[1], q[2]}, {q[0], q[2], q[3]}};
    for (const auto& t : tris) {
      const Eigen::Vector3f a = corner(t[0]), b = corner(t[1]), c = corner(t[2]);
      put_vec((b - a).cross(c - a).normalized());
      put_vec(a);
      put_vec(b);
      put_vec(c);
      const uint16_t attr = 0;
      out.append(reinterpret_cast<const char*>(&attr), 2);
    }
  }
  return out;
}

// ---- an engine + server + stub on loopback -----------------------------------------------------------

struct HarnessOptions {
  size_t watch_history_events = EngineOptions{}.watch_history_events;
  std::string bearer_token;
  std::string tls_cert_file;
  std::string tls_key_file;
};

class Harness {
 public:
  explicit Harness(const std::string& db_path, const HarnessOptions& options = {}) : db_path_(db_path) {
    EngineOptions eo;
    eo.db_path = db_path;
    eo.assets_dir = SPACEVLA_ASSETS_DIR;
    eo.watch_history_events = options.watch_history_events;
    engine_ = std::make_unique<AnchorEngine>(eo);
    ServerConfig config;
    config.listen_address = "127.0.0.1:0";
    config.bearer_token = options.bearer_token;
    config.tls_cert_file = options.tls_cert_file;
    config.tls_key_file = options.tls_key_file;
    server_ = std::make_unique<AnchorServer>(*engine_, config);
    if (options.tls_cert_file.empty()) {
      channel_ = grpc::CreateChannel("127.0.0.1:" + std::to_string(server_->port()), grpc::InsecureChannelCredentials());
      stub_ = v1::AnchorService::NewStub(channel_);
    }
  }
  ~Harness() { stop(); }

  void stop() {
    stub_.reset();
    channel_.reset();
    server_.reset();  // Shutdown: ends open streams, waits for calls
    engine_.reset();
  }

  v1::AnchorService::Stub& stub() { return *stub_; }
  AnchorEngine& engine() { return *engine_; }
  AnchorServer& server() { return *server_; }
  int port() const { return server_->port(); }
  const std::shared_ptr<grpc::Channel>& channel() const { return channel_; }

  // Wrappers with a deadline; each returns the status and fills *out.
#define SPACEVLA_TEST_RPC(Method, Request, Response)         \
  Status Method(const v1::Request& req, v1::Response* out) { \
    Ctx ctx;                                                  \
    return stub_->Method(&ctx, req, out);                     \
  }
  SPACEVLA_TEST_RPC(CreateScene, CreateSceneRequest, Scene)
  SPACEVLA_TEST_RPC(GetScene, GetSceneRequest, Scene)
  SPACEVLA_TEST_RPC(ListScenes, ListScenesRequest, ListScenesResponse)
  SPACEVLA_TEST_RPC(DeleteScene, DeleteSceneRequest, DeleteSceneResponse)
  SPACEVLA_TEST_RPC(AddObject, AddObjectRequest, Scene)
  SPACEVLA_TEST_RPC(SetObjectPoses, SetObjectPosesRequest, Scene)
  SPACEVLA_TEST_RPC(SetStage, SetStageRequest, Scene)
  SPACEVLA_TEST_RPC(CreateAnchor, CreateAnchorRequest, Anchor)
  SPACEVLA_TEST_RPC(GetAnchor, GetAnchorRequest, Anchor)
  SPACEVLA_TEST_RPC(ListAnchors, ListAnchorsRequest, ListAnchorsResponse)
  SPACEVLA_TEST_RPC(UpdateAnchor, UpdateAnchorRequest, Anchor)
  SPACEVLA_TEST_RPC(DeleteAnchor, DeleteAnchorRequest, DeleteAnchorResponse)
  SPACEVLA_TEST_RPC(Raycast, RaycastRequest, RaycastResponse)
  SPACEVLA_TEST_RPC(RenderMasks, RenderMasksRequest, RenderMasksResponse)
#undef SPACEVLA_TEST_RPC

  // The standard scene; fails the test (and returns false) when it cannot be created.
  bool create_standard_scene(const std::string& scene_id) {
    v1::Scene scene;
    const Status s = CreateScene(standard_scene_request(scene_id), &scene);
    EXPECT_TRUE(s.ok()) << s.error_message();
    return s.ok();
  }

  // Anchor by a world ray.
  Status anchor_by_ray(const std::string& scene_id, v1::AnchorKind kind, const pj::Vector3d& origin,
                       const pj::Vector3d& direction, v1::Anchor* out, double radius_m = 0.0,
                       bool attach_to_world = false) {
    v1::CreateAnchorRequest req;
    req.set_scene_id(scene_id);
    req.set_kind(kind);
    req.set_radius_m(radius_m);
    req.set_author("test");
    *req.mutable_ray()->mutable_origin_world() = vec3(origin);
    *req.mutable_ray()->mutable_direction_world() = vec3(direction);
    req.mutable_ray()->set_attach_to_world(attach_to_world);
    return CreateAnchor(req, out);
  }

  // The standard anchors: grasp on the mug handle (horizontal ray from +x at z = 0.05) and place on
  // the table at (0.22, -0.1, 0) (ray straight down).
  Status grasp_on_handle(const std::string& scene_id, v1::Anchor* out, double radius_m = 0.02) {
    return anchor_by_ray(scene_id, v1::GRASP, {0.5, 0.0, 0.05}, {-1, 0, 0}, out, radius_m);
  }
  Status place_on_table(const std::string& scene_id, v1::Anchor* out, double radius_m = 0.02) {
    return anchor_by_ray(scene_id, v1::PLACE, {0.22, -0.1, 0.5}, {0, 0, -1}, out, radius_m);
  }

 private:
  std::string db_path_;
  std::unique_ptr<AnchorEngine> engine_;
  std::unique_ptr<AnchorServer> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::AnchorService::Stub> stub_;
};

// Fixture: a temp dir with anchors.db, and a harness serving it.
class ServerTest : public ::testing::Test {
 protected:
  void SetUp() override { h_ = std::make_unique<Harness>(dir_.file("anchors.db")); }
  void TearDown() override { h_.reset(); }
  Harness& h() { return *h_; }

  TempDir dir_;
  std::unique_ptr<Harness> h_;
};

// "code: message" for assertion output.
inline std::string describe(const Status& s) {
  return std::to_string(static_cast<int>(s.error_code())) + ": " + s.error_message();
}

// Success iff `s` has `code` and its message names `needle` (a field path, usually).
inline ::testing::AssertionResult StatusIs(const Status& s, StatusCode code, const std::string& needle) {
  if (s.error_code() != code) {
    return ::testing::AssertionFailure() << "status " << describe(s) << ", expected code " << static_cast<int>(code);
  }
  if (s.error_message().find(needle) == std::string::npos) {
    return ::testing::AssertionFailure() << "message '" << s.error_message() << "' does not name '" << needle << "'";
  }
  return ::testing::AssertionSuccess();
}
#define EXPECT_STATUS(status, code, needle) \
  EXPECT_TRUE(::spacevla::anchor_server::testing::StatusIs((status), (code), (needle)))

}  // namespace spacevla::anchor_server::testing
