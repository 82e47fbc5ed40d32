// Overlay compositing, the mask run-length code, PNG I/O (channel order) and the contact sheet.
#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <limits>
#include <random>
#include <unistd.h>

#include "spacevla/projection/image_io.hpp"
#include "spacevla/projection/overlay.hpp"
#include "spacevla/projection/preview.hpp"
#include "test_geometry.hpp"

namespace spacevla::projection {
namespace {

// An AnchorMask over `roi` whose on pixels are `full`'s non-zero pixels (which must lie in roi).
AnchorMask mask_from(const cv::Mat1b& full, const cv::Rect& roi) {
  AnchorMask m;
  m.roi = roi;
  m.storage.assign(static_cast<size_t>(roi.area()), 0);
  m.roi_mask = cv::Mat1b(roi.height, roi.width, m.storage.data());
  for (int v = 0; v < roi.height; ++v)
    for (int u = 0; u < roi.width; ++u) m.roi_mask(v, u) = full(roi.y + v, roi.x + u) ? 255 : 0;
  std::vector<cv::Point> on;
  if (cv::countNonZero(full) > 0) cv::findNonZero(full, on);
  m.pixel_count = static_cast<int>(on.size());
  m.bbox = on.empty() ? cv::Rect() : cv::boundingRect(on);
  return m;
}

// A random mask in a W x H image: random roi, random density, sometimes a blob.
AnchorMask random_mask(std::mt19937_64& rng, int W, int H, cv::Mat1b* full_out) {
  std::uniform_int_distribution<int> X(0, W - 1), Y(0, H - 1);
  const int x0 = X(rng), y0 = Y(rng);
  const int x1 = std::uniform_int_distribution<int>(x0, W - 1)(rng), y1 = std::uniform_int_distribution<int>(y0, H - 1)(rng);
  const cv::Rect roi(x0, y0, x1 - x0 + 1, y1 - y0 + 1);
  cv::Mat1b full(H, W, uint8_t{0});
  const double density = testing::uniform(rng, 0.0, 1.0);
  for (int v = roi.y; v < roi.y + roi.height; ++v)
    for (int u = roi.x; u < roi.x + roi.width; ++u) full(v, u) = testing::uniform(rng, 0, 1) < density ? 255 : 0;
  *full_out = full;
  return mask_from(full, roi);
}

cv::Mat3b random_image(std::mt19937_64& rng, int W, int H) {
  cv::Mat3b img(H, W);
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u)
      for (int k = 0; k < 3; ++k) img(v, u)[k] = static_cast<uint8_t>(rng() & 0xFF);
  return img;
}

// A 20x20 visible square beside a 20x20 hidden square (touching along u = 30), in a 64x40 image.
AnchorMask half_hidden_mask() {
  AnchorMask m;
  m.roi = cv::Rect(5, 5, 50, 30);
  m.storage.assign(static_cast<size_t>(m.roi.area()), kMaskOff);
  m.roi_mask = cv::Mat1b(m.roi.height, m.roi.width, m.storage.data());
  for (int v = 10; v < 30; ++v) {
    for (int u = 10; u < 30; ++u) m.roi_mask(v - 5, u - 5) = kMaskVisible;
    for (int u = 30; u < 50; ++u) m.roi_mask(v - 5, u - 5) = kMaskHidden;
  }
  m.pixel_count = m.hidden_pixel_count = 400;
  m.bbox = cv::Rect(10, 10, 20, 20);
  m.hidden_bbox = cv::Rect(30, 10, 20, 20);
  m.visible_fraction = 0.5;
  return m;
}

TEST(Overlay, HiddenPolicyGhostHideSolid) {
  const AnchorMask m = half_hidden_mask();
  const cv::Vec3b grey(100, 100, 100), green(0, 255, 0);
  const cv::Mat3b base(40, 64, grey);
  auto blended = [&](double a) {  // the 8-bit blend of grey and green at weight a
    const int ai = static_cast<int>(a * 256.0 + 0.5);
    cv::Vec3b out;
    for (int k = 0; k < 3; ++k) out[k] = static_cast<uint8_t>((grey[k] * (256 - ai) + green[k] * ai + 128) >> 8);
    return out;
  };
  const cv::Vec3b full = blended(0.5), faint = blended(0.5 * kGhostFill);
  for (HiddenPolicy policy : {HiddenPolicy::kGhost, HiddenPolicy::kHide, HiddenPolicy::kSolid}) {
    cv::Mat3b img = base.clone();
    composite(m, green, 0.5, policy, &img);
    int stripes = 0, fills = 0, outline_ok = 0;
    for (int v = 0; v < 40; ++v) {
      for (int u = 0; u < 64; ++u) {
        const cv::Vec3b px = img(v, u);
        if (m.on(u, v)) {
          ASSERT_EQ(px, full) << u << "," << v;  // the visible part never changes with the policy
        } else if (!m.hidden(u, v)) {
          ASSERT_EQ(px, grey) << u << "," << v;  // nothing outside the footprint
        } else if (policy == HiddenPolicy::kHide) {
          ASSERT_EQ(px, grey) << u << "," << v;
        } else if (policy == HiddenPolicy::kSolid) {
          ASSERT_EQ(px, full) << u << "," << v;
        } else {
          const bool outline = v == 10 || v == 29 || u == 49;  // u == 30 borders the visible part
          const bool stripe = (u + v) % kGhostHatchPeriod < kGhostHatchWidth;
          ASSERT_EQ(px, outline || stripe ? full : faint) << u << "," << v;
          stripes += !outline && stripe;
          fills += !outline && !stripe;
          outline_ok += outline;
        }
      }
    }
    if (policy == HiddenPolicy::kGhost) {
      EXPECT_GT(stripes, 100);
      EXPECT_GT(fills, 100);
      EXPECT_EQ(outline_ok, 20 + 20 + 18);
    }
  }
  // Only hidden pixels (the anchor entirely behind something): GHOST still draws them.
  AnchorMask hidden_only = half_hidden_mask();
  for (uint8_t& label : hidden_only.storage) label = label == kMaskVisible ? kMaskOff : label;
  hidden_only.pixel_count = 0;
  hidden_only.bbox = cv::Rect();
  cv::Mat3b img = base.clone();
  composite(hidden_only, green, 0.5, HiddenPolicy::kGhost, &img);
  EXPECT_EQ(img(10, 30), full);  // outline corner
  EXPECT_EQ(img(20, 20), grey);  // where the visible part was
}

TEST(Overlay, RleOfVisibleAndHiddenPixelsRoundTrips) {
  const AnchorMask m = half_hidden_mask();
  std::vector<uint32_t> runs;
  rle_encode(m, &runs, kMaskVisible);
  EXPECT_EQ(cv::countNonZero(rle_decode(m.bbox, runs)), 400);
  rle_encode(m, &runs, kMaskHidden);
  const cv::Mat1b hidden = rle_decode(m.hidden_bbox, runs);
  EXPECT_EQ(cv::countNonZero(hidden), 400);
  cv::Mat1b expected;
  cv::compare(m.roi_mask(cv::Rect(25, 5, 20, 20)), kMaskHidden, expected, cv::CMP_EQ);
  EXPECT_EQ(cv::countNonZero(hidden != expected), 0);
}

TEST(Overlay, CompositeChangesOnlyMaskPixelsWithTheAlphaBlend) {
  std::mt19937_64 rng(1);
  const int W = 61, H = 47;
  int changed_checked = 0;
  for (int trial = 0; trial < 60; ++trial) {
    cv::Mat1b full;
    const AnchorMask mask = random_mask(rng, W, H, &full);
    const cv::Mat3b before = random_image(rng, W, H);
    cv::Mat3b after = before.clone();
    const cv::Vec3b colour = trial % 3 == 0   ? OverlayStyle{}.grasp_rgb
                             : trial % 3 == 1 ? OverlayStyle{}.place_rgb
                                              : cv::Vec3b(static_cast<uint8_t>(rng()), 17, 200);
    const double alpha = trial % 4 == 0 ? 1.0 : trial % 4 == 1 ? 0.5 : testing::uniform(rng, 0.01, 1.0);
    composite(mask, colour, alpha, &after);
    for (int v = 0; v < H; ++v) {
      for (int u = 0; u < W; ++u) {
        for (int k = 0; k < 3; ++k) {
          if (!full(v, u)) {
            ASSERT_EQ(after(v, u)[k], before(v, u)[k]) << "off pixel " << u << "," << v << " changed";
          } else {
            const double expect = std::round((1 - alpha) * before(v, u)[k] + alpha * colour[k]);
            ASSERT_LE(std::abs(after(v, u)[k] - expect), 1.0)
                << "pixel " << u << "," << v << " channel " << k << " alpha " << alpha << " in " << int(before(v, u)[k])
                << " colour " << int(colour[k]) << " out " << int(after(v, u)[k]);
            ++changed_checked;
          }
        }
      }
    }
    if (alpha == 1.0) {  // full opacity paints the exact colour
      for (int v = 0; v < H; ++v)
        for (int u = 0; u < W; ++u)
          if (full(v, u)) {
            ASSERT_EQ(after(v, u), colour);
          }
    }
  }
  EXPECT_GT(changed_checked, 10000);
}

TEST(Overlay, CompositeOfARenderedMaskAndAnEmptyMask) {
  // A real DECAL mask, composited on a frame: the on pixels are exactly the changed ones.
  RayScene scene;
  scene.add_object("plane", testing::share(testing::make_plane(2.0f)), Isometry3d::Identity());
  scene.commit();
  const Camera cam = testing::pinhole(96, 72, 80, look_at(Vector3d(0.3, -0.2, 0.5), Vector3d::Zero()));
  MaskRenderer r;
  AnchorMask mask;
  r.render(scene, cam, MaskAnchor{Vector3d(0.01, 0.02, 0), 0.05}, MaskMode::kDecal, &mask);
  ASSERT_GT(mask.pixel_count, 50);
  const cv::Mat3b before(72, 96, cv::Vec3b(255, 0, 0));  // red: every on pixel must change
  cv::Mat3b after = before.clone();
  composite(mask, OverlayStyle{}.grasp_rgb, 0.5, &after);
  const cv::Mat1b full = mask.full_frame(96, 72);
  int changed = 0;
  for (int v = 0; v < 72; ++v)
    for (int u = 0; u < 96; ++u) {
      const bool differs = after(v, u) != before(v, u);
      ASSERT_EQ(differs, full(v, u) != 0) << u << "," << v;
      changed += differs;
      if (differs) {
        EXPECT_NEAR(after(v, u)[0], 127.5, 1.0);
        EXPECT_NEAR(after(v, u)[1], 127.5, 1.0);
        EXPECT_EQ(after(v, u)[2], 0);
      }
    }
  EXPECT_EQ(changed, mask.pixel_count);
  // An empty mask touches nothing.
  AnchorMask empty;
  cv::Mat3b same = before.clone();
  composite(empty, cv::Vec3b(1, 2, 3), 1.0, &same);
  EXPECT_EQ(cv::norm(same, before, cv::NORM_INF), 0.0);
}

TEST(Overlay, RleRoundTripsRandomMasks) {
  std::mt19937_64 rng(2);
  for (int trial = 0; trial < 300; ++trial) {
    cv::Mat1b full;
    const AnchorMask mask = random_mask(rng, 53, 41, &full);
    std::vector<uint32_t> runs;
    rle_encode(mask, &runs);
    if (mask.pixel_count == 0) {
      EXPECT_TRUE(runs.empty());
      continue;
    }
    ASSERT_FALSE(runs.empty());
    uint64_t sum = 0, on = 0;
    for (size_t i = 0; i < runs.size(); ++i) {
      sum += runs[i];
      if (i % 2 == 1) on += runs[i];
      if (i > 0) {
        EXPECT_GT(runs[i], 0u) << "only the first (off) run may be empty";
      }
    }
    EXPECT_EQ(sum, static_cast<uint64_t>(mask.bbox.area()));
    EXPECT_EQ(on, static_cast<uint64_t>(mask.pixel_count));
    const cv::Mat1b decoded = rle_decode(mask.bbox, runs);
    ASSERT_EQ(decoded.size(), mask.bbox.size());
    EXPECT_EQ(cv::norm(decoded, full(mask.bbox), cv::NORM_INF), 0.0) << "trial " << trial;
  }
  // A mask whose bbox starts with an on pixel: the first run is an empty off run.
  cv::Mat1b full(10, 10, uint8_t{0});
  full(2, 3) = 255;
  full(2, 4) = 255;
  full(4, 3) = 255;
  const AnchorMask m = mask_from(full, cv::Rect(1, 1, 8, 8));
  std::vector<uint32_t> runs;
  rle_encode(m, &runs);
  EXPECT_EQ(m.bbox, cv::Rect(3, 2, 2, 3));
  EXPECT_EQ(runs, (std::vector<uint32_t>{0, 2, 2, 1, 1}));
}

TEST(Overlay, RleDecodeRejectsRunsThatDoNotAddUp) {
  const cv::Rect bbox(5, 5, 4, 3);  // 12 pixels
  EXPECT_NO_THROW(rle_decode(bbox, {0, 12}));
  EXPECT_NO_THROW(rle_decode(bbox, {3, 4, 5}));
  EXPECT_THROW(rle_decode(bbox, {3, 4, 4}), std::invalid_argument);   // 11
  EXPECT_THROW(rle_decode(bbox, {3, 4, 6}), std::invalid_argument);   // 13
  EXPECT_THROW(rle_decode(bbox, {}), std::invalid_argument);          // 0
  EXPECT_THROW(rle_decode(bbox, {0xFFFFFFFFu, 0xFFFFFFFFu, 14}), std::invalid_argument);  // no overflow wrap
  const cv::Mat1b d = rle_decode(bbox, {3, 4, 5});
  EXPECT_EQ(cv::countNonZero(d), 4);
  EXPECT_EQ(d(0, 3), 255);
  EXPECT_EQ(d(1, 2), 255);
  EXPECT_EQ(d(1, 3), 0);
}

// ---- image_io ------------------------------------------------------------------------------------

TEST(ImageIo, PngRoundTripIsExactAndKeepsChannelOrder) {
  std::mt19937_64 rng(3);
  const cv::Mat3b img = random_image(rng, 37, 23);
  const std::string png = encode_png_rgb(img);
  ASSERT_GT(png.size(), 8u);
  EXPECT_EQ(png.substr(1, 3), "PNG");
  const cv::Mat3b back = decode_png_rgb(png);
  ASSERT_EQ(back.size(), img.size());
  EXPECT_EQ(cv::norm(back, img, cv::NORM_INF), 0.0);

  // R stays R: a red RGB frame is red in the file (OpenCV reads files as BGR).
  const cv::Mat3b red(4, 5, cv::Vec3b(255, 0, 0));
  const std::vector<uint8_t> buf_red = [&] {
    const std::string s = encode_png_rgb(red);
    return std::vector<uint8_t>(s.begin(), s.end());
  }();
  const cv::Mat bgr = cv::imdecode(buf_red, cv::IMREAD_COLOR);
  ASSERT_EQ(bgr.type(), CV_8UC3);
  EXPECT_EQ(bgr.at<cv::Vec3b>(0, 0), cv::Vec3b(0, 0, 255));
  EXPECT_EQ(decode_png_rgb(encode_png_rgb(red))(3, 4), cv::Vec3b(255, 0, 0));

  // write_png_rgb: the same bytes on disk.
  const std::string path =
      (std::filesystem::temp_directory_path() / ("spacevla_io_" + std::to_string(::getpid()) + ".png")).string();
  write_png_rgb(path, img);
  const cv::Mat from_disk = cv::imread(path, cv::IMREAD_COLOR);
  std::remove(path.c_str());
  ASSERT_EQ(from_disk.size(), img.size());
  for (int v = 0; v < img.rows; ++v)
    for (int u = 0; u < img.cols; ++u) {
      const cv::Vec3b p = from_disk.at<cv::Vec3b>(v, u);
      ASSERT_EQ(cv::Vec3b(p[2], p[1], p[0]), img(v, u));
    }
  for (const std::string& bad : std::vector<std::string>{"/nonexistent-dir/x.png", path + ".no-such-codec"}) {
    try {
      write_png_rgb(bad, img);
      ADD_FAILURE() << bad << " written";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(bad), std::string::npos) << e.what();
    }
  }

