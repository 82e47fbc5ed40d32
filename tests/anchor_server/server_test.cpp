// The server as a whole: persistence across restarts (in process, and the real binary killed with
// SIGKILL), damaged stores, bearer-token auth, TLS and the health service (WatchAnchors: watch_test.cpp).
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>

#include <atomic>
#include <thread>

#include "health.grpc.pb.h"
#include "test_support.hpp"

extern char** environ;

namespace spacevla::anchor_server::testing {
namespace {

// ---- persistence (in process) ---------------------------------------------------------------------

void expect_same_anchor(const v1::Anchor& a, const v1::Anchor& b) {
  EXPECT_EQ(a.anchor_id(), b.anchor_id());
  EXPECT_EQ(a.scene_id(), b.scene_id());
  EXPECT_EQ(a.kind(), b.kind());
  EXPECT_EQ(a.parent_object_id(), b.parent_object_id());
  EXPECT_EQ(a.radius_m(), b.radius_m());
  EXPECT_EQ(a.active(), b.active());
  EXPECT_EQ(a.author(), b.author());
  EXPECT_EQ(a.created_unix_ms(), b.created_unix_ms());
  EXPECT_EQ(a.updated_unix_ms(), b.updated_unix_ms());
  const auto& ta = a.t_parent_anchor();
  const auto& tb = b.t_parent_anchor();
  EXPECT_NEAR((eig(ta.translation()) - eig(tb.translation())).norm(), 0.0, 1e-12);
  EXPECT_NEAR(ta.rotation().qw(), tb.rotation().qw(), 1e-12);
  EXPECT_NEAR(ta.rotation().qx(), tb.rotation().qx(), 1e-12);
  EXPECT_NEAR(ta.rotation().qy(), tb.rotation().qy(), 1e-12);
  EXPECT_NEAR(ta.rotation().qz(), tb.rotation().qz(), 1e-12);
  EXPECT_NEAR((eig(a.p_world()) - eig(b.p_world())).norm(), 0.0, 1e-12);
}

TEST(PersistenceTest, ReopenKeepsScenesAndAnchors) {
  TempDir dir;
  const std::string db = dir.file("anchors.db");
  v1::Anchor grasp, place, world;
  {
    Harness h(db);
    ASSERT_TRUE(h.create_standard_scene("s"));
    ASSERT_TRUE(h.grasp_on_handle("s", &grasp, 0.017).ok());
    ASSERT_TRUE(h.place_on_table("s", &place).ok());
    v1::CreateAnchorRequest req;
    req.set_scene_id("s");
    req.set_kind(v1::PLACE);
    req.set_author("bob <bob@lab>");
    req.mutable_explicit_pose()->set_parent_object_id("");
    v1::Pose* pose = req.mutable_explicit_pose()->mutable_t_parent_anchor();
    *pose = pose_at(0.123456789012345, -0.3, 0.0);
    const pj::Quaterniond q(Eigen::AngleAxisd(0.7, pj::Vector3d(1, 2, 3).normalized()));
    pose->mutable_rotation()->set_qw(q.w());
    pose->mutable_rotation()->set_qx(q.x());
    pose->mutable_rotation()->set_qy(q.y());
    pose->mutable_rotation()->set_qz(q.z());
    ASSERT_TRUE(h.CreateAnchor(req, &world).ok());
    v1::UpdateAnchorRequest up;
    up.set_anchor_id(place.anchor_id());
    up.set_active(false);
    ASSERT_TRUE(h.UpdateAnchor(up, &place).ok());
    v1::SetStageRequest stage;
    stage.set_scene_id("s");
    stage.set_stage(v1::POST_GRASP);
    v1::Scene scene;
    ASSERT_TRUE(h.SetStage(stage, &scene).ok());
    v1::SetObjectPosesRequest move;
    move.set_scene_id("s");
    *move.add_object_poses() = object_state("pot", {-0.25, 0.15, 0.0});
    ASSERT_TRUE(h.SetObjectPoses(move, &scene).ok());
    // Re-read so that `grasp` carries retired = true, like after the restart.
    v1::GetAnchorRequest get;
    get.set_anchor_id(grasp.anchor_id());
    ASSERT_TRUE(h.GetAnchor(get, &grasp).ok());
    EXPECT_TRUE(grasp.retired());
  }  // server and engine destroyed; only the file remains
  Harness h(db);
  v1::GetSceneRequest gs;
  gs.set_scene_id("s");
  v1::Scene scene;
  ASSERT_TRUE(h.GetScene(gs, &scene).ok());
  EXPECT_EQ(scene.stage(), v1::POST_GRASP);
  EXPECT_EQ(scene.anchor_count(), 3u);
  ASSERT_EQ(scene.objects_size(), 3);
  EXPECT_EQ(scene.objects(2).object_id(), "pot");
  EXPECT_NEAR((eig(scene.objects(2).t_world_object().translation()) - pj::Vector3d(-0.25, 0.15, 0)).norm(), 0, 1e-12);
  for (const v1::Anchor* want : {&grasp, &place, &world}) {
    v1::GetAnchorRequest get;
    get.set_anchor_id(want->anchor_id());
    v1::Anchor got;
    const Status s = h.GetAnchor(get, &got);
    ASSERT_TRUE(s.ok()) << describe(s);
    SCOPED_TRACE(want->anchor_id());
    expect_same_anchor(got, *want);
    EXPECT_EQ(got.retired(), want->retired());
  }
  // The restored scene renders and ray-casts (its meshes were rebuilt).
  v1::RaycastRequest ray;
  ray.set_scene_id("s");
  *ray.mutable_origin_world() = vec3(0.5, 0, 0.05);
  *ray.mutable_direction_world() = vec3(-1, 0, 0);
  v1::RaycastResponse hit;
  ASSERT_TRUE(h.Raycast(ray, &hit).ok());
  EXPECT_EQ(hit.object_id(), "mug");
}

std::vector<std::string> list_ids(Harness& h, const std::string& scene) {
  v1::ListAnchorsRequest req;
  req.set_scene_id(scene);
  v1::ListAnchorsResponse resp;
  const Status s = h.ListAnchors(req, &resp);
  EXPECT_TRUE(s.ok()) << describe(s);
  std::vector<std::string> ids;
  for (const auto& a : resp.anchors()) ids.push_back(a.anchor_id());
  return ids;
}

TEST(PersistenceTest, ReopenKeepsCreationOrder) {
  // Listings and masks keep creation order (engine.cpp); a restart must not reorder anchors, even
  // those created within the same millisecond or updated later.
  TempDir dir;
  const std::string db = dir.file("anchors.db");
  std::vector<std::string> before;
  {
    Harness h(db);
    ASSERT_TRUE(h.create_standard_scene("s"));
    // In process, so that many anchors share a creation millisecond.
    v1::CreateAnchorRequest req;
    req.set_scene_id("s");
    req.set_kind(v1::PLACE);
    req.mutable_explicit_pose()->set_parent_object_id("table");
    for (int i = 0; i < 40; ++i) {
      *req.mutable_explicit_pose()->mutable_t_parent_anchor() = pose_at(0.01 * i, -0.2, 0.0);
      v1::Anchor a;
      ASSERT_TRUE(h.engine().CreateAnchor(req, &a).ok());
    }
    before = list_ids(h, "s");
    ASSERT_EQ(before.size(), 40u);
    v1::UpdateAnchorRequest up;  // an update must not move an anchor to the end either
    up.set_anchor_id(before[0]);
    up.set_radius_m(0.03);
    v1::Anchor u;
    ASSERT_TRUE(h.UpdateAnchor(up, &u).ok());
    EXPECT_EQ(list_ids(h, "s"), before);
  }
  Harness h(db);
  EXPECT_EQ(list_ids(h, "s"), before);
}

TEST(PersistenceTest, UploadedMeshesSurviveReopen) {
  TempDir dir;
  const std::string db = dir.file("anchors.db");
  {
    Harness h(db);
    v1::CreateSceneRequest req;
    req.set_scene_id("u");
    v1::SceneObject* box = req.add_objects();
    box->set_object_id("box");
    box->mutable_mesh()->set_data(binary_stl_box({-0.05, -0.05, 0.0}, {0.05, 0.05, 0.2}));
    box->mutable_mesh()->set_format("stl");
    v1::Scene scene;
    ASSERT_TRUE(h.CreateScene(req, &scene).ok());
  }
  Harness h(db);
  v1::RaycastRequest ray;
  ray.set_scene_id("u");
  *ray.mutable_origin_world() = vec3(0, 0, 1);
  *ray.mutable_direction_world() = vec3(0, 0, -1);
  v1::RaycastResponse hit;
  ASSERT_TRUE(h.Raycast(ray, &hit).ok());
  ASSERT_TRUE(hit.hit());
  EXPECT_NEAR(hit.p_world().z(), 0.2, 1e-6);
}

TEST(PersistenceTest, ScaledObjectsAndMissingAssetsOnReopen) {
  TempDir dir;
  const std::string db = dir.file("anchors.db");
  {
    Harness h(db);
    ASSERT_TRUE(h.create_standard_scene("s"));
    v1::AddObjectRequest add;
    add.set_scene_id("s");
    *add.mutable_object() = asset_object("big_mug", "mug", pose_at(0.4, 0.3, 0.0));
    add.mutable_object()->set_scale(2.0);
    v1::Scene scene;
    ASSERT_TRUE(h.AddObject(add, &scene).ok());
  }
  {
    Harness h(db);
    v1::RaycastRequest ray;
    ray.set_scene_id("s");
    *ray.mutable_origin_world() = vec3(0.4 - 2 * 0.038, 0.3, 1.0);  // onto the doubled rim
    *ray.mutable_direction_world() = vec3(0, 0, -1);
    v1::RaycastResponse hit;
    ASSERT_TRUE(h.Raycast(ray, &hit).ok());
    EXPECT_EQ(hit.object_id(), "big_mug");
    EXPECT_NEAR(hit.p_world().z(), 2 * kMugHeight, 2e-3);
    v1::GetSceneRequest gs;
    gs.set_scene_id("s");
    v1::Scene scene;
    ASSERT_TRUE(h.GetScene(gs, &scene).ok());
    ASSERT_EQ(scene.objects_size(), 4);
    EXPECT_EQ(scene.objects(3).scale(), 2.0);
  }
  // The assets are gone: the engine refuses to start, naming the scene and the object.
  TempDir empty_assets;
  EngineOptions eo;
  eo.db_path = db;
  eo.assets_dir = empty_assets.path().string();
  try {
    AnchorEngine engine(eo);
    ADD_FAILURE() << "restored a scene without its meshes";
  } catch (const StoreError& e) {
    EXPECT_NE(std::string(e.what()).find("'s'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("'table'"), std::string::npos) << e.what();
  }
}

// A real store's file, closed cleanly (so everything is in the main file).
std::string make_real_db(const TempDir& dir) {
  const std::string db = dir.file("real.db");
  Harness h(db);
  EXPECT_TRUE(h.create_standard_scene("s"));
  v1::Anchor a;
  EXPECT_TRUE(h.grasp_on_handle("s", &a).ok());
  return db;
}

TEST(PersistenceTest, TruncatedOrGarbageDbThrowsStoreErrorNamingThePath) {
  TempDir dir;
  const std::string real = read_file(make_real_db(dir));
  ASSERT_GT(real.size(), 4096u);
  ASSERT_EQ(real.substr(0, 15), "SQLite format 3");

  const std::string truncated = dir.file("truncated.db");
  write_file(truncated, real.substr(0, 1000));
  const std::string garbage = dir.file("garbage.db");
  std::string junk(8192, '\0');
  for (size_t i = 0; i < junk.size(); ++i) junk[i] = static_cast<char>((i * 2654435761u) >> 13);
  write_file(garbage, junk);
  const std::string half = dir.file("half.db");
  write_file(half, real.substr(0, real.size() / 2));

  for (const std::string& path : {truncated, garbage, half}) {
    SCOPED_TRACE(path);
    EngineOptions eo;
    eo.db_path = path;
    eo.assets_dir = SPACEVLA_ASSETS_DIR;
    try {
      AnchorEngine engine(eo);
      ADD_FAILURE() << "opened a damaged store";
    } catch (const StoreError& e) {
      EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    } catch (const std::exception& e) {
      ADD_FAILURE() << "not a StoreError: " << e.what();
    }
  }
  // A directory is not a store either.
  EngineOptions eo;
  eo.db_path = dir.path().string();
  eo.assets_dir = SPACEVLA_ASSETS_DIR;
  EXPECT_THROW(AnchorEngine{eo}, StoreError);
}

// ---- the real binary ------------------------------------------------------------------------------------

// A child anchor_server process with its stdout and stderr on pipes.
class ServerProcess {
 public:
  ServerProcess(const std::vector<std::string>& args) {
    int out[2], err[2];
    if (::pipe2(out, O_CLOEXEC) != 0 || ::pipe2(err, O_CLOEXEC) != 0) throw std::runtime_error("pipe");
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_adddup2(&actions, out[1], 1);
    posix_spawn_file_actions_adddup2(&actions, err[1], 2);
    std::vector<std::string> argv_s{ANCHOR_SERVER_BIN};
    argv_s.insert(argv_s.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (auto& a : argv_s) argv.push_back(a.data());
    argv.push_back(nullptr);
    // The child must not pick up a token from the environment.
    std::vector<std::string> env_s;
    for (char** e = environ; *e; ++e) {
      if (std::string(*e).rfind("SPACEVLA_TOKEN=", 0) != 0) env_s.emplace_back(*e);
    }
    std::vector<char*> envp;
    for (auto& e : env_s) envp.push_back(e.data());
    envp.push_back(nullptr);
    const int rc = posix_spawn(&pid_, argv[0], &actions, nullptr, argv.data(), envp.data());
    posix_spawn_file_actions_destroy(&actions);
    ::close(out[1]);
    ::close(err[1]);
    out_ = out[0];
    err_ = err[0];
    if (rc != 0) throw std::runtime_error(std::string("posix_spawn ") + ANCHOR_SERVER_BIN + ": " + std::strerror(rc));
  }
  ~ServerProcess() {
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      wait();
    }
    ::close(out_);
    ::close(err_);
  }

  // Reads stdout until the "listening on port N" line; 0 when the child ended (or said nothing in
  // 30 s) first.
  int wait_for_port() {
    std::string line;
    while (true) {
      pollfd p{out_, POLLIN, 0};
      if (::poll(&p, 1, 30000) <= 0) return 0;
      char c;
      const ssize_t n = ::read(out_, &c, 1);
      if (n <= 0) return 0;
      if (c != '\n') {
        line += c;
        continue;
      }
      const std::string prefix = "anchor_server listening on port ";
      if (line.rfind(prefix, 0) == 0) return std::atoi(line.c_str() + prefix.size());
      line.clear();
    }
  }
  // Everything the child wrote to stderr (call after it exited).
  std::string read_stderr() {
    std::string all;
    char buf[4096];
    ssize_t n;
    while ((n = ::read(err_, buf, sizeof buf)) > 0) all.append(buf, static_cast<size_t>(n));
    return all;
  }
  void kill(int sig) { ::kill(pid_, sig); }
  // The wait status.
  int wait() {
    int status = 0;
    if (pid_ > 0) {
      while (::waitpid(pid_, &status, 0) < 0 && errno == EINTR) {
      }
      pid_ = -1;
      status_ = status;
    }
    return status_;
  }

 private:
  pid_t pid_ = -1;
  int out_ = -1, err_ = -1;
  int status_ = 0;
};

TEST(ProcessTest, AnchorSurvivesKillNine) {
  TempDir dir;
  const std::string db = dir.file("proc.db");
  const std::vector<std::string> args{"--listen", "127.0.0.1:0", "--db", db, "--assets", SPACEVLA_ASSETS_DIR};
  v1::Anchor created;
  {
    ServerProcess server(args);
    const int port = server.wait_for_port();
    ASSERT_GT(port, 0) << server.read_stderr();
    auto stub = v1::AnchorService::NewStub(
        grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials()));
    {
      Ctx ctx;
      v1::Scene scene;
      const Status s = stub->CreateScene(&ctx, standard_scene_request("s"), &scene);
      ASSERT_TRUE(s.ok()) << describe(s);
    }
    v1::CreateAnchorRequest req;
    req.set_scene_id("s");
    req.set_kind(v1::GRASP);
    req.set_author("crash-test");
    *req.mutable_ray()->mutable_origin_world() = vec3(0.5, 0, 0.05);
    *req.mutable_ray()->mutable_direction_world() = vec3(-1, 0, 0);
    Ctx ctx;
    const Status s = stub->CreateAnchor(&ctx, req, &created);
    server.kill(SIGKILL);  // as soon as the call returned
    ASSERT_TRUE(s.ok()) << describe(s);
    const int status = server.wait();
    ASSERT_TRUE(WIFSIGNALED(status));
    EXPECT_EQ(WTERMSIG(status), SIGKILL);
  }
  ServerProcess server(args);
  const int port = server.wait_for_port();
  ASSERT_GT(port, 0) << server.read_stderr();
  auto channel = grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials());
  auto stub = v1::AnchorService::NewStub(channel);
  v1::GetAnchorRequest get;
  get.set_anchor_id(created.anchor_id());
  v1::Anchor got;
  Ctx ctx;
  const Status s = stub->GetAnchor(&ctx, get, &got);
  ASSERT_TRUE(s.ok()) << describe(s);
  expect_same_anchor(got, created);
  EXPECT_EQ(got.author(), "crash-test");
  EXPECT_EQ(got.parent_object_id(), "mug");

  // SIGTERM is a clean shutdown with exit status 0.
  stub.reset();
  channel.reset();
  server.kill(SIGTERM);
  const int status = server.wait();
  ASSERT_TRUE(WIFEXITED(status)) << status;
  EXPECT_EQ(WEXITSTATUS(status), 0);
}

TEST(ProcessTest, DamagedDbExitsNonZeroWithAClearMessage) {
  TempDir dir;
  const std::string real = read_file(make_real_db(dir));
  const std::string truncated = dir.file("truncated.db");
  write_file(truncated, real.substr(0, 1000));
  ServerProcess server({"--listen", "127.0.0.1:0", "--db", truncated, "--assets", SPACEVLA_ASSETS_DIR});
  EXPECT_EQ(server.wait_for_port(), 0) << "must not start serving";
  const int status = server.wait();
  ASSERT_TRUE(WIFEXITED(status)) << status;
  EXPECT_NE(WEXITSTATUS(status), 0);
  const std::string err = server.read_stderr();
  EXPECT_NE(err.find("anchor_server: "), std::string::npos) << err;
  EXPECT_NE(err.find(truncated), std::string::npos) << err;
  EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << "one clear line: " << err;
}

// ---- auth -----------------------------------------------------------------------------------------------

TEST(AuthTest, BearerTokenIsRequired) {
  TempDir dir;
  HarnessOptions options;
  options.bearer_token = "s3cret";
  Harness h(dir.file("a.db"), options);
  v1::ListScenesResponse out;
  {
    Ctx ctx;
    EXPECT_STATUS(h.stub().ListScenes(&ctx, {}, &out), StatusCode::UNAUTHENTICATED, "authorization");
  }
  {
    Ctx ctx;
    ctx.AddMetadata("authorization", "Bearer wrong");
    EXPECT_STATUS(h.stub().ListScenes(&ctx, {}, &out), StatusCode::UNAUTHENTICATED, "authorization");
  }
  {
    Ctx ctx;
    ctx.AddMetadata("authorization", "s3cret");  // no scheme
    EXPECT_EQ(h.stub().ListScenes(&ctx, {}, &out).error_code(), StatusCode::UNAUTHENTICATED);
  }
  {
    Ctx ctx;
    ctx.AddMetadata("authorization", "Bearer s3cret");
    v1::Scene scene;
    const Status s = h.stub().CreateScene(&ctx, standard_scene_request("s"), &scene);
    EXPECT_TRUE(s.ok()) << describe(s);
  }
  {
    Ctx ctx;
    ctx.AddMetadata("authorization", "Bearer s3cret");
    const Status s = h.stub().ListScenes(&ctx, {}, &out);
    ASSERT_TRUE(s.ok()) << describe(s);
    EXPECT_EQ(out.scenes_size(), 1);
  }
  {
    // Streams are guarded too.
    Ctx ctx;
    v1::WatchAnchorsRequest req;
    req.set_scene_id("s");
    auto reader = h.stub().WatchAnchors(&ctx, req);
    v1::AnchorEvent event;
    EXPECT_FALSE(reader->Read(&event));
    EXPECT_EQ(reader->Finish().error_code(), StatusCode::UNAUTHENTICATED);
  }
}

// ---- TLS ------------------------------------------------------------------------------------------------

TEST(TlsTest, SelfSignedCertificate) {
  if (std::system("openssl version > /dev/null 2>&1") != 0) GTEST_SKIP() << "openssl is not installed";
  TempDir dir;
  const std::string key = dir.file("k.pem"), cert = dir.file("c.pem");
  const std::string cmd = "openssl req -x509 -newkey rsa:2048 -nodes -keyout '" + key + "' -out '" + cert +
                          "' -days 1 -subj /CN=localhost -addext subjectAltName=DNS:localhost,IP:127.0.0.1"
                          " > /dev/null 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  HarnessOptions options;
  options.tls_cert_file = cert;
  options.tls_key_file = key;
  Harness h(dir.file("tls.db"), options);
  const std::string target = "localhost:" + std::to_string(h.port());

  grpc::SslCredentialsOptions ssl;
  ssl.pem_root_certs = read_file(cert);
  auto secure = v1::AnchorService::NewStub(grpc::CreateChannel(target, grpc::SslCredentials(ssl)));
  {
    Ctx ctx;
    v1::Scene scene;
    const Status s = secure->CreateScene(&ctx, standard_scene_request("s"), &scene);
    ASSERT_TRUE(s.ok()) << describe(s);
    EXPECT_EQ(scene.objects_size(), 3);
  }
  {
    Ctx ctx(5);
    v1::ListScenesResponse out;
    auto insecure = v1::AnchorService::NewStub(grpc::CreateChannel(target, grpc::InsecureChannelCredentials()));
    const Status s = insecure->ListScenes(&ctx, {}, &out);
    EXPECT_FALSE(s.ok());
    EXPECT_EQ(out.scenes_size(), 0);
  }
  {
    // A client that trusts only another certificate fails too.
    const std::string other_key = dir.file("k2.pem"), other_cert = dir.file("c2.pem");
    const std::string cmd2 = "openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -keyout '" +
                             other_key + "' -out '" + other_cert + "' -days 1 -subj /CN=localhost"
                             " -addext subjectAltName=DNS:localhost,IP:127.0.0.1 > /dev/null 2>&1";
    ASSERT_EQ(std::system(cmd2.c_str()), 0) << cmd2;
    Ctx ctx(5);
    v1::ListScenesResponse out;
    grpc::SslCredentialsOptions other;
    other.pem_root_certs = read_file(other_cert);
    auto untrusting = v1::AnchorService::NewStub(grpc::CreateChannel(target, grpc::SslCredentials(other)));
    EXPECT_FALSE(untrusting->ListScenes(&ctx, {}, &out).ok());
  }
  // Missing key file: the server refuses to start.
  options.tls_key_file = dir.file("missing.pem");
  EXPECT_THROW(Harness(dir.file("tls2.db"), options), std::runtime_error);
}

TEST_F(ServerTest, DeleteSceneRacingCreateAnchorNeverAnswersInternal) {
  for (int round = 0; round < 5; ++round) {
    const std::string scene = "race" + std::to_string(round);
    ASSERT_TRUE(h().create_standard_scene(scene));
    std::vector<StatusCode> codes;
    std::atomic<int> calls{0};
    std::thread creator([&] {
      auto stub = v1::AnchorService::NewStub(h().channel());
      // Create until the deletion shows, then a few more: every answer must be OK or NOT_FOUND.
      int after_delete = 0;
      for (int i = 0; i < 100000 && after_delete < 3; ++i) {
        v1::CreateAnchorRequest req;
        req.set_scene_id(scene);
        req.set_kind(v1::PLACE);
        req.mutable_explicit_pose()->set_parent_object_id("table");
        req.mutable_explicit_pose()->mutable_t_parent_anchor()->mutable_translation()->set_x(1e-4 * (i % 1000));
        Ctx ctx;
        v1::Anchor out;
        codes.push_back(stub->CreateAnchor(&ctx, req, &out).error_code());
        ++calls;
        if (codes.back() != StatusCode::OK) ++after_delete;
      }
    });
    while (calls.load() < 2) std::this_thread::yield();
    {
      Ctx ctx;
      v1::DeleteSceneRequest del;
      del.set_scene_id(scene);
      v1::DeleteSceneResponse resp;
      ASSERT_TRUE(h().stub().DeleteScene(&ctx, del, &resp).ok());
    }
    creator.join();
    bool deleted = false;
    for (StatusCode code : codes) {
      ASSERT_TRUE(code == StatusCode::OK || code == StatusCode::NOT_FOUND) << "code " << code;
      if (code == StatusCode::NOT_FOUND) deleted = true;
      if (deleted) {
        EXPECT_EQ(code, StatusCode::NOT_FOUND) << "a create succeeded after the scene was deleted";
      }
    }
    EXPECT_TRUE(deleted);
  }
}

// ---- health ---------------------------------------------------------------------------------------------

TEST_F(ServerTest, HealthCheckReportsServing) {
  auto health = grpc::health::v1::Health::NewStub(h().channel());
  for (const char* service : {"spacevla.v1.AnchorService", ""}) {
    SCOPED_TRACE(service);
    Ctx ctx;
    grpc::health::v1::HealthCheckRequest req;
    req.set_service(service);
    grpc::health::v1::HealthCheckResponse resp;
    const Status s = health->Check(&ctx, req, &resp);
    ASSERT_TRUE(s.ok()) << describe(s);
    EXPECT_EQ(resp.status(), grpc::health::v1::HealthCheckResponse::SERVING);
  }
  Ctx ctx;
  grpc::health::v1::HealthCheckRequest req;
  req.set_service("no.such.Service");
  grpc::health::v1::HealthCheckResponse resp;
  EXPECT_EQ(health->Check(&ctx, req, &resp).error_code(), StatusCode::NOT_FOUND);
}

}  // namespace
}  // namespace spacevla::anchor_server::testing
