// Mesh loading through assimp: formats (test cube exported by assimp itself), scale, the committed
// assets, the content-keyed cache and the error paths.
#include <gtest/gtest.h>

#include <assimp/Exporter.hpp>
#include <assimp/material.h>
#include <assimp/scene.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <set>
#include <sstream>
#include <sys/stat.h>
#include <unistd.h>

#include "spacevla/projection/mesh.hpp"
#include "test_geometry.hpp"

namespace spacevla::projection {
namespace {

namespace fs = std::filesystem;

const Eigen::Vector3f kCubeLo(-0.1f, -0.2f, 0.05f);
const Eigen::Vector3f kCubeHi(0.3f, 0.1f, 0.25f);

// An aiScene holding one mesh (the caller's triangles) under the root node, with one material.
std::unique_ptr<aiScene> to_ai_scene(const TriMesh& m) {
  auto scene = std::make_unique<aiScene>();
  scene->mRootNode = new aiNode("root");
  scene->mNumMaterials = 1;
  scene->mMaterials = new aiMaterial*[1]{new aiMaterial()};
  scene->mNumMeshes = 1;
  scene->mMeshes = new aiMesh*[1]{new aiMesh()};
  aiMesh* mesh = scene->mMeshes[0];
  mesh->mName = "cube";
  mesh->mMaterialIndex = 0;
  mesh->mPrimitiveTypes = aiPrimitiveType_TRIANGLE;
  mesh->mNumVertices = static_cast<unsigned>(m.vertices.size());
  mesh->mVertices = new aiVector3D[m.vertices.size()];
  for (size_t i = 0; i < m.vertices.size(); ++i)
    mesh->mVertices[i] = aiVector3D(m.vertices[i].x(), m.vertices[i].y(), m.vertices[i].z());
  mesh->mNumFaces = static_cast<unsigned>(m.triangles.size());
  mesh->mFaces = new aiFace[m.triangles.size()];
  for (size_t f = 0; f < m.triangles.size(); ++f) {
    aiFace& face = mesh->mFaces[f];
    face.mNumIndices = 3;
    face.mIndices = new unsigned[3]{m.triangles[f][0], m.triangles[f][1], m.triangles[f][2]};
  }
  scene->mRootNode->mNumMeshes = 1;
  scene->mRootNode->mMeshes = new unsigned[1]{0};
  return scene;
}

class MeshFiles : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(fs::temp_directory_path() / ("spacevla_mesh_test_" + std::to_string(::getpid())));
    fs::create_directories(*dir_);
    const auto scene = to_ai_scene(testing::make_box(kCubeLo, kCubeHi));
    Assimp::Exporter exporter;
    // (assimp format id, file name)
    for (const auto& [id, name] : std::vector<std::pair<std::string, std::string>>{
             {"obj", "cube.obj"}, {"stl", "cube_ascii.stl"}, {"stlb", "cube.stl"}, {"ply", "cube_ascii.ply"},
             {"plyb", "cube.ply"}, {"glb2", "cube.glb"}}) {
      const fs::path path = *dir_ / name;
      ASSERT_EQ(exporter.Export(scene.get(), id, path.string()), aiReturn_SUCCESS)
          << id << ": " << exporter.GetErrorString();
    }
  }
  static void TearDownTestSuite() {
    std::error_code ec;
    fs::remove_all(*dir_, ec);
    delete dir_;
  }
  static std::string path(const std::string& name) { return (*dir_ / name).string(); }
  static fs::path* dir_;
};
fs::path* MeshFiles::dir_ = nullptr;

void expect_cube(const TriMesh& m, double scale, const std::string& what) {
  EXPECT_EQ(m.triangles.size(), 12u) << what;
  EXPECT_LT((m.bounds.min() - scale * kCubeLo).norm(), 1e-6 * std::max(1.0, scale)) << what;
  EXPECT_LT((m.bounds.max() - scale * kCubeHi).norm(), 1e-6 * std::max(1.0, scale)) << what;
  for (const auto& t : m.triangles)
    for (int k = 0; k < 3; ++k) ASSERT_LT(t[k], m.vertices.size()) << what;
  // The recomputed bounds agree with the vertices.
  Eigen::AlignedBox3f b;
  b.setEmpty();
  for (const auto& v : m.vertices) b.extend(v);
  EXPECT_EQ(b.min(), m.bounds.min());
  EXPECT_EQ(b.max(), m.bounds.max());
  // Winding survives the round trip: the cube's signed volume is positive and equals its volume.
  double vol6 = 0;
  for (const auto& t : m.triangles) {
    vol6 += m.vertices[t[0]].cast<double>().dot(m.vertices[t[1]].cast<double>().cross(m.vertices[t[2]].cast<double>()));
  }
  const Eigen::Vector3d ext = (kCubeHi - kCubeLo).cast<double>() * scale;
  EXPECT_NEAR(vol6 / 6.0, ext.prod(), 1e-6 * std::max(1.0, scale * scale * scale)) << what;
}

