#include "spacevla/projection/ray_scene.hpp"

#include <cstring>
#include <limits>
#include <cstdio>
#include <stdexcept>

namespace spacevla::projection {

namespace {
const char* error_name(RTCError code) {
  switch (code) {
    case RTC_ERROR_NONE: return "no error";
    case RTC_ERROR_INVALID_ARGUMENT: return "invalid argument";
    case RTC_ERROR_INVALID_OPERATION: return "invalid operation";
    case RTC_ERROR_OUT_OF_MEMORY: return "out of memory";
    case RTC_ERROR_UNSUPPORTED_CPU: return "unsupported CPU";
    case RTC_ERROR_CANCELLED: return "cancelled";
    default: return "unknown error";
  }
}
}  // namespace

void RayScene::on_device_error(void* self, RTCError code, const char* message) {
  // Called from inside Embree: record (and report) the error, never throw through C frames.
  auto* scene = static_cast<RayScene*>(self);
  std::string text = std::string(error_name(code)) + (message != nullptr ? std::string(": ") + message : "");
  std::fprintf(stderr, "Embree error: %s\n", text.c_str());
  if (scene->device_error_.empty()) scene->device_error_ = std::move(text);
}

void RayScene::check_device(const char* what) {
  if (device_error_.empty()) return;
  const std::string message = std::move(device_error_);
  device_error_.clear();
  throw std::runtime_error(std::string("Embree, ") + what + ": " + message);
}

RayScene::RayScene() {
  device_ = rtcNewDevice(nullptr);
  if (device_ == nullptr) {
    throw std::runtime_error(std::string("Embree: rtcNewDevice failed: ") + error_name(rtcGetDeviceError(nullptr)));
  }
  rtcSetDeviceErrorFunction(device_, &RayScene::on_device_error, this);
  top_ = rtcNewScene(device_);
  // Poses change every control step: a fast-to-build top level beats a slightly faster one.
  rtcSetSceneBuildQuality(top_, RTC_BUILD_QUALITY_LOW);
  rtcSetSceneFlags(top_, RTC_SCENE_FLAG_DYNAMIC);
}

RayScene::~RayScene() {
  for (auto& o : objects_) rtcReleaseGeometry(o.instance);
  rtcReleaseScene(top_);
  for (auto& [mesh, scene] : mesh_scenes_) rtcReleaseScene(scene);
  rtcReleaseDevice(device_);
}

RTCScene RayScene::mesh_scene(const std::shared_ptr<const TriMesh>& mesh) {
  auto it = mesh_scenes_.find(mesh.get());
  if (it != mesh_scenes_.end()) return it->second;
  RTCScene scene = rtcNewScene(device_);
  rtcSetSceneBuildQuality(scene, RTC_BUILD_QUALITY_HIGH);  // built once, traced every step
  // Watertight: rays through shared edges and vertices (a mesh's own affordance points are
  // vertices) must hit, not slip between triangles (Embree's default fast mode lets them).
  rtcSetSceneFlags(scene, RTC_SCENE_FLAG_ROBUST);
  RTCGeometry geom = rtcNewGeometry(device_, RTC_GEOMETRY_TYPE_TRIANGLE);
  // Embree reads vertices with 16-byte loads: the buffer needs one float of padding at the end.
  auto* vb = static_cast<float*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                                         3 * sizeof(float), mesh->vertices.size() + 1));
  std::memcpy(vb, mesh->vertices.data(), mesh->vertices.size() * 3 * sizeof(float));
  auto* ib = static_cast<uint32_t*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                                            3 * sizeof(uint32_t), mesh->triangles.size()));
  std::memcpy(ib, mesh->triangles.data(), mesh->triangles.size() * 3 * sizeof(uint32_t));
  rtcCommitGeometry(geom);
  rtcAttachGeometry(scene, geom);
  rtcReleaseGeometry(geom);
  rtcCommitScene(scene);
  if (!device_error_.empty()) {
    rtcReleaseScene(scene);
    check_device("building a mesh's ray scene");
  }
  mesh_scenes_.emplace(mesh.get(), scene);
  return scene;
}

