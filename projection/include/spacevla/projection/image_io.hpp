// The one place where RGB frames meet OpenCV's BGR file codecs.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace spacevla::projection {

// Throw std::runtime_error naming the path / problem.
void write_png_rgb(const std::string& path, const cv::Mat3b& rgb);
std::string encode_png_rgb(const cv::Mat3b& rgb);
std::string encode_png_gray(const cv::Mat1b& gray);
cv::Mat3b decode_png_rgb(const std::string& bytes);

// A grid of equally sized RGB tiles, `columns` wide, with a `gap_px` dark border.
cv::Mat3b contact_sheet(const std::vector<cv::Mat3b>& tiles, int columns, int gap_px = 4);

}  // namespace spacevla::projection
