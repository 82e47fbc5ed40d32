#include "spacevla/projection/mesh.hpp"

#include <assimp/Importer.hpp>
#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <cmath>
#include <cstdio>

#include "mesh_guard.hpp"
#include <fstream>
#include <sstream>

namespace spacevla::projection {
namespace {

// Appends every mesh of `node` (and its children) to `out`, with the node transforms applied: a glTF
// file may place its meshes under scaled or rotated nodes.
void append_node(const aiScene& scene, const aiNode& node, const aiMatrix4x4& parent, float scale, TriMesh* out) {
  const aiMatrix4x4 T = parent * node.mTransformation;
  for (unsigned m = 0; m < node.mNumMeshes; ++m) {
    const aiMesh& mesh = *scene.mMeshes[node.mMeshes[m]];
    const uint32_t base = static_cast<uint32_t>(out->vertices.size());
    for (unsigned v = 0; v < mesh.mNumVertices; ++v) {
      const aiVector3D p = T * mesh.mVertices[v];
      out->vertices.emplace_back(p.x * scale, p.y * scale, p.z * scale);
    }
    for (unsigned f = 0; f < mesh.mNumFaces; ++f) {
      const aiFace& face = mesh.mFaces[f];
      if (face.mNumIndices != 3) continue;  // points and lines carry no surface
      out->triangles.emplace_back(base + face.mIndices[0], base + face.mIndices[1], base + face.mIndices[2]);
    }
  }
  for (unsigned c = 0; c < node.mNumChildren; ++c) append_node(scene, *node.mChildren[c], T, scale, out);
}

}  // namespace

TriMesh load_mesh_bytes(const std::string& bytes, const std::string& format, double scale, const MeshLimits& limits) {
  if (bytes.empty()) throw MeshError("mesh data is empty");
  if (bytes.size() > limits.max_bytes) {
    std::ostringstream msg;
    msg << "mesh data is " << bytes.size() << " bytes, over the limit of " << limits.max_bytes;
    throw MeshError(msg.str());
  }
  if (!(std::isfinite(scale) && scale > 0.0)) {
    std::ostringstream msg;
    msg << "mesh scale " << scale << " must be positive and finite";
    throw MeshError(msg.str());
  }
  if (std::string err = detail::check_declared_sizes(bytes, format); !err.empty()) {
    throw MeshError("mesh as '" + format + "': " + err);
  }
  Assimp::Importer importer;
  // The parser sees the upload and nothing else: no file a mesh names is ever opened. The importer
  // owns (and deletes) its IO system.
  const std::string name = "upload." + format;
  importer.SetIOHandler(new detail::SingleBufferIOSystem(name, bytes));
  // Drop normals, colours and UVs before parsing post-steps: we only need positions and triangles.
  importer.SetPropertyInteger(AI_CONFIG_PP_RVC_FLAGS, aiComponent_NORMALS | aiComponent_TEXCOORDS |
                                                         aiComponent_COLORS | aiComponent_MATERIALS);
  const unsigned flags = aiProcess_Triangulate | aiProcess_JoinIdenticalVertices | aiProcess_RemoveComponent |
                         aiProcess_SortByPType | aiProcess_FindDegenerates | aiProcess_ValidateDataStructure;
  const aiScene* scene = importer.ReadFile(name, flags);
  if (scene == nullptr || scene->mRootNode == nullptr) {
    throw MeshError("cannot parse mesh as '" + format + "': " + importer.GetErrorString());
  }
  TriMesh mesh;
  append_node(*scene, *scene->mRootNode, aiMatrix4x4(), static_cast<float>(scale), &mesh);
  if (mesh.triangles.empty()) throw MeshError("mesh as '" + format + "' has no triangles");
  if (mesh.triangles.size() > limits.max_triangles) {
    std::ostringstream msg;
    msg << "mesh has " << mesh.triangles.size() << " triangles, over the limit of " << limits.max_triangles;
    throw MeshError(msg.str());
  }
  mesh.bounds.setEmpty();
  for (const auto& v : mesh.vertices) {
    if (!v.allFinite()) throw MeshError("mesh has a non-finite vertex");
    mesh.bounds.extend(v);
  }
  return mesh;
}

std::string read_file_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw MeshError("cannot open '" + path + "'");
  std::ostringstream buf;
  buf << in.rdbuf();
  return buf.str();
}

TriMesh load_mesh_file(const std::string& path, double scale, const MeshLimits& limits) {
  const auto dot = path.find_last_of('.');
  const std::string ext = dot == std::string::npos ? "" : path.substr(dot + 1);
  try {
    return load_mesh_bytes(read_file_bytes(path), ext, scale, limits);
  } catch (const MeshError& e) {
    throw MeshError(path + ": " + e.what());
  }
}

std::string content_hash(const std::string& bytes) {
  uint64_t h = 14695981039346656037ull;  // FNV-1a 64 offset basis
  for (unsigned char c : bytes) {
    h ^= c;
    h *= 1099511628211ull;
  }
  char hex[17];
  std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(h));
  return hex;
}

std::shared_ptr<const TriMesh> MeshCache::from_bytes(const std::string& bytes, const std::string& format, double scale) {
  std::ostringstream key;
  key.precision(17);  // round-trip precision: distinct scales must not share a key
  key << content_hash(bytes) << ':' << bytes.size() << ':' << format << ':' << scale;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = meshes_.find(key.str());
    if (it != meshes_.end()) return it->second;
  }
  // Parse outside the lock: a large mesh must not stall other scenes.
  auto mesh = std::make_shared<const TriMesh>(load_mesh_bytes(bytes, format, scale, limits_));
  std::lock_guard<std::mutex> lock(mutex_);
  return meshes_.emplace(key.str(), std::move(mesh)).first->second;
}

std::shared_ptr<const TriMesh> MeshCache::from_file(const std::string& path, double scale) {
  const auto dot = path.find_last_of('.');
  const std::string ext = dot == std::string::npos ? "" : path.substr(dot + 1);
  try {
    return from_bytes(read_file_bytes(path), ext, scale);
  } catch (const MeshError& e) {
    throw MeshError(path + ": " + e.what());
  }
}

size_t MeshCache::size() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return meshes_.size();
}

}  // namespace spacevla::projection