TEST_F(MeshFiles, LoadsEveryFormat) {
  // (A .gltf with an external .bin buffer is not in this list: meshes are parsed from memory, so
  // its buffer reference cannot be resolved. GLB embeds the buffer.)
  for (const std::string name : {"cube.obj", "cube_ascii.stl", "cube.stl", "cube_ascii.ply", "cube.ply", "cube.glb"}) {
    SCOPED_TRACE(name);
    expect_cube(load_mesh_file(path(name), 1.0), 1.0, name);
  }
}

TEST_F(MeshFiles, AppliesNodeTransforms) {
  // The cube under a child node that scales by 2, rotates 90 degrees about z and translates by
  // (1, 2, 3): glTF files often place meshes under transformed nodes.
  auto scene = to_ai_scene(testing::make_box(kCubeLo, kCubeHi));
  aiNode* child = new aiNode("placed");
  child->mParent = scene->mRootNode;
  child->mNumMeshes = 1;
  child->mMeshes = new unsigned[1]{0};
  aiMatrix4x4 S, R, T;
  aiMatrix4x4::Scaling(aiVector3D(2.0f, 2.0f, 2.0f), S);
  aiMatrix4x4::RotationZ(static_cast<float>(M_PI / 2), R);
  aiMatrix4x4::Translation(aiVector3D(1.0f, 2.0f, 3.0f), T);
  child->mTransformation = T * R * S;
  delete[] scene->mRootNode->mMeshes;
  scene->mRootNode->mMeshes = nullptr;
  scene->mRootNode->mNumMeshes = 0;
  scene->mRootNode->addChildren(1, &child);
  Assimp::Exporter exporter;
  ASSERT_EQ(exporter.Export(scene.get(), "glb2", path("placed.glb")), aiReturn_SUCCESS) << exporter.GetErrorString();
  const TriMesh m = load_mesh_file(path("placed.glb"), 0.5);
  // p' = 0.5 * (t + Rz(90) * 2 p): x' = 0.5 (1 - 2 y), y' = 0.5 (2 + 2 x), z' = 0.5 (3 + 2 z).
  const Eigen::Vector3f lo(0.5f * (1 - 2 * kCubeHi.y()), 0.5f * (2 + 2 * kCubeLo.x()), 0.5f * (3 + 2 * kCubeLo.z()));
  const Eigen::Vector3f hi(0.5f * (1 - 2 * kCubeLo.y()), 0.5f * (2 + 2 * kCubeHi.x()), 0.5f * (3 + 2 * kCubeHi.z()));
  EXPECT_EQ(m.triangles.size(), 12u);
  EXPECT_LT((m.bounds.min() - lo).norm(), 1e-5) << m.bounds.min().transpose() << " vs " << lo.transpose();
  EXPECT_LT((m.bounds.max() - hi).norm(), 1e-5) << m.bounds.max().transpose() << " vs " << hi.transpose();
}

TEST_F(MeshFiles, AppliesScale) {
  for (const std::string name : {"cube.obj", "cube.stl", "cube.ply", "cube.glb"}) {
    expect_cube(load_mesh_file(path(name), 2.5), 2.5, name);
    expect_cube(load_mesh_file(path(name), 0.001), 0.001, name);
  }
  // Same through load_mesh_bytes with an explicit format.
  expect_cube(load_mesh_bytes(read_file_bytes(path("cube.glb")), "glb", 3.0), 3.0, "glb bytes");
}

TEST_F(MeshFiles, RejectsBadScale) {
  const std::string bytes = read_file_bytes(path("cube.obj"));
  for (double s : {0.0, -1.0, std::nan(""), std::numeric_limits<double>::infinity()}) {
    try {
      load_mesh_bytes(bytes, "obj", s);
      ADD_FAILURE() << "scale " << s << " accepted";
    } catch (const MeshError& e) {
      EXPECT_NE(std::string(e.what()).find("scale"), std::string::npos) << e.what();
    }
  }
}

