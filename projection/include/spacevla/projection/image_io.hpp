// The one place where RGB frames meet OpenCV's BGR file codecs.
#pragma once

#include <opencv2/core.hpp>
#include <memory>
#include <string>
#include <vector>

namespace cv {
class VideoWriter;
}

namespace spacevla::projection {

// Throw std::runtime_error naming the path / problem.
void write_png_rgb(const std::string& path, const cv::Mat3b& rgb);
std::string encode_png_rgb(const cv::Mat3b& rgb);
std::string encode_png_gray(const cv::Mat1b& gray);
// Width x height from a PNG's signature and IHDR chunk, read without decoding: callers check sizes
// against their limits before paying for a decode. Throws std::runtime_error when `bytes` is no PNG.
cv::Size png_size(const std::string& bytes);
// Decodes PNG data only (the signature is checked first: other formats imdecode knows are refused).
cv::Mat3b decode_png_rgb(const std::string& bytes);
cv::Mat3b read_png_rgb(const std::string& path);  // any format imread knows, as RGB

// Depth frames on disk: 16-bit grey PNG in millimetres along the optical axis (the TUM RGB-D habit,
// at 1 mm per count instead of 0.2), 0 = no surface / unknown. Writing rounds to the millimetre;
// +inf, NaN, <= 0 and anything past 65.534 m are stored as 0. Reading returns metres with 0 where the
// file holds 0 (PolicyInput::depth_m's convention); a file that is not a 16-bit single-channel PNG is
// a std::runtime_error naming the path.
void write_png_depth_mm(const std::string& path, const cv::Mat1f& depth_m);
cv::Mat1f read_png_depth_m(const std::string& path);

// A grid of equally sized RGB tiles, `columns` wide, with a `gap_px` dark border.
cv::Mat3b contact_sheet(const std::vector<cv::Mat3b>& tiles, int columns, int gap_px = 4);

// RGB frames into a video file through OpenCV's VideoWriter (which takes BGR). The default codec,
// Motion-JPEG in AVI ("MJPG", file name *.avi), is OpenCV's own built-in writer: it needs no FFmpeg or
// GStreamer, so it works wherever OpenCV does. Every frame must have the size given here.
class VideoWriterRgb {
 public:
  // Throws std::runtime_error (naming the path) when the file cannot be opened for this codec.
  VideoWriterRgb(const std::string& path, int width, int height, double fps, const std::string& fourcc = "MJPG");
  ~VideoWriterRgb();  // closes the file
  VideoWriterRgb(const VideoWriterRgb&) = delete;
  VideoWriterRgb& operator=(const VideoWriterRgb&) = delete;

  // Throws std::invalid_argument for a frame of another size, std::logic_error after close().
  void write(const cv::Mat3b& rgb);
  // Finishes the file (writes the index); safe to call twice.
  void close();
  int frames_written() const { return frames_; }
  const std::string& path() const { return path_; }

 private:
  std::unique_ptr<cv::VideoWriter> writer_;
  std::string path_;
  cv::Size size_;
  int frames_ = 0;
  cv::Mat bgr_;  // reused conversion buffer
};

}  // namespace spacevla::projection
