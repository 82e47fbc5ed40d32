// What stands between untrusted mesh bytes and assimp (mesh.cpp): an IOSystem that serves the
// upload and nothing else, and header checks that refuse sizes the bytes cannot back before any
// parser allocates for them. Internal to projection.
#pragma once

#include <assimp/IOSystem.hpp>

#include <string>

namespace spacevla::projection::detail {

// Serves exactly one in-memory file, `name`. Every other path (an OBJ's mtllib, a glTF's external
// buffer or image URI, /dev/zero, a FIFO) does not exist: a mesh never makes the server read a file.
class SingleBufferIOSystem : public Assimp::IOSystem {
 public:
  SingleBufferIOSystem(std::string name, const std::string& bytes) : name_(std::move(name)), bytes_(bytes) {}
  bool Exists(const char* path) const override;
  char getOsSeparator() const override { return '/'; }
  Assimp::IOStream* Open(const char* path, const char* mode = "rb") override;
  void Close(Assimp::IOStream* stream) override;

 private:
  bool is_ours(const char* path) const;
  std::string name_;
  const std::string& bytes_;
};

// Empty when the sizes and counts that `bytes` declares for `format` fit in `bytes` itself (GLB
// chunk lengths, glTF buffer and accessor sizes, PLY and OFF element counts, binary STL triangle
// count); otherwise a message naming the header field and both sizes. Also refuses glTF URIs that
// are not embedded data: URIs.
std::string check_declared_sizes(const std::string& bytes, const std::string& format);

}  // namespace spacevla::projection::detail