template <typename F>
std::string mesh_error_of(F&& f) {
  try {
    f();
  } catch (const MeshError& e) {
    return e.what();
  } catch (const std::exception& e) {
    return std::string("WRONG EXCEPTION TYPE: ") + e.what();
  }
  return "NO EXCEPTION";
}

TEST_F(MeshFiles, ErrorsAreMeshErrorsWithAClearMessage) {
  // Empty.
  std::string msg = mesh_error_of([] { load_mesh_bytes("", "obj", 1.0); });
  EXPECT_NE(msg.find("empty"), std::string::npos) << msg;

  // Truncated binary STL and GLB: the first half of the file.
  for (const auto& [name, fmt] : {std::pair{"cube.stl", "stl"}, std::pair{"cube.glb", "glb"}}) {
    const std::string bytes = read_file_bytes(path(name));
    ASSERT_GT(bytes.size(), 100u);
    msg = mesh_error_of([&, fmt = fmt] { load_mesh_bytes(bytes.substr(0, bytes.size() / 2), fmt, 1.0); });
    EXPECT_EQ(msg.find("WRONG"), std::string::npos) << msg;
    EXPECT_EQ(msg.find("NO EXCEPTION"), std::string::npos) << name;
    EXPECT_NE(msg.find(fmt), std::string::npos) << msg;  // says which format it tried
    // The same through a file: the path is named.
    const std::string half = path(std::string("half_") + name);
    std::ofstream(half, std::ios::binary) << bytes.substr(0, bytes.size() / 2);
    msg = mesh_error_of([&] { load_mesh_file(half, 1.0); });
    EXPECT_NE(msg.find(half), std::string::npos) << msg;
  }

  // Garbage bytes, in every format.
  std::mt19937_64 rng(17);
  std::string garbage(4096, '\0');
  for (char& c : garbage) c = static_cast<char>(rng() & 0xFF);
  for (const std::string fmt : {"obj", "stl", "ply", "glb", "gltf"}) {
    msg = mesh_error_of([&] { load_mesh_bytes(garbage, fmt, 1.0); });
    EXPECT_EQ(msg.find("WRONG"), std::string::npos) << fmt << ": " << msg;
    EXPECT_EQ(msg.find("NO EXCEPTION"), std::string::npos) << fmt;
    EXPECT_FALSE(msg.empty());
  }
  // Text that is a valid OBJ without any face.
  msg = mesh_error_of([] { load_mesh_bytes("v 0 0 0\nv 1 0 0\nv 0 1 0\n", "obj", 1.0); });
  EXPECT_TRUE(msg.find("no triangles") != std::string::npos || msg.find("cannot parse") != std::string::npos)
      << msg;

  // Oversize: bytes and triangles.
  const std::string cube = read_file_bytes(path("cube.obj"));
  MeshLimits tiny_bytes;
  tiny_bytes.max_bytes = 64;
  msg = mesh_error_of([&] { load_mesh_bytes(cube, "obj", 1.0, tiny_bytes); });
  EXPECT_NE(msg.find("limit"), std::string::npos) << msg;
  EXPECT_NE(msg.find("64"), std::string::npos) << msg;
  MeshLimits tiny_tris;
  tiny_tris.max_triangles = 11;
  msg = mesh_error_of([&] { load_mesh_bytes(cube, "obj", 1.0, tiny_tris); });
  EXPECT_NE(msg.find("12 triangles"), std::string::npos) << msg;
  msg = mesh_error_of([&] { load_mesh_file(path("cube.stl"), 1.0, tiny_tris); });
  EXPECT_NE(msg.find("cube.stl"), std::string::npos) << msg;
  MeshLimits exact;
  exact.max_triangles = 12;
  exact.max_bytes = cube.size();
  EXPECT_EQ(load_mesh_bytes(cube, "obj", 1.0, exact).triangles.size(), 12u);  // limits are inclusive

  // Missing file: names the path.
  const std::string missing = path("does_not_exist.obj");
  msg = mesh_error_of([&] { load_mesh_file(missing, 1.0); });
  EXPECT_NE(msg.find(missing), std::string::npos) << msg;
  msg = mesh_error_of([&] { read_file_bytes(missing); });
  EXPECT_NE(msg.find(missing), std::string::npos) << msg;
}

