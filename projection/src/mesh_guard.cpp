#include "mesh_guard.hpp"

#include <assimp/MemoryIOWrapper.h>

#include <cstdint>
#include <cstring>
#include <nlohmann/json.hpp>
#include <sstream>

namespace spacevla::projection::detail {

bool SingleBufferIOSystem::is_ours(const char* path) const {
  if (path == nullptr) return false;
  // Importers may prefix the directory they were given ("./name", "/name").
  const std::string p(path);
  const size_t slash = p.find_last_of("/\\");
  return (slash == std::string::npos ? p : p.substr(slash + 1)) == name_;
}

bool SingleBufferIOSystem::Exists(const char* path) const { return is_ours(path); }

Assimp::IOStream* SingleBufferIOSystem::Open(const char* path, const char* mode) {
  if (!is_ours(path) || (mode != nullptr && std::strchr(mode, 'w') != nullptr)) return nullptr;
  return new Assimp::MemoryIOStream(reinterpret_cast<const uint8_t*>(bytes_.data()), bytes_.size(), false);
}

void SingleBufferIOSystem::Close(Assimp::IOStream* stream) { delete stream; }

namespace {

uint32_t le32(const std::string& b, size_t at) {
  const auto* p = reinterpret_cast<const unsigned char*>(b.data()) + at;
  return uint32_t{p[0]} | (uint32_t{p[1]} << 8) | (uint32_t{p[2]} << 16) | (uint32_t{p[3]} << 24);
}

std::string too_big(const std::string& what, uint64_t declared, uint64_t available) {
  std::ostringstream msg;
  msg << what << " declares " << declared << " bytes but the data holds only " << available;
  return msg.str();
}

// Bytes one element of a glTF accessor takes: component size x component count.
uint64_t accessor_element_bytes(const nlohmann::json& accessor) {
  uint64_t component = 4;
  switch (accessor.value("componentType", 5126)) {
    case 5120: case 5121: component = 1; break;  // (unsigned) byte
    case 5122: case 5123: component = 2; break;  // (unsigned) short
    default: component = 4;                        // unsigned int, float
  }
  const std::string type = accessor.value("type", std::string("SCALAR"));
  uint64_t count = 1;
  if (type == "VEC2") count = 2;
  if (type == "VEC3") count = 3;
  if (type == "VEC4" || type == "MAT2") count = 4;
  if (type == "MAT3") count = 9;
  if (type == "MAT4") count = 16;
  return component * count;
}

// glTF JSON (a .gltf file, or a GLB's JSON chunk): no external URIs, and no buffer, buffer view or
// accessor larger than the data behind it can be (`data_bytes`: the whole upload).
std::string check_gltf_json(const std::string& json_text, uint64_t data_bytes) {
  const nlohmann::json doc = nlohmann::json::parse(json_text, nullptr, /*allow_exceptions=*/false);
  if (doc.is_discarded() || !doc.is_object()) return "glTF JSON does not parse";
  for (const char* list : {"buffers", "images"}) {
    if (!doc.contains(list) || !doc[list].is_array()) continue;
    for (size_t i = 0; i < doc[list].size(); ++i) {
      const nlohmann::json& item = doc[list][i];
      if (!item.is_object()) return std::string("glTF ") + list + "[" + std::to_string(i) + "] is not an object";
      if (item.contains("uri")) {
        const std::string uri = item["uri"].is_string() ? item["uri"].get<std::string>() : "";
        if (uri.rfind("data:", 0) != 0) {
          return std::string("glTF ") + list + "[" + std::to_string(i) +
                 "].uri: only embedded data: URIs are accepted (an upload may not name files)";
        }
      }
      if (std::string(list) == "buffers") {
        const uint64_t length = item.value("byteLength", uint64_t{0});
        if (length > data_bytes) {
          return too_big("glTF buffers[" + std::to_string(i) + "].byteLength", length, data_bytes);
        }
      }
    }
  }
  if (doc.contains("bufferViews") && doc["bufferViews"].is_array()) {
    for (size_t i = 0; i < doc["bufferViews"].size(); ++i) {
      const nlohmann::json& view = doc["bufferViews"][i];
      if (!view.is_object()) continue;
      const uint64_t length = view.value("byteLength", uint64_t{0});
      if (length > data_bytes) {
        return too_big("glTF bufferViews[" + std::to_string(i) + "].byteLength", length, data_bytes);
      }
    }
  }
  if (doc.contains("accessors") && doc["accessors"].is_array()) {
    for (size_t i = 0; i < doc["accessors"].size(); ++i) {
      const nlohmann::json& accessor = doc["accessors"][i];
      if (!accessor.is_object()) continue;
      const uint64_t count = accessor.value("count", uint64_t{0});
      // Saturating: a count near 2^64 must not wrap to something small.
      const uint64_t element = accessor_element_bytes(accessor);
      const uint64_t bytes = count > data_bytes ? UINT64_MAX : count * element;
      if (bytes > data_bytes) {
        return too_big("glTF accessors[" + std::to_string(i) + "] (count x element size)", bytes, data_bytes);
      }
    }
  }
  return {};
}

std::string check_glb(const std::string& b) {
  if (b.size() < 20) {
    return "GLB is " + std::to_string(b.size()) + " bytes, shorter than its 12-byte header and first chunk header";
  }
  if (b.compare(0, 4, "glTF") != 0) return "GLB does not start with the magic 'glTF'";
  if (le32(b, 4) != 2) return "GLB version " + std::to_string(le32(b, 4)) + " is not 2";
  if (le32(b, 8) != b.size()) return too_big("GLB header length", le32(b, 8), b.size());
  size_t at = 12;
  int chunk = 0;
  while (at + 8 <= b.size()) {
    const uint64_t length = le32(b, at), type = le32(b, at + 4);
    if (length > b.size() - at - 8) {
      return too_big("GLB chunk " + std::to_string(chunk) + " length", length, b.size() - at - 8);
    }
    if (chunk == 0) {
      if (type != 0x4E4F534Au) return "GLB's first chunk is not JSON";
      if (std::string err = check_gltf_json(b.substr(at + 8, length), b.size()); !err.empty()) return err;
    }
    at += 8 + length;
    ++chunk;
  }
  if (at != b.size()) return "GLB has " + std::to_string(b.size() - at) + " trailing bytes after its last chunk";
  return {};
}

// PLY and OFF declare element counts in a text header: each element takes at least one byte.
std::string check_counts(const std::string& header_name, const std::vector<uint64_t>& counts, uint64_t available) {
  for (uint64_t n : counts) {
    if (n > available) {
      std::ostringstream msg;
      msg << header_name << " declares " << n << " elements but the data holds only " << available << " bytes";
      return msg.str();
    }
  }
  return {};
}

std::string check_ply(const std::string& b) {
  const size_t end = b.find("end_header");
  if (end == std::string::npos) return "PLY has no end_header";
  std::istringstream header(b.substr(0, end));
  std::string line;
  std::vector<uint64_t> counts;
  while (std::getline(header, line)) {
    std::istringstream words(line);
    std::string keyword, name;
    if (words >> keyword && keyword == "element") {
      long double count = -1;
      if (!(words >> name >> count) || count < 0) {
        return "PLY header line '" + line.substr(0, 80) + "' is not 'element <name> <count>'";
      }
      counts.push_back(count > 1e19L ? UINT64_MAX : static_cast<uint64_t>(count));
    }
  }
  return check_counts("PLY header", counts, b.size() - end);
}

std::string check_off(const std::string& b) {
  std::istringstream in(b.substr(0, 4096));
  std::string magic;
  in >> magic;
  if (magic.find("OFF") == std::string::npos) return {};  // let the parser say what is wrong
  long double nv = 0, nf = 0;
  if (!(in >> nv >> nf) || nv < 0 || nf < 0) return "OFF header does not give vertex and face counts";
  return check_counts(
      "OFF header", {static_cast<uint64_t>(std::min(nv, 1e19L)), static_cast<uint64_t>(std::min(nf, 1e19L))}, b.size());
}

std::string check_stl(const std::string& b) {
  if (b.size() >= 5 && b.compare(0, 5, "solid") == 0) return {};  // ASCII: its size is its content
  if (b.size() < 84) return "binary STL is " + std::to_string(b.size()) + " bytes, shorter than its 84-byte header";
  const uint64_t triangles = le32(b, 80);
  const uint64_t needed = 84 + 50 * triangles;
  if (needed > b.size()) {
    return too_big("binary STL triangle count " + std::to_string(triangles) + " (50 bytes each)", needed, b.size());
  }
  return {};
}

}  // namespace

std::string check_declared_sizes(const std::string& bytes, const std::string& format) {
  if (format == "glb") return check_glb(bytes);
  if (format == "gltf") return check_gltf_json(bytes, bytes.size());
  if (format == "ply") return check_ply(bytes);
  if (format == "off") return check_off(bytes);
  if (format == "stl") return check_stl(bytes);
  return {};
}

}  // namespace spacevla::projection::detail
