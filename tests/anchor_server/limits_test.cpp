// Bounded work for any request, and errors that stay small and say what was sent: the requests an
// outside tester found expensive (a few hundred bytes each) must be refused before the work, and a
// cancelled call must stop.
#include <atomic>

#include "test_support.hpp"

namespace spacevla::anchor_server::testing {
namespace {

class LimitsTest : public ServerTest {
 protected:
  void SetUp() override {
    ServerTest::SetUp();
    ASSERT_TRUE(h().create_standard_scene("s"));
    ASSERT_TRUE(h().grasp_on_handle("s", &grasp_).ok());
  }
  v1::RenderMasksRequest request(int width, int height) const {
    v1::RenderMasksRequest req;
    req.set_scene_id("s");
    *req.mutable_camera() = camera_proto(make_camera(mask_camera_eye(), kMugPosition, width, height));
    return req;
  }
  v1::Anchor grasp_;
};

TEST_F(LimitsTest, HugeCamerasAreRefusedBeforeAnyWork) {
  v1::RenderMasksResponse out;
  // 16384^2 with distortion: its ray table alone would take 3 GB and most of a minute.
  auto req = request(16384, 16384);
  req.mutable_camera()->mutable_distortion()->set_k1(0.01);
  Status s = h().RenderMasks(req, &out);
  EXPECT_STATUS(s, StatusCode::INVALID_ARGUMENT, "camera.intrinsics: 16384x16384 is 268435456 pixels, over the limit");
  // The wire's uint32 is reported as sent, not as what an int could hold.
  req = request(224, 224);
  req.mutable_camera()->mutable_intrinsics()->set_height(4294967295u);
  EXPECT_STATUS(h().RenderMasks(req, &out), StatusCode::INVALID_ARGUMENT, "camera.intrinsics.height: 4294967295");
  // The largest allowed frame works.
  req = request(2048, 2048);
  s = h().RenderMasks(req, &out);
  EXPECT_TRUE(s.ok()) << describe(s);
  EXPECT_EQ(out.masks_size(), 1);
  // Pixel placement refuses the same cameras.
  v1::CreateAnchorRequest create;
  create.set_scene_id("s");
  create.set_kind(v1::PLACE);
  *create.mutable_pixel()->mutable_camera() = request(8192, 8192).camera();
  v1::Anchor anchor;
  EXPECT_STATUS(h().CreateAnchor(create, &anchor), StatusCode::INVALID_ARGUMENT, "pixel.camera.intrinsics: 8192x8192");
}

TEST_F(LimitsTest, APngIsSizedFromItsHeaderBeforeItIsDecoded) {
  // A PNG signature and an IHDR that declares 16384 x 16384, and nothing a decoder could use.
  std::string png = std::string("\x89PNG\r\n\x1a\n", 8) + std::string("\0\0\0\x0dIHDR", 8) + std::string("\0\0\x40\0", 4) +
                    std::string("\0\0\x40\0", 4) + std::string("\x08\x02\0\0\0", 5) + std::string(4, '\0');
  png += std::string(783 * 1024, '\0');
  auto req = request(224, 224);
  req.mutable_rgb()->set_encoding(v1::Image::PNG);
  req.mutable_rgb()->set_data(png);
  v1::RenderMasksResponse out;
  EXPECT_STATUS(h().RenderMasks(req, &out), StatusCode::INVALID_ARGUMENT,
                "rgb: PNG is 16384x16384, camera.intrinsics say 224x224");
  // A JPEG (or anything else) sent as PNG is not decoded at all.
  req.mutable_rgb()->set_data(std::string("\xff\xd8\xff\xe0", 4) + std::string(100, 'x'));
  EXPECT_STATUS(h().RenderMasks(req, &out), StatusCode::INVALID_ARGUMENT, "rgb.data: data is not a PNG image");
}

// An in-process engine over the standard scene with one place anchor large enough (0.5 m) to fill
// any frame of mask_camera_eye().
std::unique_ptr<AnchorEngine> engine_with_a_frame_filling_anchor(const EngineOptions& base = {}) {
  EngineOptions eo = base;
  eo.db_path = ":memory:";
  eo.assets_dir = SPACEVLA_ASSETS_DIR;
  auto engine = std::make_unique<AnchorEngine>(eo);
  v1::Scene scene;
  EXPECT_TRUE(engine->CreateScene(standard_scene_request("s"), &scene).ok());
  v1::CreateAnchorRequest create;
  create.set_scene_id("s");
  create.set_kind(v1::PLACE);
  create.set_radius_m(0.5);
  create.mutable_explicit_pose()->set_parent_object_id("table");
  *create.mutable_explicit_pose()->mutable_t_parent_anchor() = pose_at(0.1, 0, 0);
  v1::Anchor a;
  EXPECT_TRUE(engine->CreateAnchor(create, &a).ok());
  return engine;
}

TEST(LimitsEngineTest, TracedPixelsPerCallAreBounded) {
  EngineOptions eo;
  eo.max_traced_pixels = 5000;
  const std::unique_ptr<AnchorEngine> owner = engine_with_a_frame_filling_anchor(eo);
  AnchorEngine& engine = *owner;
  v1::RenderMasksRequest req;
  req.set_scene_id("s");
  *req.mutable_camera() = camera_proto(make_camera(mask_camera_eye(), kMugPosition, 224, 224));
  v1::RenderMasksResponse out;
  EXPECT_STATUS(engine.RenderMasks(req, &out), StatusCode::RESOURCE_EXHAUSTED, "over the limit of 5000");
  EXPECT_EQ(out.masks_size(), 0);
}

TEST(LimitsEngineTest, ACancelledRenderStopsInsideTheTrace) {
  const std::unique_ptr<AnchorEngine> owner = engine_with_a_frame_filling_anchor();
  AnchorEngine& engine = *owner;
  v1::RenderMasksRequest req;
  req.set_scene_id("s");
  *req.mutable_camera() = camera_proto(make_camera(mask_camera_eye(), kMugPosition, 2048, 2048));
  for (double k1 : {0.0, 0.01}) {  // the pinhole trace, and a distorted camera's ray table
    SCOPED_TRACE(k1);
    req.mutable_camera()->mutable_distortion()->set_k1(k1);
    int polls = 0;
    v1::RenderMasksResponse out;
    // The client gives up after the tenth poll: the call ends there, long before 2048 rows.
    EXPECT_STATUS(engine.RenderMasks(req, &out, [&] { return ++polls >= 10; }), StatusCode::CANCELLED, "cancelled");
    EXPECT_EQ(polls, 10);
    // Uncancelled, the same call completes.
    out.Clear();
    const Status s = engine.RenderMasks(req, &out, [] { return false; });
    EXPECT_TRUE(s.ok()) << describe(s);
    ASSERT_EQ(out.masks_size(), 1);
    EXPECT_GT(out.masks(0).pixel_count(), 100000u);
  }
}

TEST_F(LimitsTest, ErrorMessagesDoNotEchoUnboundedInput) {
  const std::string long_id(10000, 'x');
  v1::GetAnchorRequest get;
  get.set_anchor_id(long_id);
  v1::Anchor out;
  const Status s = h().GetAnchor(get, &out);
  EXPECT_STATUS(s, StatusCode::NOT_FOUND, "anchor_id: no anchor 'xxxx");
  EXPECT_NE(s.error_message().find("(10000 bytes)"), std::string::npos) << s.error_message();
  EXPECT_LT(s.error_message().size(), 200u);
  v1::GetSceneRequest scene_req;
  scene_req.set_scene_id(long_id);
  v1::Scene scene;
  const Status s2 = h().GetScene(scene_req, &scene);
  EXPECT_EQ(s2.error_code(), StatusCode::NOT_FOUND) << "not RESOURCE_EXHAUSTED from an oversize header";
  EXPECT_LT(s2.error_message().size(), 200u);
}

TEST_F(LimitsTest, EnumErrorsNameTheValueSent) {
  v1::CreateAnchorRequest create;
  create.set_scene_id("s");
  create.set_kind(static_cast<v1::AnchorKind>(99));
  v1::Anchor a;
  EXPECT_STATUS(h().CreateAnchor(create, &a), StatusCode::INVALID_ARGUMENT, "kind: 99 is not GRASP or PLACE");
  auto req = request(224, 224);
  req.mutable_rgb()->set_encoding(static_cast<v1::Image::Encoding>(77));
  v1::RenderMasksResponse out;
  EXPECT_STATUS(h().RenderMasks(req, &out), StatusCode::INVALID_ARGUMENT, "rgb.encoding: 77 is not");
}

TEST_F(LimitsTest, RayDirectionsOfAnyFiniteNonZeroLengthWork) {
  for (double scale : {1.0, 1e-13, 1e-300, 1e154, 1e155, 1e300}) {
    SCOPED_TRACE(scale);
    v1::RaycastRequest ray;
    ray.set_scene_id("s");
    *ray.mutable_origin_world() = vec3(0.5, 0.0, 0.05);
    *ray.mutable_direction_world() = vec3(-scale, 0.0, 0.0);
    v1::RaycastResponse result;
    const Status s = h().Raycast(ray, &result);
    ASSERT_TRUE(s.ok()) << describe(s);
    EXPECT_TRUE(result.hit());
    EXPECT_EQ(result.object_id(), "mug");
    EXPECT_NEAR(result.distance_m(), 0.5 - kMugHandleWorld.x(), 0.01);
  }
  v1::RaycastRequest zero;
  zero.set_scene_id("s");
  *zero.mutable_direction_world() = vec3(0, 0, 0);
  v1::RaycastResponse result;
  EXPECT_STATUS(h().Raycast(zero, &result), StatusCode::INVALID_ARGUMENT, "direction_world: must have non-zero length");
}

TEST_F(LimitsTest, ScalesThatCollapseAMeshAreRefused) {
  for (double scale : {1e-300, 1e-4, 1e4}) {
    SCOPED_TRACE(scale);
    v1::AddObjectRequest add;
    add.set_scene_id("s");
    *add.mutable_object() = asset_object("tiny", "mug", pose_at(0, 0.3, 0));
    add.mutable_object()->set_scale(scale);
    v1::Scene scene;
    EXPECT_STATUS(h().AddObject(add, &scene), StatusCode::INVALID_ARGUMENT, "object.scale");
  }
}

TEST_F(LimitsTest, AHostileMeshUploadIsRefusedNamingTheField) {
  // 30 bytes whose GLB header claims a 4 GB chunk.
  std::string glb = std::string("glTF", 4) + std::string("\x02\0\0\0", 4) + std::string("\x1e\0\0\0", 4) +
                    std::string("\xf0\xff\xff\xff", 4) + std::string("JSON", 4) + std::string(10, ' ');
  v1::AddObjectRequest add;
  add.set_scene_id("s");
  add.mutable_object()->set_object_id("evil");
  add.mutable_object()->mutable_mesh()->set_format("glb");
  add.mutable_object()->mutable_mesh()->set_data(glb);
  v1::Scene scene;
  EXPECT_STATUS(h().AddObject(add, &scene), StatusCode::INVALID_ARGUMENT, "object.mesh: mesh as 'glb': GLB chunk 0 length");
  // Formats whose headers are not checked are not accepted for upload.
  add.mutable_object()->mutable_mesh()->set_format("fbx");
  EXPECT_STATUS(h().AddObject(add, &scene), StatusCode::INVALID_ARGUMENT, "object.mesh.format");
}

TEST_F(LimitsTest, CreateWithAClientIdIsSafeToRetry) {
  v1::CreateAnchorRequest create;
  create.set_scene_id("s");
  create.set_kind(v1::PLACE);
  create.set_author("retrying client");
  create.set_anchor_id("episode-0003-place");
  create.mutable_ray()->mutable_origin_world()->CopyFrom(vec3(0.22, -0.1, 0.5));
  create.mutable_ray()->mutable_direction_world()->CopyFrom(vec3(0, 0, -1));
  v1::Anchor first, again;
  ASSERT_TRUE(h().CreateAnchor(create, &first).ok());
  EXPECT_EQ(first.anchor_id(), "episode-0003-place");
  ASSERT_TRUE(h().CreateAnchor(create, &again).ok()) << "a retry of the same request succeeds";
  EXPECT_EQ(again.SerializeAsString(), first.SerializeAsString()) << "and returns the anchor it created";
  v1::ListAnchorsRequest list;
  list.set_scene_id("s");
  v1::ListAnchorsResponse anchors;
  ASSERT_TRUE(h().ListAnchors(list, &anchors).ok());
  EXPECT_EQ(anchors.anchors_size(), 2) << "the grasp anchor and one place anchor";
  // The same id for another anchor is refused, in this scene and in another.
  create.set_radius_m(0.05);
  EXPECT_STATUS(h().CreateAnchor(create, &again), StatusCode::ALREADY_EXISTS, "anchor_id: 'episode-0003-place' already exists");
  ASSERT_TRUE(h().create_standard_scene("t"));
  create.set_scene_id("t");
  create.set_radius_m(0.0);
  EXPECT_STATUS(h().CreateAnchor(create, &again), StatusCode::ALREADY_EXISTS, "is taken in scene 's'");
  create.set_anchor_id("no spaces allowed");
  EXPECT_STATUS(h().CreateAnchor(create, &again), StatusCode::INVALID_ARGUMENT, "anchor_id");
}

}  // namespace
}  // namespace spacevla::anchor_server::testing