TEST_F(MeshFiles, CacheSharesByContent) {
  // The same bytes under two different names.
  fs::copy_file(path("cube.stl"), path("copy_of_cube.stl"), fs::copy_options::overwrite_existing);
  MeshCache cache;
  const auto a = cache.from_file(path("cube.stl"), 1.0);
  const auto b = cache.from_file(path("copy_of_cube.stl"), 1.0);
  EXPECT_EQ(a.get(), b.get());
  EXPECT_EQ(cache.size(), 1u);
  EXPECT_EQ(cache.from_bytes(read_file_bytes(path("cube.stl")), "stl", 1.0).get(), a.get());
  // A different scale is a different mesh, with the scaled bounds...
  const auto c = cache.from_file(path("cube.stl"), 2.0);
  EXPECT_NE(c.get(), a.get());
  expect_cube(*c, 2.0, "cached x2");
  // ...however close the scale.
  const auto d = cache.from_file(path("cube.stl"), 1.0 + 1e-9);
  EXPECT_NE(d.get(), a.get());
  const auto e = cache.from_file(path("cube.stl"), 0.0254);
  const auto f = cache.from_file(path("cube.stl"), 0.0254000001);
  EXPECT_NE(e.get(), f.get());
  // Different bytes (another format of the same cube) are a different mesh.
  const auto g = cache.from_file(path("cube.obj"), 1.0);
  EXPECT_NE(g.get(), a.get());
  EXPECT_EQ(cache.size(), 6u);
  // Errors propagate and are not cached.
  EXPECT_THROW(cache.from_bytes("", "obj", 1.0), MeshError);
  EXPECT_THROW(cache.from_file(path("nope.obj"), 1.0), MeshError);
  EXPECT_EQ(cache.size(), 6u);
}

TEST(MeshHash, ContentHashIsFnv1a64) {
  EXPECT_EQ(content_hash(""), "cbf29ce484222325");  // FNV-1a 64 offset basis
  EXPECT_EQ(content_hash("a"), "af63dc4c8601ec8c");  // published FNV-1a 64 test vector
  EXPECT_EQ(content_hash("foobar"), "85944171f73967e8");
  EXPECT_NE(content_hash("ab"), content_hash("ba"));
}

// ---- committed assets ----------------------------------------------------------------------------

size_t count_obj_faces(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  size_t n = 0;
  while (std::getline(in, line)) n += line.rfind("f ", 0) == 0;
  return n;
}