  // Grey.
  cv::Mat1b grey(9, 11);
  for (int v = 0; v < 9; ++v)
    for (int u = 0; u < 11; ++u) grey(v, u) = static_cast<uint8_t>(rng());
  const std::string gpng = encode_png_gray(grey);
  const cv::Mat g = cv::imdecode(std::vector<uint8_t>(gpng.begin(), gpng.end()), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(g.type(), CV_8UC1);
  EXPECT_EQ(cv::norm(g, grey, cv::NORM_INF), 0.0);
}

TEST(ImageIo, DecodeRejectsNonPngWithRuntimeError) {
  EXPECT_THROW(decode_png_rgb("this is not a png at all"), std::runtime_error);
  EXPECT_THROW(decode_png_rgb(""), std::runtime_error);
  std::mt19937_64 rng(4);
  const std::string png = encode_png_rgb(random_image(rng, 16, 16));
  EXPECT_THROW(decode_png_rgb(png.substr(0, 20)), std::runtime_error);
  // Empty images cannot be encoded: runtime_error, not an OpenCV assertion.
  EXPECT_THROW(encode_png_rgb(cv::Mat3b()), std::runtime_error);
  EXPECT_THROW(encode_png_gray(cv::Mat1b()), std::runtime_error);
  EXPECT_THROW(write_png_rgb("/tmp/never_written.png", cv::Mat3b()), std::runtime_error);
}

TEST(ImageIo, ContactSheetSizeAndPlacement) {
  std::vector<cv::Mat3b> tiles;
  for (int i = 0; i < 5; ++i) tiles.emplace_back(20, 30, cv::Vec3b(static_cast<uint8_t>(40 * i + 10), 200, 7));
  const cv::Mat3b sheet = contact_sheet(tiles, 3, 4);
  EXPECT_EQ(sheet.cols, 4 + 3 * (30 + 4));
  EXPECT_EQ(sheet.rows, 4 + 2 * (20 + 4));
  for (int i = 0; i < 5; ++i) {
    const int r = i / 3, c = i % 3;
    const cv::Rect tile(4 + c * 34, 4 + r * 24, 30, 20);
    EXPECT_EQ(sheet(tile.y, tile.x), tiles[i](0, 0)) << i;
    EXPECT_EQ(sheet(tile.y + 19, tile.x + 29), tiles[i](0, 0)) << i;
    EXPECT_EQ(sheet(tile.y - 1, tile.x), cv::Vec3b(24, 24, 24)) << i;  // gap above
    EXPECT_EQ(sheet(tile.y, tile.x - 1), cv::Vec3b(24, 24, 24)) << i;  // gap left
  }
  // The sixth slot is empty (dark).
  EXPECT_EQ(sheet(4 + 24 + 10, 4 + 2 * 34 + 15), cv::Vec3b(24, 24, 24));
  const cv::Mat3b one_col = contact_sheet(tiles, 1, 0);
  EXPECT_EQ(one_col.cols, 30);
  EXPECT_EQ(one_col.rows, 100);
  EXPECT_TRUE(contact_sheet({}, 3).empty());
}

// ---- preview -------------------------------------------------------------------------------------

TEST(Preview, ObjectPixelsTakeTheObjectColourShaded) {
  RayScene scene;
  scene.add_object("floor", testing::share(testing::make_plane(5.0f)), Isometry3d::Identity());
  scene.commit();
  // Straight down onto the floor: normal +z, so shade = 0.35 + 0.65 * light.z.
  const Camera cam = testing::pinhole(40, 30, 30, look_at(Vector3d(0, 0, 1), Vector3d::Zero(), Vector3d::UnitY()));
  cv::Mat3b img;
  render_preview(scene, cam, {cv::Vec3b(200, 100, 50)}, &img);
  ASSERT_EQ(img.rows, 30);
  ASSERT_EQ(img.cols, 40);
  const double shade = 0.35 + 0.65 * Vector3d(0.4, 0.3, 1.0).normalized().z();
  const std::array<double, 3> base{200, 100, 50};
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(img(15, 20)[k], base[k] * shade, 1.0);
  // Looking up at the sky: the background gradient, no object colour.
  const Camera up = testing::pinhole(40, 30, 30, look_at(Vector3d(0, 0, 1), Vector3d(0, 0, 2), Vector3d::UnitY()));
  render_preview(scene, up, {cv::Vec3b(200, 100, 50)}, &img);
  EXPECT_EQ(img(0, 0)[2], 230);
}

}  // namespace
}  // namespace spacevla::projection

