// Scenes, anchors, stages and raycasts through a real gRPC server on loopback (SQLite file store).
#include <limits>

#include "test_support.hpp"

namespace spacevla::anchor_server::testing {
namespace {

const double kNaN = std::numeric_limits<double>::quiet_NaN();

// ---- scenes -----------------------------------------------------------------------------------------

TEST_F(ServerTest, SceneCreateGetListEcho) {
  v1::Scene created;
  ASSERT_TRUE(h().CreateScene(standard_scene_request("kitchen"), &created).ok());
  EXPECT_EQ(created.scene_id(), "kitchen");
  EXPECT_EQ(created.stage(), v1::PRE_GRASP);
  EXPECT_EQ(created.anchor_count(), 0u);

  v1::GetSceneRequest get;
  get.set_scene_id("kitchen");
  v1::Scene scene;
  ASSERT_TRUE(h().GetScene(get, &scene).ok());
  ASSERT_EQ(scene.objects_size(), 3);
  const char* ids[] = {"table", "mug", "pot"};
  const pj::Vector3d positions[] = {pj::Vector3d::Zero(), kMugPosition, kPotPosition};
  for (int i = 0; i < 3; ++i) {
    const v1::SceneObject& o = scene.objects(i);
    EXPECT_EQ(o.object_id(), ids[i]);
    EXPECT_EQ(o.asset(), ids[i]);
    EXPECT_EQ(o.scale(), 1.0);
    EXPECT_NEAR((eig(o.t_world_object().translation()) - positions[i]).norm(), 0.0, 1e-12) << ids[i];
    EXPECT_NEAR(o.t_world_object().rotation().qw(), 1.0, 1e-12);
  }

  v1::Scene second;
  ASSERT_TRUE(h().CreateScene(standard_scene_request("lab-2.b_c"), &second).ok());
  v1::ListScenesResponse list;
  ASSERT_TRUE(h().ListScenes({}, &list).ok());
  std::vector<std::string> listed;
  for (const auto& s : list.scenes()) listed.push_back(s.scene_id());
  std::sort(listed.begin(), listed.end());
  EXPECT_EQ(listed, (std::vector<std::string>{"kitchen", "lab-2.b_c"}));
  for (const auto& s : list.scenes()) EXPECT_EQ(s.objects_size(), 3);

  v1::DeleteSceneRequest del;
  del.set_scene_id("lab-2.b_c");
  v1::DeleteSceneResponse del_out;
  ASSERT_TRUE(h().DeleteScene(del, &del_out).ok());
  get.set_scene_id("lab-2.b_c");
  EXPECT_STATUS(h().GetScene(get, &scene), StatusCode::NOT_FOUND, "scene_id");
}

TEST_F(ServerTest, SceneDuplicateIsAlreadyExists) {
  ASSERT_TRUE(h().create_standard_scene("dup"));
  v1::Scene out;
  EXPECT_STATUS(h().CreateScene(standard_scene_request("dup"), &out), StatusCode::ALREADY_EXISTS, "scene_id");
}

TEST_F(ServerTest, SceneBadIdsAreInvalid) {
  v1::Scene out;
  for (const std::string& bad : {std::string(), std::string("has space"), std::string("semi;colon"),
                                 std::string(65, 'a'), std::string("quote'")}) {
    EXPECT_STATUS(h().CreateScene(standard_scene_request(bad), &out), StatusCode::INVALID_ARGUMENT, "scene_id") << bad;
  }
  auto req = standard_scene_request("ok");
  req.mutable_objects(1)->set_object_id("bad/id");
  EXPECT_STATUS(h().CreateScene(req, &out), StatusCode::INVALID_ARGUMENT, "objects[1].object_id");
  req = standard_scene_request("ok");
  req.mutable_objects(2)->set_object_id("mug");
  EXPECT_STATUS(h().CreateScene(req, &out), StatusCode::INVALID_ARGUMENT, "objects[2].object_id");
  // Nothing half-created.
  v1::GetSceneRequest get;
  get.set_scene_id("ok");
  EXPECT_EQ(h().GetScene(get, &out).error_code(), StatusCode::NOT_FOUND);
  get.set_scene_id("nope");
  EXPECT_STATUS(h().GetScene(get, &out), StatusCode::NOT_FOUND, "scene_id");
}

TEST_F(ServerTest, SceneUnknownAssetIsNotFound) {
  auto req = standard_scene_request("s");
  req.mutable_objects(1)->set_asset("teapot_that_does_not_exist");
  v1::Scene out;
  EXPECT_STATUS(h().CreateScene(req, &out), StatusCode::NOT_FOUND, "objects[1].asset");
  // Path traversal is not an asset name.
  req.mutable_objects(1)->set_asset("../meshes/mug");
  EXPECT_STATUS(h().CreateScene(req, &out), StatusCode::INVALID_ARGUMENT, "objects[1].asset");
}

TEST_F(ServerTest, SceneUploadedObjAndStlMeshes) {
  v1::CreateSceneRequest req;
  req.set_scene_id("uploads");
  v1::SceneObject* mug = req.add_objects();
  mug->set_object_id("mug_up");
  mug->mutable_mesh()->set_data(read_file(std::string(SPACEVLA_ASSETS_DIR) + "/meshes/mug.obj"));
  mug->mutable_mesh()->set_format("obj");
  *mug->mutable_t_world_object() = pose_at(0.5, 0, 0);
  v1::SceneObject* box = req.add_objects();
  box->set_object_id("box");
  box->mutable_mesh()->set_data(binary_stl_box({-0.05, -0.05, 0.0}, {0.05, 0.05, 0.1}));
  box->mutable_mesh()->set_format("stl");
  *box->mutable_t_world_object() = pose_at(-0.5, 0, 0);
  ASSERT_GT(mug->mesh().data().size(), 1000u);
  ASSERT_EQ(box->mesh().data().size(), 84u + 12u * 50u);

  v1::Scene scene;
  const Status s = h().CreateScene(req, &scene);
  ASSERT_TRUE(s.ok()) << describe(s);
  ASSERT_EQ(scene.objects_size(), 2);
  EXPECT_EQ(scene.objects(0).mesh().format(), "obj");
  EXPECT_TRUE(scene.objects(0).mesh().data().empty());  // bytes are not echoed back
  EXPECT_EQ(scene.objects(1).mesh().format(), "stl");

  // The uploaded geometry is what rays hit: the cube's top at z = 0.1, the mug's wall at r = 0.04.
  v1::RaycastRequest ray;
  ray.set_scene_id("uploads");
  *ray.mutable_origin_world() = vec3(-0.5, 0.01, 1.0);
  *ray.mutable_direction_world() = vec3(0, 0, -1);
  v1::RaycastResponse hit;
  ASSERT_TRUE(h().Raycast(ray, &hit).ok());
  ASSERT_TRUE(hit.hit());
  EXPECT_EQ(hit.object_id(), "box");
  EXPECT_NEAR(hit.p_world().z(), 0.1, 1e-6);
  EXPECT_NEAR(hit.distance_m(), 0.9, 1e-6);
  EXPECT_NEAR(hit.n_world().z(), 1.0, 1e-6);

  *ray.mutable_origin_world() = vec3(0.5, 1.0, 0.05);
  *ray.mutable_direction_world() = vec3(0, -1, 0);
  ASSERT_TRUE(h().Raycast(ray, &hit).ok());
  ASSERT_TRUE(hit.hit());
  EXPECT_EQ(hit.object_id(), "mug_up");
  EXPECT_NEAR(hit.distance_m(), 1.0 - kMugRadius, 1e-3);
}

TEST_F(ServerTest, SceneEmptyAndGarbageMeshesAreInvalid) {
  v1::CreateSceneRequest req;
  req.set_scene_id("bad_mesh");
  v1::SceneObject* o = req.add_objects();
  o->set_object_id("thing");
  o->mutable_mesh()->set_format("obj");
  v1::Scene out;
  EXPECT_STATUS(h().CreateScene(req, &out), StatusCode::INVALID_ARGUMENT, "objects[0].mesh.data");

  std::string garbage(4096, '\0');
  for (size_t i = 0; i < garbage.size(); ++i) garbage[i] = static_cast<char>((i * 7919u + 13u) & 0xFF);
  for (const char* format : {"obj", "stl", "ply", "glb"}) {
    o->mutable_mesh()->set_data(garbage);
    o->mutable_mesh()->set_format(format);
    EXPECT_STATUS(h().CreateScene(req, &out), StatusCode::INVALID_ARGUMENT, "objects[0].mesh") << format;
  }
  o->mutable_mesh()->set_format("exe");
  EXPECT_STATUS(h().CreateScene(req, &out), StatusCode::INVALID_ARGUMENT, "objects[0].mesh.format");
  v1::ListScenesResponse list;
  ASSERT_TRUE(h().ListScenes({}, &list).ok());
  EXPECT_EQ(list.scenes_size(), 0);
}

TEST_F(ServerTest, OversizeMeshIsRejectedBeforeParsing) {
  // Straight to the engine: the same check applies in-process and over gRPC.
  v1::CreateSceneRequest req;
  req.set_scene_id("huge");
  v1::SceneObject* o = req.add_objects();
  o->set_object_id("blob");
  o->mutable_mesh()->set_format("stl");
  o->mutable_mesh()->set_data(std::string((32u << 20) + 1, 'x'));
  v1::Scene out;
  const Status s = h().engine().CreateScene(req, &out);
  EXPECT_STATUS(s, StatusCode::INVALID_ARGUMENT, "objects[0].mesh.data");
  EXPECT_NE(s.error_message().find("over the limit"), std::string::npos) << s.error_message();
}

TEST_F(ServerTest, SceneBadPosesNameTheField) {
  v1::Scene out;
  auto req = standard_scene_request("poses");
  req.mutable_objects(0)->mutable_t_world_object()->mutable_translation()->set_y(kNaN);
  EXPECT_STATUS(h().CreateScene(req, &out), StatusCode::INVALID_ARGUMENT, "objects[0].T_world_object.translation");

  req = standard_scene_request("poses");
  req.mutable_objects(1)->mutable_t_world_object()->mutable_rotation()->set_qw(1.3);
  EXPECT_STATUS(h().CreateScene(req, &out), StatusCode::INVALID_ARGUMENT, "objects[1].T_world_object.rotation");

  req = standard_scene_request("poses");
  req.mutable_objects(1)->mutable_t_world_object()->mutable_rotation()->set_qw(0.0);  // all zero
  EXPECT_STATUS(h().CreateScene(req, &out), StatusCode::INVALID_ARGUMENT, "objects[1].T_world_object.rotation");

  req = standard_scene_request("poses");
  req.mutable_objects(2)->mutable_t_world_object()->mutable_rotation()->set_qx(kNaN);
  EXPECT_STATUS(h().CreateScene(req, &out), StatusCode::INVALID_ARGUMENT, "objects[2].T_world_object.rotation");

  req = standard_scene_request("poses");
  req.mutable_objects(2)->set_scale(-1.0);
  EXPECT_STATUS(h().CreateScene(req, &out), StatusCode::INVALID_ARGUMENT, "objects[2].scale");

  // A near-unit quaternion is renormalised, not rejected (common.proto).
  req = standard_scene_request("poses");
  req.mutable_objects(1)->mutable_t_world_object()->mutable_rotation()->set_qw(1.0005);
  const Status s = h().CreateScene(req, &out);
  ASSERT_TRUE(s.ok()) << describe(s);
  EXPECT_NEAR(out.objects(1).t_world_object().rotation().qw(), 1.0, 1e-12);
}

TEST_F(ServerTest, SceneAddObjectAndSetObjectPoses) {
  ASSERT_TRUE(h().create_standard_scene("s"));
  v1::AddObjectRequest add;
  add.set_scene_id("s");
  *add.mutable_object() = asset_object("thermos", "thermos", pose_at(0.3, 0.2, 0.0));
  v1::Scene scene;
  ASSERT_TRUE(h().AddObject(add, &scene).ok());
  ASSERT_EQ(scene.objects_size(), 4);
  EXPECT_EQ(scene.objects(3).object_id(), "thermos");
  EXPECT_STATUS(h().AddObject(add, &scene), StatusCode::ALREADY_EXISTS, "object.object_id");
  add.mutable_object()->set_object_id("thermos2");
  add.mutable_object()->set_asset("nope");
  EXPECT_STATUS(h().AddObject(add, &scene), StatusCode::NOT_FOUND, "object.asset");
  add.set_scene_id("missing");
  EXPECT_STATUS(h().AddObject(add, &scene), StatusCode::NOT_FOUND, "scene_id");

  // The new object is in the ray scene: straight down onto its cap (height 0.25).
  v1::RaycastRequest ray;
  ray.set_scene_id("s");
  *ray.mutable_origin_world() = vec3(0.3, 0.2, 1.0);
  *ray.mutable_direction_world() = vec3(0, 0, -1);
  v1::RaycastResponse hit;
  ASSERT_TRUE(h().Raycast(ray, &hit).ok());
  EXPECT_EQ(hit.object_id(), "thermos");
  EXPECT_NEAR(hit.p_world().z(), 0.25, 1e-3);

  // SetObjectPoses persists the pose; errors name the entry.
  v1::SetObjectPosesRequest move;
  move.set_scene_id("s");
  *move.add_object_poses() = object_state("thermos", {0.3, -0.2, 0.0});
  ASSERT_TRUE(h().SetObjectPoses(move, &scene).ok());
  EXPECT_NEAR(scene.objects(3).t_world_object().translation().y(), -0.2, 1e-12);
  ASSERT_TRUE(h().Raycast(ray, &hit).ok());
  EXPECT_EQ(hit.object_id(), "table");
  *move.add_object_poses() = object_state("ghost", {0, 0, 0});
  EXPECT_STATUS(h().SetObjectPoses(move, &scene), StatusCode::NOT_FOUND, "object_poses[1].object_id");
  move.mutable_object_poses()->RemoveLast();
  move.mutable_object_poses(0)->mutable_t_world_object()->mutable_translation()->set_x(std::nan(""));
  EXPECT_STATUS(h().SetObjectPoses(move, &scene), StatusCode::INVALID_ARGUMENT, "object_poses[0].T_world_object.translation");
}

// ---- anchors ------------------------------------------------------------------------------------------

TEST_F(ServerTest, AnchorExplicitOnMug) {
  ASSERT_TRUE(h().create_standard_scene("s"));
  v1::CreateAnchorRequest req;
  req.set_scene_id("s");
  req.set_kind(v1::GRASP);
  req.set_radius_m(0.015);
  req.set_author("alice");
  req.mutable_explicit_pose()->set_parent_object_id("mug");
  *req.mutable_explicit_pose()->mutable_t_parent_anchor() = pose_at(0.075, 0.0, 0.05);
  v1::Anchor a;
  const Status s = h().CreateAnchor(req, &a);
  ASSERT_TRUE(s.ok()) << describe(s);
  EXPECT_FALSE(a.anchor_id().empty());
  EXPECT_EQ(a.scene_id(), "s");
  EXPECT_EQ(a.kind(), v1::GRASP);
  EXPECT_EQ(a.parent_object_id(), "mug");
  EXPECT_EQ(a.radius_m(), 0.015);
  EXPECT_TRUE(a.active());
  EXPECT_FALSE(a.retired());
  EXPECT_EQ(a.author(), "alice");
  EXPECT_GT(a.created_unix_ms(), 1'600'000'000'000);
  EXPECT_EQ(a.updated_unix_ms(), a.created_unix_ms());
  EXPECT_NEAR((eig(a.p_world()) - kMugHandleWorld).norm(), 0.0, 1e-12);
  EXPECT_NEAR((eig(a.t_parent_anchor().translation()) - pj::Vector3d(0.075, 0, 0.05)).norm(), 0.0, 1e-12);

  // World anchor.
  req.mutable_explicit_pose()->set_parent_object_id("");
  *req.mutable_explicit_pose()->mutable_t_parent_anchor() = pose_at(0.3, 0.2, 0.0);
  req.set_kind(v1::PLACE);
  v1::Anchor w;
  ASSERT_TRUE(h().CreateAnchor(req, &w).ok());
  EXPECT_EQ(w.parent_object_id(), "");
  EXPECT_NEAR((eig(w.p_world()) - pj::Vector3d(0.3, 0.2, 0.0)).norm(), 0.0, 1e-12);
  EXPECT_NE(w.anchor_id(), a.anchor_id());

  v1::GetSceneRequest get;
  get.set_scene_id("s");
  v1::Scene scene;
  ASSERT_TRUE(h().GetScene(get, &scene).ok());
  EXPECT_EQ(scene.anchor_count(), 2u);

  // An unknown parent and a missing pose are rejected.
  req.mutable_explicit_pose()->set_parent_object_id("cup");
  EXPECT_STATUS(h().CreateAnchor(req, &w), StatusCode::NOT_FOUND, "explicit_pose.parent_object_id");
  req.mutable_explicit_pose()->set_parent_object_id("mug");
  req.mutable_explicit_pose()->clear_t_parent_anchor();
  EXPECT_STATUS(h().CreateAnchor(req, &w), StatusCode::INVALID_ARGUMENT, "explicit_pose.T_parent_anchor");
  *req.mutable_explicit_pose()->mutable_t_parent_anchor() = pose_at(0, 0, kNaN);
  EXPECT_STATUS(h().CreateAnchor(req, &w), StatusCode::INVALID_ARGUMENT, "explicit_pose.T_parent_anchor.translation");
}

TEST_F(ServerTest, AnchorByRayOnMugHandle) {
  ASSERT_TRUE(h().create_standard_scene("s"));
  // Horizontally toward the handle from +x.
  v1::Anchor a;
  Status s = h().grasp_on_handle("s", &a);
  ASSERT_TRUE(s.ok()) << describe(s);
  EXPECT_EQ(a.parent_object_id(), "mug");
  EXPECT_EQ(a.radius_m(), 0.02);  // 0 means the default
  EXPECT_NEAR((eig(a.p_world()) - kMugHandleWorld).norm(), 0.0, 3e-3) << eig(a.p_world()).transpose();
  EXPECT_NEAR(a.p_world().y(), 0.0, 1e-9);
  EXPECT_NEAR(a.p_world().z(), 0.05, 1e-9);
  // Stored object-relative: T_parent_anchor's translation is the hit in the mug frame.
  EXPECT_NEAR((eig(a.t_parent_anchor().translation()) + kMugPosition - eig(a.p_world())).norm(), 0.0, 1e-9);
  // The anchor's +z is the surface normal, facing the ray origin (+x).
  const v1::Quat& q = a.t_parent_anchor().rotation();
  const pj::Vector3d z_axis = pj::to_eigen(pj::QuatWxyz{q.qw(), q.qx(), q.qy(), q.qz()}) * pj::Vector3d::UnitZ();
  EXPECT_GT(z_axis.x(), 0.9) << z_axis.transpose();

  // Straight down onto the mug's rim side wall from above lands on the mug as well.
  v1::Anchor top;
  s = h().anchor_by_ray("s", v1::GRASP, {0.1 - 0.038, 0.0, 0.5}, {0, 0, -1}, &top);
  ASSERT_TRUE(s.ok()) << describe(s);
  EXPECT_EQ(top.parent_object_id(), "mug");
  EXPECT_NEAR(top.p_world().z(), kMugHeight, 2e-3);

  // attach_to_world keeps the hit point but parents it to the world.
  v1::Anchor w;
  s = h().anchor_by_ray("s", v1::GRASP, {0.5, 0.0, 0.05}, {-2, 0, 0}, &w, 0.0, true);
  ASSERT_TRUE(s.ok()) << describe(s);
  EXPECT_EQ(w.parent_object_id(), "");
  EXPECT_NEAR((eig(w.p_world()) - eig(a.p_world())).norm(), 0.0, 1e-9);
  EXPECT_NEAR((eig(w.t_parent_anchor().translation()) - eig(a.p_world())).norm(), 0.0, 1e-9);
}

TEST_F(ServerTest, AnchorByPixelOnMug) {
  ASSERT_TRUE(h().create_standard_scene("s"));
  // A camera on +y at the mug's mid-height, looking horizontally at the mug's axis.
  const pj::Vector3d centre = kMugPosition + pj::Vector3d(0, 0, 0.05);
  const pj::Camera cam = make_camera(centre + pj::Vector3d(0, 0.5, 0), centre);
  const pj::Vector2d uv = pinhole(cam, centre);
  ASSERT_NEAR(uv.x(), 111.5, 1e-9);
  ASSERT_NEAR(uv.y(), 111.5, 1e-9);
  v1::CreateAnchorRequest req;
  req.set_scene_id("s");
  req.set_kind(v1::GRASP);
  *req.mutable_pixel()->mutable_camera() = camera_proto(cam);
  req.mutable_pixel()->set_u(uv.x());
  req.mutable_pixel()->set_v(uv.y());
  v1::Anchor a;
  const Status s = h().CreateAnchor(req, &a);
  ASSERT_TRUE(s.ok()) << describe(s);
  EXPECT_EQ(a.parent_object_id(), "mug");
  // The ray hits the outer wall facing the camera.
  EXPECT_NEAR((eig(a.p_world()) - (centre + pj::Vector3d(0, kMugRadius, 0))).norm(), 0.0, 1e-3)
      << eig(a.p_world()).transpose();

  // With the (oblique) mask camera, the pixel where a table point projects lands on the table there.
  const pj::Camera oblique = mask_camera();
  const pj::Vector3d spot(0.22, -0.1, 0.0);
  const pj::Vector2d spot_uv = pinhole(oblique, spot);
  *req.mutable_pixel()->mutable_camera() = camera_proto(oblique);
  req.mutable_pixel()->set_u(spot_uv.x());
  req.mutable_pixel()->set_v(spot_uv.y());
  req.set_kind(v1::PLACE);
  v1::Anchor t;
  ASSERT_TRUE(h().CreateAnchor(req, &t).ok());
  EXPECT_EQ(t.parent_object_id(), "table");
  EXPECT_NEAR((eig(t.p_world()) - spot).norm(), 0.0, 1e-6) << eig(t.p_world()).transpose();
}

TEST_F(ServerTest, AnchorPlaceByRayOnTable) {
  ASSERT_TRUE(h().create_standard_scene("s"));
  v1::Anchor p;
  const Status s = h().place_on_table("s", &p, 0.03);
  ASSERT_TRUE(s.ok()) << describe(s);
  EXPECT_EQ(p.kind(), v1::PLACE);
  EXPECT_EQ(p.parent_object_id(), "table");
  EXPECT_NEAR((eig(p.p_world()) - pj::Vector3d(0.22, -0.1, 0.0)).norm(), 0.0, 1e-6);
  EXPECT_EQ(p.radius_m(), 0.03);
  // Normal +z: the anchor's z axis is world up.
  const v1::Quat& q = p.t_parent_anchor().rotation();
  const pj::Vector3d z_axis = pj::to_eigen(pj::QuatWxyz{q.qw(), q.qx(), q.qy(), q.qz()}) * pj::Vector3d::UnitZ();
  EXPECT_NEAR(z_axis.z(), 1.0, 1e-9);
}

TEST_F(ServerTest, AnchorGetListFilters) {
  ASSERT_TRUE(h().create_standard_scene("s"));
  ASSERT_TRUE(h().create_standard_scene("other"));
  v1::Anchor g, p, g2, o;
  ASSERT_TRUE(h().grasp_on_handle("s", &g).ok());
  ASSERT_TRUE(h().place_on_table("s", &p).ok());
  ASSERT_TRUE(h().anchor_by_ray("s", v1::GRASP, {0.1, 0.5, 0.05}, {0, -1, 0}, &g2).ok());
  ASSERT_TRUE(h().place_on_table("other", &o).ok());

  v1::GetAnchorRequest get;
  get.set_anchor_id(p.anchor_id());
  v1::Anchor got;
  ASSERT_TRUE(h().GetAnchor(get, &got).ok());
  EXPECT_EQ(got.SerializeAsString(), p.SerializeAsString());

  auto list = [&](const std::string& scene, v1::AnchorKind kind, bool drawn_only) {
    v1::ListAnchorsRequest req;
    req.set_scene_id(scene);
    req.set_kind(kind);
    req.set_drawn_only(drawn_only);
    v1::ListAnchorsResponse resp;
    const Status s = h().ListAnchors(req, &resp);
    EXPECT_TRUE(s.ok()) << describe(s);
    std::vector<std::string> ids;
    for (const auto& a : resp.anchors()) ids.push_back(a.anchor_id());
    return ids;
  };
  // Creation order is kept.
  EXPECT_EQ(list("s", v1::ANCHOR_KIND_UNSPECIFIED, false),
            (std::vector<std::string>{g.anchor_id(), p.anchor_id(), g2.anchor_id()}));
  EXPECT_EQ(list("s", v1::GRASP, false), (std::vector<std::string>{g.anchor_id(), g2.anchor_id()}));
  EXPECT_EQ(list("s", v1::PLACE, false), (std::vector<std::string>{p.anchor_id()}));
  EXPECT_EQ(list("other", v1::ANCHOR_KIND_UNSPECIFIED, false), (std::vector<std::string>{o.anchor_id()}));

  v1::UpdateAnchorRequest up;
  up.set_anchor_id(g.anchor_id());
  up.set_active(false);
  v1::Anchor updated;
  ASSERT_TRUE(h().UpdateAnchor(up, &updated).ok());
  EXPECT_FALSE(updated.active());
  EXPECT_EQ(list("s", v1::ANCHOR_KIND_UNSPECIFIED, true), (std::vector<std::string>{p.anchor_id(), g2.anchor_id()}));
  EXPECT_EQ(list("s", v1::GRASP, true), (std::vector<std::string>{g2.anchor_id()}));
  EXPECT_EQ(list("s", v1::ANCHOR_KIND_UNSPECIFIED, false).size(), 3u);

  v1::ListAnchorsRequest bad;
  bad.set_scene_id("nope");
  v1::ListAnchorsResponse resp;
  EXPECT_STATUS(h().ListAnchors(bad, &resp), StatusCode::NOT_FOUND, "scene_id");
}

TEST_F(ServerTest, AnchorUpdateRadiusActiveReparent) {
  ASSERT_TRUE(h().create_standard_scene("s"));
  v1::Anchor a;
  ASSERT_TRUE(h().grasp_on_handle("s", &a).ok());

  v1::UpdateAnchorRequest up;
  up.set_anchor_id(a.anchor_id());
  up.set_radius_m(0.035);
  v1::Anchor u;
  ASSERT_TRUE(h().UpdateAnchor(up, &u).ok());
  EXPECT_EQ(u.radius_m(), 0.035);
  EXPECT_TRUE(u.active());  // untouched
  EXPECT_EQ(u.parent_object_id(), "mug");
  EXPECT_GE(u.updated_unix_ms(), a.created_unix_ms());
  EXPECT_EQ(u.created_unix_ms(), a.created_unix_ms());

  for (double bad : {-1.0, kNaN, 5.0, std::numeric_limits<double>::infinity()}) {
    up.set_radius_m(bad);
    EXPECT_STATUS(h().UpdateAnchor(up, &u), StatusCode::INVALID_ARGUMENT, "radius_m") << bad;
  }
  up.clear_radius_m();
  v1::GetAnchorRequest get;
  get.set_anchor_id(a.anchor_id());
  v1::Anchor got;
  ASSERT_TRUE(h().GetAnchor(get, &got).ok());
  EXPECT_EQ(got.radius_m(), 0.035);  // the rejected updates changed nothing

  // Move the mug (stored pose), then re-parent to the world: p_world stays where it is.
  v1::SetObjectPosesRequest move;
  move.set_scene_id("s");
  *move.add_object_poses() = object_state("mug", {0.1, 0.05, 0.0});
  v1::Scene scene;
  ASSERT_TRUE(h().SetObjectPoses(move, &scene).ok());
  ASSERT_TRUE(h().GetAnchor(get, &got).ok());
  const pj::Vector3d p_before = eig(got.p_world());
  EXPECT_NEAR((p_before - (eig(a.p_world()) + pj::Vector3d(0, 0.05, 0))).norm(), 0.0, 1e-9);  // follows the mug

  up.set_parent_object_id("");
  ASSERT_TRUE(h().UpdateAnchor(up, &u).ok());
  EXPECT_EQ(u.parent_object_id(), "");
  EXPECT_NEAR((eig(u.p_world()) - p_before).norm(), 0.0, 1e-9);
  EXPECT_NEAR((eig(u.t_parent_anchor().translation()) - p_before).norm(), 0.0, 1e-9);

  // Moving the mug again no longer moves the (world) anchor.
  *move.mutable_object_poses(0) = object_state("mug", kMugPosition);
  ASSERT_TRUE(h().SetObjectPoses(move, &scene).ok());
  ASSERT_TRUE(h().GetAnchor(get, &got).ok());
  EXPECT_NEAR((eig(got.p_world()) - p_before).norm(), 0.0, 1e-9);

  // Re-parent to the pot with an explicit pose.
  up.set_parent_object_id("pot");
  *up.mutable_t_parent_anchor() = pose_at(0.12, 0, 0.09);
  ASSERT_TRUE(h().UpdateAnchor(up, &u).ok());
  EXPECT_EQ(u.parent_object_id(), "pot");
  EXPECT_NEAR((eig(u.p_world()) - (kPotPosition + pj::Vector3d(0.12, 0, 0.09))).norm(), 0.0, 1e-9);
  up.set_parent_object_id("ghost");
  EXPECT_STATUS(h().UpdateAnchor(up, &u), StatusCode::NOT_FOUND, "parent_object_id");

  // active = false hides it from drawn_only listings.
  v1::UpdateAnchorRequest off;
  off.set_anchor_id(a.anchor_id());
  off.set_active(false);
  ASSERT_TRUE(h().UpdateAnchor(off, &u).ok());
  EXPECT_FALSE(u.active());
  v1::ListAnchorsRequest list;
  list.set_scene_id("s");
  list.set_drawn_only(true);
  v1::ListAnchorsResponse listed;
  ASSERT_TRUE(h().ListAnchors(list, &listed).ok());
  EXPECT_EQ(listed.anchors_size(), 0);
  list.set_drawn_only(false);
  ASSERT_TRUE(h().ListAnchors(list, &listed).ok());
  EXPECT_EQ(listed.anchors_size(), 1);
}

TEST_F(ServerTest, AnchorDeleteThenGetIsNotFound) {
  ASSERT_TRUE(h().create_standard_scene("s"));
  v1::Anchor a;
  ASSERT_TRUE(h().grasp_on_handle("s", &a).ok());
  v1::DeleteAnchorRequest del;
  del.set_anchor_id(a.anchor_id());
  v1::DeleteAnchorResponse del_out;
  ASSERT_TRUE(h().DeleteAnchor(del, &del_out).ok());
  v1::GetAnchorRequest get;
  get.set_anchor_id(a.anchor_id());
  v1::Anchor got;
  EXPECT_STATUS(h().GetAnchor(get, &got), StatusCode::NOT_FOUND, "anchor_id");
  EXPECT_STATUS(h().DeleteAnchor(del, &del_out), StatusCode::NOT_FOUND, "anchor_id");
  v1::GetSceneRequest gs;
  gs.set_scene_id("s");
  v1::Scene scene;
  ASSERT_TRUE(h().GetScene(gs, &scene).ok());
  EXPECT_EQ(scene.anchor_count(), 0u);

  // Deleting the scene deletes its anchors.
  v1::Anchor b;
  ASSERT_TRUE(h().place_on_table("s", &b).ok());
  v1::DeleteSceneRequest ds;
  ds.set_scene_id("s");
  v1::DeleteSceneResponse ds_out;
  ASSERT_TRUE(h().DeleteScene(ds, &ds_out).ok());
  get.set_anchor_id(b.anchor_id());
  EXPECT_STATUS(h().GetAnchor(get, &got), StatusCode::NOT_FOUND, "anchor_id");
}

TEST_F(ServerTest, AnchorCreateErrors) {
  ASSERT_TRUE(h().create_standard_scene("s"));
  v1::CreateAnchorRequest base;
  base.set_scene_id("s");
  base.set_kind(v1::GRASP);
  base.mutable_explicit_pose()->set_parent_object_id("mug");
  *base.mutable_explicit_pose()->mutable_t_parent_anchor() = pose_at(0.075, 0, 0.05);
  v1::Anchor a;

  auto req = base;
  req.set_kind(v1::ANCHOR_KIND_UNSPECIFIED);
  EXPECT_STATUS(h().CreateAnchor(req, &a), StatusCode::INVALID_ARGUMENT, "kind");
  req.set_kind(static_cast<v1::AnchorKind>(7));
  EXPECT_STATUS(h().CreateAnchor(req, &a), StatusCode::INVALID_ARGUMENT, "kind");

  req = base;
  req.set_radius_m(0.0);
  ASSERT_TRUE(h().CreateAnchor(req, &a).ok());
  EXPECT_EQ(a.radius_m(), 0.02);
  for (double bad : {-1.0, kNaN, 5.0}) {
    req.set_radius_m(bad);
    EXPECT_STATUS(h().CreateAnchor(req, &a), StatusCode::INVALID_ARGUMENT, "radius_m") << bad;
  }

  req = base;
  req.set_scene_id("nowhere");
  EXPECT_STATUS(h().CreateAnchor(req, &a), StatusCode::NOT_FOUND, "scene_id");

  req = base;
  req.clear_explicit_pose();
  EXPECT_STATUS(h().CreateAnchor(req, &a), StatusCode::INVALID_ARGUMENT, "placement");

  // Ray placement: zero-length direction, NaN origin, and a miss.
  EXPECT_STATUS(h().anchor_by_ray("s", v1::GRASP, {0.5, 0, 0.05}, {0, 0, 0}, &a), StatusCode::INVALID_ARGUMENT,
                "direction_world");
  EXPECT_STATUS(h().anchor_by_ray("s", v1::GRASP, {kNaN, 0, 0.05}, {-1, 0, 0}, &a), StatusCode::INVALID_ARGUMENT,
                "ray.origin_world");
  EXPECT_STATUS(h().anchor_by_ray("s", v1::GRASP, {0.5, 0, 0.05}, {0, 0, 1}, &a), StatusCode::NOT_FOUND, "ray");
  EXPECT_STATUS(h().anchor_by_ray("s", v1::GRASP, {0.5, 0, 0.05}, {1, 0, 0}, &a), StatusCode::NOT_FOUND, "hits nothing");

  // Pixel placement outside the image and with a bad camera.
  const pj::Camera cam = mask_camera();
  req = base;
  *req.mutable_pixel()->mutable_camera() = camera_proto(cam);
  for (auto uv : {std::pair<double, double>{224.0, 100.0}, {-1.0, 100.0}, {100.0, 300.0}, {100.0, -0.6}, {kNaN, 5.0}}) {
    req.mutable_pixel()->set_u(uv.first);
    req.mutable_pixel()->set_v(uv.second);
    EXPECT_STATUS(h().CreateAnchor(req, &a), StatusCode::INVALID_ARGUMENT, "pixel") << uv.first << "," << uv.second;
  }
  req.mutable_pixel()->set_u(111.5);
  req.mutable_pixel()->set_v(111.5);
  req.mutable_pixel()->mutable_camera()->mutable_intrinsics()->set_fy(-3);
  EXPECT_STATUS(h().CreateAnchor(req, &a), StatusCode::INVALID_ARGUMENT, "pixel.camera.intrinsics.fy");

  // Author too long.
  req = base;
  req.set_author(std::string(300, 'x'));
  EXPECT_STATUS(h().CreateAnchor(req, &a), StatusCode::INVALID_ARGUMENT, "author");

  // Only the one defaulted anchor was created.
  v1::ListAnchorsRequest list;
  list.set_scene_id("s");
  v1::ListAnchorsResponse listed;
  ASSERT_TRUE(h().ListAnchors(list, &listed).ok());
  EXPECT_EQ(listed.anchors_size(), 1);
}

TEST_F(ServerTest, AnchorUnknownIdsAreNotFound) {
  ASSERT_TRUE(h().create_standard_scene("s"));
  v1::Anchor a;
  v1::GetAnchorRequest get;
  get.set_anchor_id("anc_doesnotexist");
  EXPECT_STATUS(h().GetAnchor(get, &a), StatusCode::NOT_FOUND, "anchor_id");
  v1::UpdateAnchorRequest up;
  up.set_anchor_id("anc_doesnotexist");
  up.set_radius_m(0.01);
  EXPECT_STATUS(h().UpdateAnchor(up, &a), StatusCode::NOT_FOUND, "anchor_id");
  v1::DeleteAnchorRequest del;
  del.set_anchor_id("");
  v1::DeleteAnchorResponse del_out;
  EXPECT_STATUS(h().DeleteAnchor(del, &del_out), StatusCode::NOT_FOUND, "anchor_id");
}

// ---- stage ----------------------------------------------------------------------------------------------

TEST_F(ServerTest, StagePostGraspRetiresGraspAnchors) {
  ASSERT_TRUE(h().create_standard_scene("s"));
  v1::Anchor g, p;
  ASSERT_TRUE(h().grasp_on_handle("s", &g).ok());
  ASSERT_TRUE(h().place_on_table("s", &p).ok());

  v1::RenderMasksRequest render;
  render.set_scene_id("s");
  *render.mutable_camera() = camera_proto(mask_camera());
  auto drawn_ids = [&]() {
    v1::RenderMasksResponse resp;
    const Status s = h().RenderMasks(render, &resp);
    EXPECT_TRUE(s.ok()) << describe(s);
    std::vector<std::string> ids;
    for (const auto& m : resp.masks()) {
      ids.push_back(m.anchor_id());
      EXPECT_GT(m.pixel_count(), 0u) << m.anchor_id();
    }
    return std::make_pair(ids, resp.stage());
  };
  auto [pre_ids, pre_stage] = drawn_ids();
  EXPECT_EQ(pre_ids, (std::vector<std::string>{g.anchor_id(), p.anchor_id()}));
  EXPECT_EQ(pre_stage, v1::PRE_GRASP);

  v1::SetStageRequest stage;
  stage.set_scene_id("s");
  stage.set_stage(v1::POST_GRASP);
  v1::Scene scene;
  ASSERT_TRUE(h().SetStage(stage, &scene).ok());
  EXPECT_EQ(scene.stage(), v1::POST_GRASP);

  v1::GetAnchorRequest get;
  get.set_anchor_id(g.anchor_id());
  v1::Anchor got;
  ASSERT_TRUE(h().GetAnchor(get, &got).ok());
  EXPECT_TRUE(got.retired());
  EXPECT_TRUE(got.active());
  get.set_anchor_id(p.anchor_id());
  ASSERT_TRUE(h().GetAnchor(get, &got).ok());
  EXPECT_FALSE(got.retired());

  auto [post_ids, post_stage] = drawn_ids();
  EXPECT_EQ(post_ids, (std::vector<std::string>{p.anchor_id()}));
  EXPECT_EQ(post_stage, v1::POST_GRASP);
  v1::ListAnchorsRequest list;
  list.set_scene_id("s");
  list.set_drawn_only(true);
  v1::ListAnchorsResponse listed;
  ASSERT_TRUE(h().ListAnchors(list, &listed).ok());
  ASSERT_EQ(listed.anchors_size(), 1);
  EXPECT_EQ(listed.anchors(0).anchor_id(), p.anchor_id());

  stage.set_stage(v1::PRE_GRASP);
  ASSERT_TRUE(h().SetStage(stage, &scene).ok());
  EXPECT_EQ(scene.stage(), v1::PRE_GRASP);
  auto [back_ids, back_stage] = drawn_ids();
  EXPECT_EQ(back_ids, (std::vector<std::string>{g.anchor_id(), p.anchor_id()}));
  EXPECT_EQ(back_stage, v1::PRE_GRASP);

  stage.set_stage(static_cast<v1::TaskStage>(9));
  EXPECT_STATUS(h().SetStage(stage, &scene), StatusCode::INVALID_ARGUMENT, "stage");
  stage.set_scene_id("nope");
  stage.set_stage(v1::POST_GRASP);
  EXPECT_STATUS(h().SetStage(stage, &scene), StatusCode::NOT_FOUND, "scene_id");
}

// ---- raycast --------------------------------------------------------------------------------------------

v1::RaycastRequest ray_request(const std::string& scene, const pj::Vector3d& origin, const pj::Vector3d& dir) {
  v1::RaycastRequest req;
  req.set_scene_id(scene);
  *req.mutable_origin_world() = vec3(origin);
  *req.mutable_direction_world() = vec3(dir);
  return req;
}

TEST_F(ServerTest, RaycastHitsMugAtAnalyticDistance) {
  ASSERT_TRUE(h().create_standard_scene("s"));
  const double d = 2.0;  // from the mug's axis
  auto req = ray_request("s", kMugPosition + pj::Vector3d(0, d, 0.05), {0, -3, 0});  // any length
  v1::RaycastResponse hit;
  ASSERT_TRUE(h().Raycast(req, &hit).ok());
  ASSERT_TRUE(hit.hit());
  EXPECT_EQ(hit.object_id(), "mug");
  EXPECT_NEAR(hit.distance_m(), d - kMugRadius, 1e-3);  // 48-segment tessellation
  EXPECT_NEAR(hit.p_world().y(), kMugRadius, 1e-3);
  EXPECT_NEAR(hit.p_world().x(), kMugPosition.x(), 1e-6);  // Embree works in single precision
  EXPECT_NEAR(hit.p_world().z(), 0.05, 1e-6);
  EXPECT_NEAR(hit.n_world().y(), 1.0, 1e-2);  // faces the ray origin
  EXPECT_NEAR((eig(hit.p_object()) - (eig(hit.p_world()) - kMugPosition)).norm(), 0.0, 1e-6);

  // max_distance_m short of the wall: no hit.
  req.set_max_distance_m(1.5);
  ASSERT_TRUE(h().Raycast(req, &hit).ok());
  EXPECT_FALSE(hit.hit());

  // Down onto the table far from everything.
  req = ray_request("s", {0.4, 0.3, 1.0}, {0, 0, -1});
  ASSERT_TRUE(h().Raycast(req, &hit).ok());
  ASSERT_TRUE(hit.hit());
  EXPECT_EQ(hit.object_id(), "table");
  EXPECT_NEAR(hit.distance_m(), 1.0, 1e-6);
  // Up into the sky.
  req = ray_request("s", {0.4, 0.3, 1.0}, {0, 0, 1});
  ASSERT_TRUE(h().Raycast(req, &hit).ok());
  EXPECT_FALSE(hit.hit());
}

TEST_F(ServerTest, RaycastObjectPosesOverrideIsPerCall) {
  ASSERT_TRUE(h().create_standard_scene("s"));
  const double d = 2.0;
  auto req = ray_request("s", kMugPosition + pj::Vector3d(0, d, 0.05), {0, -1, 0});
  *req.add_object_poses() = object_state("mug", kMugPosition + pj::Vector3d(0, 0.5, 0));
  v1::RaycastResponse hit;
  ASSERT_TRUE(h().Raycast(req, &hit).ok());
  ASSERT_TRUE(hit.hit());
  EXPECT_EQ(hit.object_id(), "mug");
  EXPECT_NEAR(hit.distance_m(), d - 0.5 - kMugRadius, 1e-3);
  EXPECT_NEAR(hit.p_object().y(), kMugRadius, 1e-3);

  req.clear_object_poses();
  ASSERT_TRUE(h().Raycast(req, &hit).ok());
  ASSERT_TRUE(hit.hit());
  EXPECT_NEAR(hit.distance_m(), d - kMugRadius, 1e-3);

  // The stored pose is untouched.
  v1::GetSceneRequest gs;
  gs.set_scene_id("s");
  v1::Scene scene;
  ASSERT_TRUE(h().GetScene(gs, &scene).ok());
  EXPECT_NEAR(scene.objects(1).t_world_object().translation().y(), 0.0, 1e-12);
}

TEST_F(ServerTest, RaycastErrors) {
  ASSERT_TRUE(h().create_standard_scene("s"));
  v1::RaycastResponse hit;
  auto req = ray_request("s", {0.5, 0, 0.05}, {-1, 0, 0});
  *req.add_object_poses() = object_state("saucer", {0, 0, 0});
  EXPECT_STATUS(h().Raycast(req, &hit), StatusCode::NOT_FOUND, "object_poses[0].object_id");

  req = ray_request("s", {0.5, 0, 0.05}, {-1, 0, 0});
  *req.add_object_poses() = object_state("mug", {0, 0, 0});
  req.mutable_object_poses(0)->mutable_t_world_object()->mutable_rotation()->set_qz(0.5);
  EXPECT_STATUS(h().Raycast(req, &hit), StatusCode::INVALID_ARGUMENT, "object_poses[0].T_world_object.rotation");

  req = ray_request("s", {0.5, 0, 0.05}, {0, 0, 0});
  EXPECT_STATUS(h().Raycast(req, &hit), StatusCode::INVALID_ARGUMENT, "direction_world");
  req = ray_request("s", {0.5, 0, 0.05}, {-1, 0, 0});
  req.set_max_distance_m(-1);
  EXPECT_STATUS(h().Raycast(req, &hit), StatusCode::INVALID_ARGUMENT, "max_distance_m");
  req = ray_request("nope", {0.5, 0, 0.05}, {-1, 0, 0});
  EXPECT_STATUS(h().Raycast(req, &hit), StatusCode::NOT_FOUND, "scene_id");
}

}  // namespace
}  // namespace spacevla::anchor_server::testing
