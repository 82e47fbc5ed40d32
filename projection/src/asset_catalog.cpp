#include "spacevla/projection/asset_catalog.hpp"

#include <fstream>
#include <nlohmann/json.hpp>

namespace spacevla::projection {
namespace {
Vector3d vec3(const nlohmann::json& j) { return Vector3d(j.at(0).get<double>(), j.at(1).get<double>(), j.at(2).get<double>()); }
}  // namespace

const GraspAffordance& ObjectAsset::grasp(const std::string& affordance) const {
  for (const GraspAffordance& g : grasps) {
    if (g.name == affordance) return g;
  }
  throw std::out_of_range("object '" + name + "' has no grasp affordance '" + affordance + "'");
}

AssetCatalog::AssetCatalog(const std::string& assets_dir) {
  const std::string path = assets_dir + "/objects.json";
  std::ifstream in(path);
  if (!in) throw std::runtime_error("asset catalog: cannot open '" + path + "'");
  try {
    const nlohmann::json doc = nlohmann::json::parse(in);
    for (const auto& [name, j] : doc.at("objects").items()) {
      ObjectAsset a;
      a.name = name;
      a.mesh_path = assets_dir + "/" + j.at("mesh").get<std::string>();
      a.bbox_min = vec3(j.at("bounding_box").at("min"));
      a.bbox_max = vec3(j.at("bounding_box").at("max"));
      if (j.contains("grasp_affordances")) {
        for (const auto& g : j.at("grasp_affordances")) {
          a.grasps.push_back(GraspAffordance{g.at("name").get<std::string>(), vec3(g.at("point")),
                                             vec3(g.at("approach")).normalized()});
        }
      }
      objects_.emplace(name, std::move(a));
    }
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error("asset catalog '" + path + "': " + e.what());
  }
}

const ObjectAsset& AssetCatalog::object(const std::string& name) const {
  auto it = objects_.find(name);
  if (it == objects_.end()) throw std::out_of_range("asset catalog: no object '" + name + "'");
  return it->second;
}

}  // namespace spacevla::projection
