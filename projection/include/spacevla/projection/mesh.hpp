// Triangle meshes loaded through assimp (OBJ, STL, PLY, glTF/GLB and the rest assimp reads), scaled
// uniformly, and cached by file content so that a mesh shared by many objects is loaded once.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <string>
#include <vector>

namespace spacevla::projection {

struct TriMesh {
  std::vector<Eigen::Vector3f> vertices;  // object frame, metres (after scale)
  std::vector<Eigen::Matrix<uint32_t, 3, 1>> triangles;  // counter-clockwise seen from outside
  Eigen::AlignedBox3f bounds;             // of the vertices, object frame
};

// Thrown for unreadable, empty, truncated or oversize meshes; what() says which and why.
class MeshError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct MeshLimits {
  size_t max_bytes = 32u << 20;          // 32 MiB of file data
  size_t max_triangles = 2'000'000;
};

// `format` is the file extension without the dot ("obj", "stl", "ply", "gltf", "glb").
TriMesh load_mesh_bytes(const std::string& bytes, const std::string& format, double scale,
                        const MeshLimits& limits = {});
TriMesh load_mesh_file(const std::string& path, double scale, const MeshLimits& limits = {});

// Thread-safe. Keys are (content hash, size, format, scale): two files with the same bytes share one
// TriMesh, and a mesh is parsed once however many objects use it.
class MeshCache {
 public:
  std::shared_ptr<const TriMesh> from_bytes(const std::string& bytes, const std::string& format, double scale);
  std::shared_ptr<const TriMesh> from_file(const std::string& path, double scale);
  size_t size() const;
  const MeshLimits& limits() const { return limits_; }

 private:
  mutable std::mutex mutex_;
  MeshLimits limits_;
  std::map<std::string, std::shared_ptr<const TriMesh>> meshes_;
};

// Reads a whole file into memory; throws MeshError naming the path when it cannot.
std::string read_file_bytes(const std::string& path);
// 64-bit FNV-1a of the bytes, as 16 hex digits: stable across runs and machines.
std::string content_hash(const std::string& bytes);

}  // namespace spacevla::projection
