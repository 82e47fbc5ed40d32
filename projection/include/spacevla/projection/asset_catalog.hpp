// The asset catalog: assets/objects.json (written by assets/tools/generate_meshes.py) read into
// plain structs. Object frames: z up, origin at the centre of the bottom footprint; the table's frame
// origin is the centre of its top surface.
#pragma once

#include <cmath>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "spacevla/projection/pose.hpp"

namespace spacevla::projection {

struct GraspAffordance {
  std::string name;                       // e.g. "handle", "rim"
  Vector3d p_object = Vector3d::Zero();   // point on the surface, object frame, metres
  Vector3d approach_object = Vector3d::UnitZ();  // unit outward normal the gripper comes along

  // A side grasp: the gripper comes in closer to horizontal than 45 deg (object upright): the mug's
  // and pot's handles, the thermos body. The others come from above (rims, the cap, the saucepan's
  // long handle).
  bool from_the_side() const { return std::abs(approach_object.z()) < kSideGraspMaxApproachZ; }
  static constexpr double kSideGraspMaxApproachZ = 0.7071;  // cos 45 deg
};

struct ObjectAsset {
  std::string name;
  std::string mesh_path;                  // absolute
  Vector3d bbox_min = Vector3d::Zero(), bbox_max = Vector3d::Zero();  // object frame
  std::vector<GraspAffordance> grasps;

  const GraspAffordance& grasp(const std::string& affordance) const;  // throws std::out_of_range
};

class AssetCatalog {
 public:
  // Reads <assets_dir>/objects.json; throws std::runtime_error naming the file and the problem.
  explicit AssetCatalog(const std::string& assets_dir);
  const ObjectAsset& object(const std::string& name) const;  // throws std::out_of_range naming it
  const std::map<std::string, ObjectAsset>& objects() const { return objects_; }

 private:
  std::map<std::string, ObjectAsset> objects_;
};

}  // namespace spacevla::projection