int RayScene::add_object(const std::string& object_id, std::shared_ptr<const TriMesh> mesh,
                         const Isometry3d& T_world_object) {
  if (index_by_id_.count(object_id)) throw std::invalid_argument("object '" + object_id + "' already in the scene");
  if (!mesh) throw std::invalid_argument("object '" + object_id + "' has no mesh");
  Object o;
  o.id = object_id;
  o.T_world_object = T_world_object;
  o.instance = rtcNewGeometry(device_, RTC_GEOMETRY_TYPE_INSTANCE);
  rtcSetGeometryInstancedScene(o.instance, mesh_scene(mesh));
  o.mesh = std::move(mesh);
  const int index = static_cast<int>(objects_.size());
  rtcAttachGeometryByID(top_, o.instance, static_cast<unsigned>(index));
  objects_.push_back(std::move(o));
  index_by_id_.emplace(object_id, index);
  top_dirty_ = true;
  return index;
}

void RayScene::set_pose(int index, const Isometry3d& T_world_object) {
  Object& o = objects_.at(static_cast<size_t>(index));
  if (o.T_world_object.isApprox(T_world_object, 0.0)) return;
  o.T_world_object = T_world_object;
  o.dirty = true;
  top_dirty_ = true;
}

void RayScene::commit() {
  if (!top_dirty_) return;
  for (auto& o : objects_) {
    if (!o.dirty) continue;
    const Eigen::Matrix<float, 3, 4> M = o.T_world_object.matrix().topRows<3>().cast<float>();  // column-major
    rtcSetGeometryTransform(o.instance, 0, RTC_FORMAT_FLOAT3X4_COLUMN_MAJOR, M.data());
    rtcCommitGeometry(o.instance);
    o.dirty = false;
  }
  rtcCommitScene(top_);
  check_device("committing the scene");
  top_dirty_ = false;
}

int RayScene::find(const std::string& object_id) const {
  auto it = index_by_id_.find(object_id);
  return it == index_by_id_.end() ? -1 : it->second;
}

RayHit RayScene::describe(const RTCRayHit& rh) const {
  RayHit hit;
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return hit;
  hit.hit = true;
  hit.object_index = static_cast<int>(rh.hit.instID[0]);
  hit.distance = rh.ray.tfar;
  const Vector3d origin(rh.ray.org_x, rh.ray.org_y, rh.ray.org_z);
  const Vector3d dir(rh.ray.dir_x, rh.ray.dir_y, rh.ray.dir_z);
  hit.p_world = origin + hit.distance * dir;
  const Object& o = objects_[static_cast<size_t>(hit.object_index)];
  // Embree reports Ng in the instance's object space; poses are rigid, so rotate it.
  Vector3d n = o.T_world_object.linear() * Vector3d(rh.hit.Ng_x, rh.hit.Ng_y, rh.hit.Ng_z);
  n.normalize();
  if (n.dot(dir) > 0) n = -n;
  hit.n_world = n;
  hit.p_object = o.T_world_object.inverse() * hit.p_world;
  return hit;
}

RayHit RayScene::cast(const Vector3d& origin, const Vector3d& direction, double t_near, double t_far) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRayHit rh;
  rh.ray.org_x = static_cast<float>(origin.x());
  rh.ray.org_y = static_cast<float>(origin.y());
  rh.ray.org_z = static_cast<float>(origin.z());
  rh.ray.dir_x = static_cast<float>(direction.x());
  rh.ray.dir_y = static_cast<float>(direction.y());
  rh.ray.dir_z = static_cast<float>(direction.z());
  rh.ray.tnear = static_cast<float>(t_near);
  rh.ray.tfar = t_far == std::numeric_limits<double>::infinity() ? std::numeric_limits<float>::infinity()
                                                                 : static_cast<float>(t_far);
  rh.ray.time = 0;
  rh.ray.mask = 0xFFFFFFFFu;
  rh.ray.id = 0;
  rh.ray.flags = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(top_, &context, &rh);
  return describe(rh);
}

void RayScene::cast_stream(RTCRayHit* rays, size_t count) const {
  if (count == 0) return;
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;  // neighbouring pixels: coherent rays
  rtcIntersect1M(top_, &context, rays, static_cast<unsigned>(count), sizeof(RTCRayHit));
}

void RayScene::cast_packet16(const int* valid, RTCRayHit16* packet) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  rtcIntersect16(valid, top_, &context, packet);
}

}  // namespace spacevla::projection