TEST(MeshAssets, EveryCommittedObjLoadsWithTheManifestBounds) {
  const fs::path root(SPACEVLA_ASSETS_DIR);
  std::ifstream manifest_in(root / "objects.json");
  ASSERT_TRUE(manifest_in) << root / "objects.json";
  const nlohmann::json manifest = nlohmann::json::parse(manifest_in);
  std::set<std::string> seen;
  for (const auto& entry : fs::directory_iterator(root / "meshes")) {
    if (entry.path().extension() != ".obj") continue;
    const std::string name = entry.path().stem().string();
    SCOPED_TRACE(name);
    const TriMesh m = load_mesh_file(entry.path().string(), 1.0);
    ASSERT_FALSE(m.vertices.empty());
    EXPECT_EQ(m.triangles.size(), count_obj_faces(entry.path().string()));
    const Eigen::Vector3f size = m.bounds.sizes();
    EXPECT_GT(size.minCoeff(), 0.01f);
    EXPECT_LT(size.maxCoeff(), 2.0f);  // metres, not millimetres
    ASSERT_TRUE(manifest["objects"].contains(name)) << "no manifest entry";
    const auto& bb = manifest["objects"][name]["bounding_box"];
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(m.bounds.min()[k], bb["min"][k].get<double>(), 1e-6) << "axis " << k;
      EXPECT_NEAR(m.bounds.max()[k], bb["max"][k].get<double>(), 1e-6) << "axis " << k;
    }
    seen.insert(name);
  }
  for (const char* required : {"mug", "pot", "thermos", "saucepan", "table"}) EXPECT_TRUE(seen.count(required)) << required;

  // The mug: about 8 cm across (body diameter), about 9.5 cm tall.
  const TriMesh mug = load_mesh_file((root / "meshes" / "mug.obj").string(), 1.0);
  EXPECT_NEAR(mug.bounds.sizes().y(), 0.08, 0.002);
  EXPECT_NEAR(mug.bounds.sizes().z(), 0.095, 0.002);
  EXPECT_NEAR(mug.bounds.min().z(), 0.0, 1e-6);  // rests on z = 0
  // Scaled to millimetres.
  const TriMesh mug_mm = load_mesh_file((root / "meshes" / "mug.obj").string(), 1000.0);
  EXPECT_NEAR(mug_mm.bounds.sizes().y(), 80.0, 2.0);
  EXPECT_EQ(mug_mm.triangles.size(), mug.triangles.size());
}

}  // namespace
// A few hundred hostile bytes must cost no more than reading them: every size a header declares is
// checked against the data before a parser allocates for it, and no mesh can make the loader open
// a file (an outside tester's 30-byte GLB claiming a 4 GB chunk took 30 s and 4.2 GB).
TEST(MeshHostile, DeclaredSizesBeyondTheDataAreRefusedBeforeParsing) {
  auto le32 = [](uint32_t v) {
    std::string b(4, '\0');
    for (int i = 0; i < 4; ++i) b[static_cast<size_t>(i)] = static_cast<char>((v >> (8 * i)) & 0xFF);
    return b;
  };
  struct Case {
    std::string name, format, bytes, needle;
  };
  std::vector<Case> cases = {
      {"GLB chunk claims 4 GB", "glb", "glTF" + le32(2) + le32(30) + le32(0xFFFFFFF0u) + le32(0x4E4F534Au) + "xx",
       "chunk 0 length declares 4294967280 bytes"},
      {"GLB header length lies", "glb", "glTF" + le32(2) + le32(1u << 30) + le32(4) + le32(0x4E4F534Au) + "{}  ",
       "header length declares 1073741824"},
      {"glTF buffer names a file", "gltf", R"({"asset":{"version":"2.0"},"buffers":[{"uri":"/etc/passwd","byteLength":10}]})",
       "buffers[0].uri: only embedded data: URIs"},
      {"glTF buffer names /dev/zero", "gltf", R"({"asset":{"version":"2.0"},"buffers":[{"uri":"/dev/zero","byteLength":10}]})",
       "data: URIs"},
      {"glTF accessor count huge", "gltf",
       R"({"asset":{"version":"2.0"},"accessors":[{"componentType":5126,"type":"VEC3","count":4000000000}]})",
       "accessors[0]"},
      {"glTF buffer byteLength huge", "gltf",
       R"({"asset":{"version":"2.0"},"buffers":[{"uri":"data:application/octet-stream;base64,AAAA","byteLength":4000000000}]})",
       "buffers[0].byteLength declares 4000000000"},
      {"PLY vertex count huge", "ply",
       "ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\nproperty float y\n"
       "property float z\nend_header\n\0\0\0\0",
       "PLY header declares 4000000000 elements"},
      {"binary STL triangle count huge", "stl", std::string(80, 'x') + le32(0xFFFFFFFFu) + std::string(50, '\0'),
       "triangle count 4294967295"},
      {"OFF counts huge", "off", "OFF\n999999999 999999999 0\n0 0 0\n", "OFF header declares 999999999"},
  };
  cases[0].bytes.resize(30);
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    const std::string msg = mesh_error_of([&] { load_mesh_bytes(c.bytes, c.format, 1.0); });
    EXPECT_NE(msg.find(c.needle), std::string::npos) << msg;
    EXPECT_NE(msg.find("'" + c.format + "'"), std::string::npos) << "names the format: " << msg;
  }
}

TEST(MeshHostile, AMeshNeverMakesTheLoaderOpenAFile) {
  // An OBJ whose material library is /dev/zero (endless) or a FIFO (blocks forever): the geometry
  // loads, the named files are never opened.
  const std::string fifo = (fs::temp_directory_path() / ("spacevla_mesh_fifo_" + std::to_string(::getpid()))).string();
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  for (const std::string& lib : {std::string("/dev/zero"), fifo}) {
    SCOPED_TRACE(lib);
    const std::string obj = "mtllib " + lib + "\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl m\nf 1 2 3\n";
    const TriMesh mesh = load_mesh_bytes(obj, "obj", 1.0);
    EXPECT_EQ(mesh.triangles.size(), 1u);
  }
  ::unlink(fifo.c_str());
}

}  // namespace spacevla::projection
