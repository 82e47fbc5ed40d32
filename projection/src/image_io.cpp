#include "spacevla/projection/image_io.hpp"

#include <cstring>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <stdexcept>

namespace spacevla::projection {

std::string encode_png_rgb(const cv::Mat3b& rgb) {
  if (rgb.empty()) throw std::runtime_error("cannot encode an empty image as PNG");
  cv::Mat bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  std::vector<uint8_t> buf;
  if (!cv::imencode(".png", bgr, buf)) throw std::runtime_error("PNG encoding failed");
  return std::string(buf.begin(), buf.end());
}

std::string encode_png_gray(const cv::Mat1b& gray) {
  if (gray.empty()) throw std::runtime_error("cannot encode an empty image as PNG");
  std::vector<uint8_t> buf;
  if (!cv::imencode(".png", gray, buf)) throw std::runtime_error("PNG encoding failed");
  return std::string(buf.begin(), buf.end());
}

void write_png_rgb(const std::string& path, const cv::Mat3b& rgb) {
  if (rgb.empty()) throw std::runtime_error("cannot write an empty image to '" + path + "'");
  cv::Mat bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  bool ok = false;
  try {
    ok = cv::imwrite(path, bgr);
  } catch (const cv::Exception& e) {  // e.g. no encoder for the path's extension
    throw std::runtime_error("cannot write PNG '" + path + "': " + e.what());
  }
  if (!ok) throw std::runtime_error("cannot write PNG '" + path + "'");
}

void write_png_depth_mm(const std::string& path, const cv::Mat1f& depth_m) {
  if (depth_m.empty()) throw std::runtime_error("cannot write an empty depth image to '" + path + "'");
  cv::Mat_<uint16_t> mm(depth_m.size());
  for (int r = 0; r < depth_m.rows; ++r) {
    const float* in = depth_m.ptr<float>(r);
    uint16_t* out = mm.ptr<uint16_t>(r);
    for (int c = 0; c < depth_m.cols; ++c) {
      const float d = in[c];
      // !(d > 0) also catches NaN; past 65.534 m a count would wrap.
      out[c] = (!(d > 0.0f) || !(d < 65.5345f)) ? uint16_t{0} : static_cast<uint16_t>(d * 1000.0f + 0.5f);
    }
  }
  bool ok = false;
  try {
    ok = cv::imwrite(path, mm);
  } catch (const cv::Exception& e) {
    throw std::runtime_error("cannot write depth PNG '" + path + "': " + e.what());
  }
  if (!ok) throw std::runtime_error("cannot write depth PNG '" + path + "'");
}

cv::Mat1f read_png_depth_m(const std::string& path) {
  const cv::Mat raw = cv::imread(path, cv::IMREAD_UNCHANGED);
  if (raw.empty()) throw std::runtime_error("cannot read depth PNG '" + path + "' (missing or not an image)");
  if (raw.type() != CV_16UC1)
    throw std::runtime_error("depth PNG '" + path + "' is not 16-bit single-channel (millimetres)");
  cv::Mat1f metres;
  raw.convertTo(metres, CV_32F, 1e-3);
  return metres;
}

cv::Size png_size(const std::string& bytes) {
  if (bytes.empty()) throw std::runtime_error("PNG data is empty");
  // 8-byte signature, then the IHDR chunk: length (4), "IHDR", width (4, big-endian), height (4).
  static const unsigned char kSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  if (bytes.size() < 24 || std::memcmp(bytes.data(), kSignature, 8) != 0 || bytes.compare(12, 4, "IHDR") != 0) {
    throw std::runtime_error("data is not a PNG image (no PNG signature and IHDR header)");
  }
  auto be32 = [&](size_t at) {
    const auto* b = reinterpret_cast<const unsigned char*>(bytes.data()) + at;
    return (uint32_t{b[0]} << 24) | (uint32_t{b[1]} << 16) | (uint32_t{b[2]} << 8) | uint32_t{b[3]};
  };
  const uint32_t width = be32(16), height = be32(20);
  // The PNG specification limits both to 2^31 - 1; zero is invalid.
  if (width == 0 || height == 0 || width > 0x7FFFFFFFu || height > 0x7FFFFFFFu) {
    throw std::runtime_error("PNG header declares an invalid size " + std::to_string(width) + "x" + std::to_string(height));
  }
  return {static_cast<int>(width), static_cast<int>(height)};
}

cv::Mat3b decode_png_rgb(const std::string& bytes) {
  png_size(bytes);  // refuses non-PNG data before imdecode sees it
  const cv::Mat raw(1, static_cast<int>(bytes.size()), CV_8UC1, const_cast<char*>(bytes.data()));
  cv::Mat bgr;
  try {
    bgr = cv::imdecode(raw, cv::IMREAD_COLOR);
  } catch (const cv::Exception& e) {
    throw std::runtime_error(std::string("data is not a decodable PNG image: ") + e.what());
  }
  if (bgr.empty()) throw std::runtime_error("data is not a decodable PNG image");
  cv::Mat3b rgb;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  return rgb;
}

cv::Mat3b read_png_rgb(const std::string& path) {
  cv::Mat bgr;
  try {
    bgr = cv::imread(path, cv::IMREAD_COLOR);
  } catch (const cv::Exception& e) {
    throw std::runtime_error("cannot read image '" + path + "': " + e.what());
  }
  if (bgr.empty()) throw std::runtime_error("cannot read image '" + path + "' (missing or not an image)");
  cv::Mat3b rgb;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  return rgb;
}

cv::Mat3b contact_sheet(const std::vector<cv::Mat3b>& tiles, int columns, int gap_px) {
  if (tiles.empty()) return {};
  const int w = tiles[0].cols, h = tiles[0].rows;
  const int rows = (static_cast<int>(tiles.size()) + columns - 1) / columns;
  cv::Mat3b sheet(gap_px + rows * (h + gap_px), gap_px + columns * (w + gap_px), cv::Vec3b(24, 24, 24));
  for (size_t i = 0; i < tiles.size(); ++i) {
    const int r = static_cast<int>(i) / columns, c = static_cast<int>(i) % columns;
    tiles[i].copyTo(sheet(cv::Rect(gap_px + c * (w + gap_px), gap_px + r * (h + gap_px), w, h)));
  }
  return sheet;
}

VideoWriterRgb::VideoWriterRgb(const std::string& path, int width, int height, double fps, const std::string& fourcc)
    : writer_(std::make_unique<cv::VideoWriter>()), path_(path), size_(width, height) {
  if (width <= 0 || height <= 0) throw std::invalid_argument("video '" + path + "': bad frame size");
  if (!(fps > 0)) throw std::invalid_argument("video '" + path + "': fps must be positive");
  if (fourcc.size() != 4) throw std::invalid_argument("video '" + path + "': fourcc must be 4 characters");
  bool ok = false;
  try {
    ok = writer_->open(path, cv::VideoWriter::fourcc(fourcc[0], fourcc[1], fourcc[2], fourcc[3]), fps, size_, true);
  } catch (const cv::Exception& e) {
    throw std::runtime_error("cannot open video '" + path + "' (" + fourcc + "): " + e.what());
  }
  if (!ok || !writer_->isOpened()) {
    throw std::runtime_error("cannot open video '" + path + "' for writing with codec " + fourcc);
  }
}

VideoWriterRgb::~VideoWriterRgb() {
  try {
    close();
  } catch (...) {  // a destructor must not throw; close() explicitly to see errors
  }
}

void VideoWriterRgb::write(const cv::Mat3b& rgb) {
  if (!writer_) throw std::logic_error("video '" + path_ + "': write after close");
  if (rgb.size() != size_) {
    throw std::invalid_argument("video '" + path_ + "': frame is " + std::to_string(rgb.cols) + "x" +
                                std::to_string(rgb.rows) + ", expected " + std::to_string(size_.width) + "x" +
                                std::to_string(size_.height));
  }
  cv::cvtColor(rgb, bgr_, cv::COLOR_RGB2BGR);
  writer_->write(bgr_);
  ++frames_;
}

void VideoWriterRgb::close() {
  if (!writer_) return;
  writer_->release();
  writer_.reset();
}

}  // namespace spacevla::projection
