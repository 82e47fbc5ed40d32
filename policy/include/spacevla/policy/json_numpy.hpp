// The json_numpy encoding of numpy arrays that OpenVLA's vla-scripts/deploy.py speaks:
//   {"__numpy__": base64 of the array's C-order bytes, "dtype": numpy descr ("|u1", "<f4", "<f8"),
//    "shape": [d0, d1, ...]}
// (an empty shape is a scalar). Base64 is OpenSSL's (EVP_EncodeBlock / EVP_DecodeBlock).
#pragma once

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include <cstddef>
#include <stdexcept>
#include <string>
#include <vector>

namespace spacevla::policy {

std::string base64_encode(const void* data, std::size_t size);
// Throws std::invalid_argument for text that is not padded standard base64.
std::string base64_decode(const std::string& text);

// An H x W x 3 uint8 array ("|u1", shape [H, W, 3]) of an RGB8 image.
nlohmann::json json_numpy_from_rgb(const cv::Mat3b& rgb);

struct JsonNumpyArray {
  std::vector<std::size_t> shape;
  std::vector<double> values;  // C order
};
// Decodes "|u1", "<f4", "<f8", "<i4", "<i8" arrays; throws std::invalid_argument naming the field and
// what is wrong (not an object, no "__numpy__", a dtype it cannot read, a byte count that does not
// match the shape).
JsonNumpyArray json_numpy_decode(const nlohmann::json& value);

}  // namespace spacevla::policy
