#include "spacevla/policy/json_numpy.hpp"

#include <openssl/evp.h>

#include <cstdint>
#include <cstring>

namespace spacevla::policy {

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "json_numpy decoding assumes a little-endian host");

std::string base64_encode(const void* data, std::size_t size) {
  std::string out(4 * ((size + 2) / 3), '\0');
  const int n = EVP_EncodeBlock(reinterpret_cast<unsigned char*>(out.data()), static_cast<const unsigned char*>(data),
                                static_cast<int>(size));
  out.resize(static_cast<std::size_t>(n));
  return out;
}

std::string base64_decode(const std::string& text) {
  if (text.size() % 4 != 0) throw std::invalid_argument("base64 length " + std::to_string(text.size()) + " is not a multiple of 4");
  std::string out(3 * (text.size() / 4), '\0');
  const int n = EVP_DecodeBlock(reinterpret_cast<unsigned char*>(out.data()),
                                reinterpret_cast<const unsigned char*>(text.data()), static_cast<int>(text.size()));
  if (n < 0) throw std::invalid_argument("not base64");
  // EVP_DecodeBlock counts the padding as zero bytes: drop them.
  std::size_t size = static_cast<std::size_t>(n);
  if (!text.empty() && text.back() == '=') --size;
  if (text.size() >= 2 && text[text.size() - 2] == '=') --size;
  out.resize(size);
  return out;
}

nlohmann::json json_numpy_from_rgb(const cv::Mat3b& rgb) {
  const cv::Mat3b c = rgb.isContinuous() ? rgb : rgb.clone();
  return {{"__numpy__", base64_encode(c.data, c.total() * 3)},
          {"dtype", "|u1"},
          {"shape", {c.rows, c.cols, 3}}};
}

namespace {
template <typename T>
void append_values(const std::string& bytes, std::vector<double>& out) {
  const std::size_t n = bytes.size() / sizeof(T);
  out.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    T v;
    std::memcpy(&v, bytes.data() + i * sizeof(T), sizeof(T));
    out.push_back(static_cast<double>(v));
  }
}
}  // namespace

JsonNumpyArray json_numpy_decode(const nlohmann::json& value) {
  if (!value.is_object()) throw std::invalid_argument(std::string("is ") + value.type_name() + ", not a json_numpy object");
  const auto data = value.find("__numpy__");
  if (data == value.end() || !data->is_string()) throw std::invalid_argument("\"__numpy__\": missing or not a string");
  const auto dtype = value.find("dtype");
  if (dtype == value.end() || !dtype->is_string()) throw std::invalid_argument("\"dtype\": missing or not a string");
  const auto shape = value.find("shape");
  if (shape == value.end() || !shape->is_array()) throw std::invalid_argument("\"shape\": missing or not an array");
  JsonNumpyArray out;
  std::size_t count = 1;
  for (const auto& d : *shape) {
    if (!d.is_number_integer() || d.get<long long>() < 0) throw std::invalid_argument("\"shape\": " + shape->dump() + " is not a list of sizes");
    out.shape.push_back(d.get<std::size_t>());
    count *= out.shape.back();
  }
  const std::string type = dtype->get<std::string>();
  std::size_t item = 0;
  if (type == "|u1") item = 1;
  else if (type == "<f4" || type == "<i4") item = 4;
  else if (type == "<f8" || type == "<i8") item = 8;
  else throw std::invalid_argument("\"dtype\": '" + type + "' is not one of |u1 <f4 <f8 <i4 <i8");
  std::string bytes;
  try {
    bytes = base64_decode(data->get<std::string>());
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(std::string("\"__numpy__\": ") + e.what());
  }
  if (bytes.size() != count * item)
    throw std::invalid_argument("\"__numpy__\": " + std::to_string(bytes.size()) + " bytes, expected " +
                                std::to_string(count * item) + " for shape " + shape->dump() + " of " + type);
  if (type == "|u1") append_values<std::uint8_t>(bytes, out.values);
  else if (type == "<f4") append_values<float>(bytes, out.values);
  else if (type == "<f8") append_values<double>(bytes, out.values);
  else if (type == "<i4") append_values<std::int32_t>(bytes, out.values);
  else append_values<std::int64_t>(bytes, out.values);
  return out;
}

}  // namespace spacevla::policy
