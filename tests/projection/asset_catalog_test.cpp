#include "spacevla/projection/asset_catalog.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <string>
#include <vector>

#include "spacevla/projection/mesh.hpp"
#include "spacevla/projection/ray_scene.hpp"

namespace pj = spacevla::projection;

TEST(AssetCatalog, EveryObjectOffersTwoGraspsOnItsSurface) {
  const pj::AssetCatalog catalog(SPACEVLA_ASSETS_DIR);
  for (const char* name : {"mug", "pot", "thermos", "saucepan"}) {
    const pj::ObjectAsset& object = catalog.object(name);
    ASSERT_GE(object.grasps.size(), 2u) << name;  // docs/DESIGN.md §6: at least two distinct grasps
    pj::RayScene scene;
    scene.add_object(name, std::make_shared<const pj::TriMesh>(pj::load_mesh_file(object.mesh_path, 1.0)),
                     pj::Isometry3d::Identity());
    scene.commit();
    for (const pj::GraspAffordance& g : object.grasps) {
      EXPECT_NEAR(g.approach_object.norm(), 1.0, 1e-9) << name << "." << g.name;
      // Coming in along -approach from 20 cm out, the first surface is the grasp point itself.
      const pj::RayHit hit = scene.cast(g.p_object + 0.2 * g.approach_object, -g.approach_object);
      ASSERT_TRUE(hit.hit) << name << "." << g.name;
      EXPECT_LT((hit.p_object - g.p_object).norm(), 2e-3) << name << "." << g.name;
    }
  }
  EXPECT_EQ(catalog.object("mug").grasp("handle").p_object.x(), 0.075);
  EXPECT_THROW(catalog.object("mug").grasp("spout"), std::out_of_range);
  EXPECT_THROW(catalog.object("teapot"), std::out_of_range);
}

// Which grasps come in from the side (collect --grasp, the expert's tilt first): the handles of the
// mug and the pot and the thermos body; rims, the cap and the saucepan's long handle from above.
TEST(AssetCatalog, TheSideGraspsAreTheHandlesOfMugAndPotAndTheThermosBody) {
  const pj::AssetCatalog catalog(SPACEVLA_ASSETS_DIR);
  std::vector<std::string> side, top;
  for (const auto& [name, object] : catalog.objects()) {
    for (const pj::GraspAffordance& g : object.grasps) (g.from_the_side() ? side : top).push_back(name + "/" + g.name);
  }
  std::sort(side.begin(), side.end());
  std::sort(top.begin(), top.end());
  EXPECT_EQ(side, (std::vector<std::string>{"mug/handle", "pot/handle_neg_x", "pot/handle_pos_x", "thermos/body"}));
  EXPECT_EQ(top, (std::vector<std::string>{"mug/rim", "saucepan/handle", "saucepan/rim", "thermos/cap"}));
  pj::GraspAffordance g;
  g.approach_object = pj::Vector3d(std::sqrt(0.5) + 1e-3, 0, std::sqrt(0.5) - 1e-3).normalized();
  EXPECT_TRUE(g.from_the_side()) << "just under 45 deg from horizontal";
  g.approach_object = pj::Vector3d(std::sqrt(0.5) - 1e-3, 0, std::sqrt(0.5) + 1e-3).normalized();
  EXPECT_FALSE(g.from_the_side());
}

TEST(AssetCatalog, MissingOrBrokenManifestIsAClearError) {
  const auto dir = std::filesystem::temp_directory_path() / "spacevla_catalog_test";
  std::filesystem::create_directories(dir);
  std::filesystem::remove(dir / "objects.json");
  try {
    pj::AssetCatalog catalog(dir.string());
    FAIL() << "expected an error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("objects.json"), std::string::npos) << e.what();
  }
  std::ofstream(dir / "objects.json") << R"({"objects": {"mug": {"mesh": "meshes/mug.obj"}})";  // truncated
  EXPECT_THROW(pj::AssetCatalog(dir.string()), std::runtime_error);
}