TEST(ImageIo, DepthPngIsMillimetresWithZeroForNoSurface) {
  cv::Mat1f depth(3, 4, 1.0f);
  depth(0, 0) = 0.8374f;                                    // rounds to 837 mm
  depth(0, 1) = 0.8376f;                                    // 838 mm
  depth(1, 0) = std::numeric_limits<float>::infinity();     // no surface
  depth(1, 1) = std::numeric_limits<float>::quiet_NaN();
  depth(1, 2) = -1.0f;
  depth(1, 3) = 70.0f;                                      // past 65.534 m: would wrap
  depth(2, 3) = 65.534f;                                    // the largest distance kept
  const std::string path =
      (std::filesystem::temp_directory_path() / ("spacevla_depth_" + std::to_string(::getpid()) + ".png")).string();
  spacevla::projection::write_png_depth_mm(path, depth);
  const cv::Mat raw = cv::imread(path, cv::IMREAD_UNCHANGED);
  ASSERT_EQ(raw.type(), CV_16UC1);
  EXPECT_EQ(raw.at<uint16_t>(0, 0), 837);
  EXPECT_EQ(raw.at<uint16_t>(0, 1), 838);
  for (int u = 0; u < 4; ++u) EXPECT_EQ(raw.at<uint16_t>(1, u), 0) << u;
  EXPECT_EQ(raw.at<uint16_t>(2, 3), 65534);
  const cv::Mat1f back = spacevla::projection::read_png_depth_m(path);
  ASSERT_EQ(back.size(), depth.size());
  EXPECT_FLOAT_EQ(back(0, 0), 0.837f);
  EXPECT_FLOAT_EQ(back(2, 0), 1.0f);
  EXPECT_EQ(back(1, 0), 0.0f);
  // A colour PNG is no depth frame: named.
  spacevla::projection::write_png_rgb(path, cv::Mat3b(2, 2, cv::Vec3b(1, 2, 3)));
  try {
    spacevla::projection::read_png_depth_m(path);
    FAIL() << "read an RGB PNG as depth";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("16-bit"), std::string::npos) << e.what();
  }
  std::remove(path.c_str());
}
