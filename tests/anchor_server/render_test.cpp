// RenderMasks through a real gRPC server: mask encodings, compositing, modes, occlusion, errors, and a
// concurrency smoke test.
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <atomic>
#include <thread>

#include "spacevla/projection/image_io.hpp"
#include "test_support.hpp"

namespace spacevla::anchor_server::testing {
namespace {

// Decodes an AnchorMask's visible pixels (or, with hidden, its hidden pixels), RLE or PNG, into a
// full-frame mask (255 = on), checking the encoding's own invariants on the way.
cv::Mat1b full_frame(const v1::AnchorMask& m, int width, int height, bool hidden = false) {
  cv::Mat1b frame(height, width, uint8_t{0});
  const v1::PixelBox& b = hidden ? m.hidden_bbox() : m.bbox();
  const uint32_t count = hidden ? m.hidden_pixel_count() : m.pixel_count();
  const auto& rle_runs = hidden ? m.hidden_rle_runs() : m.rle_runs();
  const std::string& png = hidden ? m.hidden_png() : m.png();
  if (count == 0) {
    EXPECT_EQ(b.width() * b.height(), 0u);
    EXPECT_EQ(rle_runs.size(), 0);
    EXPECT_TRUE(png.empty());
    return frame;
  }
  EXPECT_LE(b.x() + b.width(), static_cast<uint32_t>(width));
  EXPECT_LE(b.y() + b.height(), static_cast<uint32_t>(height));
  if (b.x() + b.width() > static_cast<uint32_t>(width) || b.y() + b.height() > static_cast<uint32_t>(height)) {
    return frame;
  }
  cv::Mat1b box = frame(cv::Rect(b.x(), b.y(), b.width(), b.height()));
  if (!png.empty()) {
    const std::vector<uint8_t> bytes(png.begin(), png.end());
    const cv::Mat decoded = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
    EXPECT_EQ(decoded.type(), CV_8UC1);
    EXPECT_EQ(decoded.cols, static_cast<int>(b.width()));
    EXPECT_EQ(decoded.rows, static_cast<int>(b.height()));
    if (decoded.type() == CV_8UC1 && decoded.size() == box.size()) decoded.copyTo(box);
  } else {
    uint64_t total = 0, on = 0;
    bool is_on = false;
    size_t pos = 0;
    for (uint32_t run : rle_runs) {
      total += run;
      if (is_on) on += run;
      for (uint32_t k = 0; k < run && pos < box.total(); ++k, ++pos) {
        if (is_on) box(static_cast<int>(pos / b.width()), static_cast<int>(pos % b.width())) = 255;
      }
      is_on = !is_on;
    }
    EXPECT_EQ(total, static_cast<uint64_t>(b.width()) * b.height()) << "runs must cover the bbox";
    EXPECT_EQ(on, count);
  }
  EXPECT_EQ(cv::countNonZero(frame), static_cast<int>(count));
  // The bbox is tight: every edge row and column holds an on pixel.
  EXPECT_GT(cv::countNonZero(box.row(0)), 0);
  EXPECT_GT(cv::countNonZero(box.row(box.rows - 1)), 0);
  EXPECT_GT(cv::countNonZero(box.col(0)), 0);
  EXPECT_GT(cv::countNonZero(box.col(box.cols - 1)), 0);
  return frame;
}

class RenderTest : public ServerTest {
 protected:
  void SetUp() override {
    ServerTest::SetUp();
    ASSERT_TRUE(h().create_standard_scene("s"));
    ASSERT_TRUE(h().grasp_on_handle("s", &grasp_).ok());
    ASSERT_TRUE(h().place_on_table("s", &place_).ok());
    camera_ = mask_camera();
  }
  v1::RenderMasksRequest request() const {
    v1::RenderMasksRequest req;
    req.set_scene_id("s");
    *req.mutable_camera() = camera_proto(camera_);
    return req;
  }
  v1::RenderMasksResponse render(const v1::RenderMasksRequest& req) {
    v1::RenderMasksResponse resp;
    const Status s = h().RenderMasks(req, &resp);
    EXPECT_TRUE(s.ok()) << describe(s);
    return resp;
  }
  const v1::AnchorMask* mask_of(const v1::RenderMasksResponse& resp, const v1::Anchor& a) {
    for (const auto& m : resp.masks()) {
      if (m.anchor_id() == a.anchor_id()) return &m;
    }
    ADD_FAILURE() << "no mask for " << a.anchor_id();
    return nullptr;
  }
  static std::string grey_frame(int w, int h, uint8_t value) { return std::string(static_cast<size_t>(w) * h * 3, static_cast<char>(value)); }

  v1::Anchor grasp_, place_;
  pj::Camera camera_;
};

TEST_F(RenderTest, DecalMasksDecodeFromRle) {
  const auto resp = render(request());
  EXPECT_FALSE(resp.has_composited());
  ASSERT_EQ(resp.masks_size(), 2);
  EXPECT_EQ(resp.masks(0).anchor_id(), grasp_.anchor_id());
  EXPECT_EQ(resp.masks(0).kind(), v1::GRASP);
  EXPECT_EQ(resp.masks(1).anchor_id(), place_.anchor_id());
  EXPECT_EQ(resp.masks(1).kind(), v1::PLACE);
  for (const auto& m : resp.masks()) {
    SCOPED_TRACE(m.anchor_id());
    EXPECT_GT(m.pixel_count(), 20u);
    EXPECT_TRUE(m.centre_in_front());
    EXPECT_FALSE(m.occluded());
    EXPECT_GT(m.visible_fraction(), 0.5);
    EXPECT_LE(m.visible_fraction(), 1.0);
    EXPECT_TRUE(m.png().empty());
    EXPECT_GT(m.rle_runs_size(), 1);
    const cv::Mat1b frame = full_frame(m, 224, 224);
    // The projected centre matches an independent pinhole projection and lies in the bbox.
    const v1::Anchor& a = m.kind() == v1::GRASP ? grasp_ : place_;
    const pj::Vector2d uv = pinhole(camera_, eig(a.p_world()));
    EXPECT_NEAR(m.centre_u(), uv.x(), 1e-6);
    EXPECT_NEAR(m.centre_v(), uv.y(), 1e-6);
    EXPECT_GE(m.centre_u(), m.bbox().x() - 0.5);
    EXPECT_LE(m.centre_u(), m.bbox().x() + m.bbox().width() - 0.5);
    EXPECT_GE(m.centre_v(), m.bbox().y() - 0.5);
    EXPECT_LE(m.centre_v(), m.bbox().y() + m.bbox().height() - 0.5);
    // The pixel at the projected centre is on (the anchor point itself is visible).
    EXPECT_EQ(frame(static_cast<int>(std::lround(uv.y())), static_cast<int>(std::lround(uv.x()))), 255);
  }
  // The place anchor lies flat on the table: its decal spans roughly the projected 2 cm disk,
  // ~ pi * (f r / z)^2 pixels foreshortened by the view angle; just bound it loosely.
  const double z = (camera_.T_world_cam.inverse() * eig(place_.p_world())).z();
  const double disk_px = M_PI * std::pow(200.0 * 0.02 / z, 2);
  EXPECT_LT(resp.masks(1).pixel_count(), disk_px * 1.2);
  EXPECT_GT(resp.masks(1).pixel_count(), disk_px * 0.2);
}

TEST_F(RenderTest, PngMaskEncodingMatchesRle) {
  const auto rle = render(request());
  auto req = request();
  req.set_mask_encoding(v1::PNG);
  const auto png = render(req);
  ASSERT_EQ(png.masks_size(), 2);
  ASSERT_EQ(rle.masks_size(), 2);
  for (int i = 0; i < 2; ++i) {
    SCOPED_TRACE(i);
    const v1::AnchorMask& m = png.masks(i);
    EXPECT_FALSE(m.png().empty());
    EXPECT_EQ(m.rle_runs_size(), 0);
    EXPECT_EQ(m.pixel_count(), rle.masks(i).pixel_count());
    EXPECT_EQ(m.bbox().SerializeAsString(), rle.masks(i).bbox().SerializeAsString());
    const cv::Mat1b a = full_frame(m, 224, 224);
    const cv::Mat1b b = full_frame(rle.masks(i), 224, 224);
    EXPECT_EQ(cv::countNonZero(a != b), 0);
  }
}

TEST_F(RenderTest, CompositeRawGreyFrame) {
  auto req = request();
  req.mutable_rgb()->set_width(224);
  req.mutable_rgb()->set_height(224);
  req.mutable_rgb()->set_encoding(v1::Image::RAW_RGB8);
  req.mutable_rgb()->set_data(grey_frame(224, 224, 128));
  const auto resp = render(req);
  ASSERT_EQ(resp.masks_size(), 2);
  ASSERT_TRUE(resp.has_composited());
  const v1::Image& img = resp.composited();
  EXPECT_EQ(img.width(), 224u);
  EXPECT_EQ(img.height(), 224u);
  EXPECT_EQ(img.encoding(), v1::Image::RAW_RGB8);
  ASSERT_EQ(img.data().size(), 224u * 224u * 3u);

  const cv::Mat1b g = full_frame(resp.masks(0), 224, 224);
  const cv::Mat1b p = full_frame(resp.masks(1), 224, 224);
  ASSERT_EQ(cv::countNonZero(g & p), 0) << "the two decals are far apart";
  const auto* px = reinterpret_cast<const uint8_t*>(img.data().data());
  // alpha 0.5: 0.5 * 128 + 0.5 * colour.
  const int green[3] = {64, 192, 64}, blue[3] = {64, 64, 192};
  int changed = 0, wrong = 0;
  for (int v = 0; v < 224; ++v) {
    for (int u = 0; u < 224; ++u) {
      const uint8_t* c = px + (static_cast<size_t>(v) * 224 + u) * 3;
      const bool differs = c[0] != 128 || c[1] != 128 || c[2] != 128;
      changed += differs;
      const int* expect = g(v, u) ? green : p(v, u) ? blue : nullptr;
      if (expect == nullptr) {
        wrong += differs;
      } else {
        for (int k = 0; k < 3; ++k) wrong += std::abs(c[k] - expect[k]) > 1;
      }
    }
  }
  EXPECT_EQ(wrong, 0);
  EXPECT_EQ(changed, static_cast<int>(resp.masks(0).pixel_count() + resp.masks(1).pixel_count()));

  // overlay.alpha = 1 paints the pure colours; a bad alpha is rejected.
  req.mutable_overlay()->set_alpha(1.0);
  const auto full = render(req);
  const auto* fp = reinterpret_cast<const uint8_t*>(full.composited().data().data());
  const v1::AnchorMask& gm = full.masks(0);
  const uint8_t* c = fp + (static_cast<size_t>(std::lround(gm.centre_v())) * 224 + std::lround(gm.centre_u())) * 3;
  EXPECT_EQ(int(c[0]), 0);
  EXPECT_EQ(int(c[1]), 255);
  EXPECT_EQ(int(c[2]), 0);
  // Custom colours (0xRRGGBB).
  req.mutable_overlay()->set_grasp_rgb(0xFF8000);
  const auto orange = render(req);
  const auto* op = reinterpret_cast<const uint8_t*>(orange.composited().data().data());
  const uint8_t* o = op + (static_cast<size_t>(std::lround(gm.centre_v())) * 224 + std::lround(gm.centre_u())) * 3;
  EXPECT_EQ(int(o[0]), 255);
  EXPECT_EQ(int(o[1]), 128);
  EXPECT_EQ(int(o[2]), 0);
  v1::RenderMasksResponse out;
  req.mutable_overlay()->set_grasp_rgb(0x1000000);
  EXPECT_STATUS(h().RenderMasks(req, &out), StatusCode::INVALID_ARGUMENT, "overlay.grasp_rgb");
  req.mutable_overlay()->clear_grasp_rgb();
  req.mutable_overlay()->set_alpha(1.5);
  EXPECT_STATUS(h().RenderMasks(req, &out), StatusCode::INVALID_ARGUMENT, "overlay.alpha");
  req.mutable_overlay()->set_alpha(0.5);
  req.set_overlay_encoding(v1::Image::RAW_GRAY8);
  EXPECT_STATUS(h().RenderMasks(req, &out), StatusCode::INVALID_ARGUMENT, "overlay_encoding");
}

TEST_F(RenderTest, CompositePngFrame) {
  auto raw = request();
  raw.mutable_rgb()->set_width(224);
  raw.mutable_rgb()->set_height(224);
  raw.mutable_rgb()->set_encoding(v1::Image::RAW_RGB8);
  std::string pixels(224 * 224 * 3, '\0');
  for (size_t i = 0; i < pixels.size(); ++i) pixels[i] = static_cast<char>(40 + (i % 3) * 50 + (i / 3 / 224) % 7);
  raw.mutable_rgb()->set_data(pixels);
  const auto raw_resp = render(raw);

  auto png = raw;
  cv::Mat3b frame(224, 224);
  std::memcpy(frame.data, pixels.data(), pixels.size());
  png.mutable_rgb()->set_encoding(v1::Image::PNG);
  png.mutable_rgb()->set_data(pj::encode_png_rgb(frame));
  const auto png_resp = render(png);
  ASSERT_TRUE(png_resp.has_composited());
  EXPECT_EQ(png_resp.composited().encoding(), v1::Image::PNG);  // as rgb
  const cv::Mat3b decoded = pj::decode_png_rgb(png_resp.composited().data());
  ASSERT_EQ(decoded.cols, 224);
  ASSERT_EQ(decoded.rows, 224);
  ASSERT_TRUE(decoded.isContinuous());
  EXPECT_EQ(std::memcmp(decoded.data, raw_resp.composited().data().data(), pixels.size()), 0)
      << "PNG in, PNG out must composite exactly like RAW";

  // PNG in, RAW out.
  png.set_overlay_encoding(v1::Image::RAW_RGB8);
  const auto mixed = render(png);
  EXPECT_EQ(mixed.composited().encoding(), v1::Image::RAW_RGB8);
  EXPECT_EQ(mixed.composited().data(), raw_resp.composited().data());
}

TEST_F(RenderTest, FrameErrorsNameTheField) {
  v1::RenderMasksResponse out;
  auto req = request();
  req.mutable_rgb()->set_width(200);
  req.mutable_rgb()->set_height(224);
  req.mutable_rgb()->set_encoding(v1::Image::RAW_RGB8);
  req.mutable_rgb()->set_data(grey_frame(200, 224, 128));
  EXPECT_STATUS(h().RenderMasks(req, &out), StatusCode::INVALID_ARGUMENT, "rgb");
  EXPECT_EQ(h().RenderMasks(req, &out).error_message().find("rgb.data"), std::string::npos);

  req.mutable_rgb()->set_width(224);
  req.mutable_rgb()->set_data(grey_frame(224, 224, 128).substr(1));
  EXPECT_STATUS(h().RenderMasks(req, &out), StatusCode::INVALID_ARGUMENT, "rgb.data");

  req.mutable_rgb()->set_encoding(v1::Image::PNG);
  req.mutable_rgb()->set_data("not a png");
  EXPECT_STATUS(h().RenderMasks(req, &out), StatusCode::INVALID_ARGUMENT, "rgb.data");

  cv::Mat3b small(100, 100, cv::Vec3b(1, 2, 3));
  req.mutable_rgb()->set_data(pj::encode_png_rgb(small));
  EXPECT_STATUS(h().RenderMasks(req, &out), StatusCode::INVALID_ARGUMENT, "rgb");

  req.mutable_rgb()->set_encoding(v1::Image::RAW_GRAY8);
  EXPECT_STATUS(h().RenderMasks(req, &out), StatusCode::INVALID_ARGUMENT, "rgb.encoding");
}

TEST_F(RenderTest, BadCameraNamesTheField) {
  v1::RenderMasksResponse out;
  auto req = request();
  req.mutable_camera()->mutable_intrinsics()->set_fx(0);
  EXPECT_STATUS(h().RenderMasks(req, &out), StatusCode::INVALID_ARGUMENT, "camera.intrinsics.fx");
  req = request();
  req.mutable_camera()->mutable_intrinsics()->set_width(0);
  EXPECT_STATUS(h().RenderMasks(req, &out), StatusCode::INVALID_ARGUMENT, "camera.intrinsics.width");
  req = request();
  req.mutable_camera()->mutable_t_world_cam()->mutable_rotation()->set_qw(3);
  EXPECT_STATUS(h().RenderMasks(req, &out), StatusCode::INVALID_ARGUMENT, "camera.T_world_cam.rotation");
  req = request();
  req.clear_camera();
  EXPECT_STATUS(h().RenderMasks(req, &out), StatusCode::INVALID_ARGUMENT, "camera.intrinsics");
  req = request();
  req.set_mode(static_cast<v1::MaskMode>(11));
  EXPECT_STATUS(h().RenderMasks(req, &out), StatusCode::INVALID_ARGUMENT, "mode");
  req = request();
  *req.add_object_poses() = object_state("spoon", {0, 0, 0});
  EXPECT_STATUS(h().RenderMasks(req, &out), StatusCode::NOT_FOUND, "object_poses[0].object_id");
  req = request();
  req.set_scene_id("nope");
  EXPECT_STATUS(h().RenderMasks(req, &out), StatusCode::NOT_FOUND, "scene_id");
}

TEST_F(RenderTest, FixedIsFrozenWhileDecalFollowsTheMug) {
  auto fixed = request();
  fixed.set_mode(v1::FIXED);
  const auto first = render(fixed);
  ASSERT_EQ(first.masks_size(), 2);
  const v1::AnchorMask fixed_grasp = first.masks(0);
  ASSERT_GT(fixed_grasp.pixel_count(), 0u);
  // FIXED at rest equals DECAL at rest.
  const auto decal_rest = render(request());
  EXPECT_EQ(decal_rest.masks(0).SerializeAsString(), fixed_grasp.SerializeAsString());

  // Move the mug 5 cm along -y for these calls only.
  auto moved = object_state("mug", kMugPosition + pj::Vector3d(0, -0.05, 0));
  *fixed.add_object_poses() = moved;
  const auto fixed_moved = render(fixed);
  EXPECT_EQ(fixed_moved.masks(0).SerializeAsString(), fixed_grasp.SerializeAsString()) << "FIXED never re-projects";

  auto decal = request();
  *decal.add_object_poses() = moved;
  const auto decal_moved = render(decal);
  ASSERT_EQ(decal_moved.masks_size(), 2);
  const v1::AnchorMask& dm = decal_moved.masks(0);
  ASSERT_GT(dm.pixel_count(), 0u);
  const pj::Vector2d uv_moved = pinhole(camera_, eig(grasp_.p_world()) + pj::Vector3d(0, -0.05, 0));
  EXPECT_NEAR(dm.centre_u(), uv_moved.x(), 1e-6);
  EXPECT_NEAR(dm.centre_v(), uv_moved.y(), 1e-6);
  EXPECT_GT(std::abs(dm.centre_u() - fixed_grasp.centre_u()), 5.0);
  EXPECT_NE(dm.bbox().SerializeAsString(), fixed_grasp.bbox().SerializeAsString());
  // The place anchor sits on the (unmoved) table: same mask in both.
  EXPECT_EQ(decal_moved.masks(1).SerializeAsString(), first.masks(1).SerializeAsString());

  // recapture_fixed captures again at the current poses.
  fixed.set_recapture_fixed(true);
  const auto recaptured = render(fixed);
  EXPECT_EQ(recaptured.masks(0).SerializeAsString(), dm.SerializeAsString());
  fixed.set_recapture_fixed(false);
  fixed.clear_object_poses();
  const auto still = render(fixed);
  EXPECT_EQ(still.masks(0).SerializeAsString(), dm.SerializeAsString()) << "the recaptured mask is frozen again";

  // Updating the anchor invalidates its captured mask.
  v1::UpdateAnchorRequest up;
  up.set_anchor_id(grasp_.anchor_id());
  up.set_radius_m(0.01);
  v1::Anchor updated;
  ASSERT_TRUE(h().UpdateAnchor(up, &updated).ok());
  const auto after_update = render(fixed);
  EXPECT_LT(after_update.masks(0).pixel_count(), fixed_grasp.pixel_count());
}

TEST_F(RenderTest, DiskIsCentredOnTheProjectedAnchor) {
  auto req = request();
  req.set_mode(v1::DISK);
  const auto resp = render(req);
  ASSERT_EQ(resp.masks_size(), 2);
  for (const auto& m : resp.masks()) {
    SCOPED_TRACE(m.anchor_id());
    const v1::Anchor& a = m.kind() == v1::GRASP ? grasp_ : place_;
    const pj::Vector3d c_cam = camera_.T_world_cam.inverse() * eig(a.p_world());
    const pj::Vector2d uv = pinhole(camera_, eig(a.p_world()));
    EXPECT_FALSE(m.occluded());
    EXPECT_EQ(m.visible_fraction(), 1.0);
    const cv::Mat1b frame = full_frame(m, 224, 224);
    const cv::Moments mo = cv::moments(frame, true);
    ASSERT_GT(mo.m00, 0);
    EXPECT_NEAR(mo.m10 / mo.m00, uv.x(), 1.0);
    EXPECT_NEAR(mo.m01 / mo.m00, uv.y(), 1.0);
    const double bbox_u = m.bbox().x() + (m.bbox().width() - 1) / 2.0;
    const double bbox_v = m.bbox().y() + (m.bbox().height() - 1) / 2.0;
    EXPECT_NEAR(bbox_u, uv.x(), 1.5);
    EXPECT_NEAR(bbox_v, uv.y(), 1.5);
    // Radius ~ f r / z, area ~ pi (f r / z)^2.
    const double r_px = 200.0 * a.radius_m() / c_cam.z();
    EXPECT_NEAR(m.pixel_count(), M_PI * r_px * r_px, 0.25 * M_PI * r_px * r_px);
  }
}

TEST_F(RenderTest, PotInFrontOccludesTheHandleAnchor) {
  const auto clear = render(request());
  ASSERT_GT(clear.masks(0).pixel_count(), 0u);
  ASSERT_FALSE(clear.masks(0).occluded());

  // The pot's centre on the line from the handle anchor to the camera, halfway.
  const pj::Vector3d anchor = eig(grasp_.p_world());
  const pj::Vector3d on_line = anchor + 0.5 * (mask_camera_eye() - anchor);
  auto req = request();
  *req.add_object_poses() = object_state("pot", on_line - pj::Vector3d(0, 0, 0.055));
  for (v1::MaskMode mode : {v1::DECAL, v1::DISK}) {
    SCOPED_TRACE(v1::MaskMode_Name(mode));
    req.set_mode(mode);
    const auto occluded = render(req);
    ASSERT_EQ(occluded.masks_size(), 2);
    const v1::AnchorMask& m = occluded.masks(0);
    EXPECT_EQ(m.anchor_id(), grasp_.anchor_id());
    EXPECT_TRUE(m.occluded());
    EXPECT_TRUE(m.centre_in_front());
    EXPECT_LT(m.pixel_count(), clear.masks(0).pixel_count() / 4);
    if (mode == v1::DISK) {
      EXPECT_EQ(m.pixel_count(), 0u);
    }
    EXPECT_LT(m.visible_fraction(), 0.25);
  }
  // Without the override the handle is visible again.
  const auto again = render(request());
  EXPECT_EQ(again.masks(0).SerializeAsString(), clear.masks(0).SerializeAsString());
}

// The pot in front of the handle anchor, as above, over a grey frame: every hidden policy reports the
// same visible and hidden pixels; only the composite differs.
TEST_F(RenderTest, HiddenPoliciesGhostHideSolid) {
  const pj::Vector3d anchor = eig(grasp_.p_world());
  const pj::Vector3d on_line = anchor + 0.4 * (mask_camera_eye() - anchor);
  auto req = request();
  *req.add_object_poses() = object_state("pot", on_line - pj::Vector3d(0.0, 0.0, 0.055));
  req.mutable_rgb()->set_width(224);
  req.mutable_rgb()->set_height(224);
  req.mutable_rgb()->set_encoding(v1::Image::RAW_RGB8);
  req.mutable_rgb()->set_data(grey_frame(224, 224, 128));
  const auto unset = render(req);  // HIDDEN_POLICY_UNSPECIFIED
  const v1::AnchorMask& m = unset.masks(0);
  ASSERT_EQ(m.anchor_id(), grasp_.anchor_id());
  ASSERT_GT(m.hidden_pixel_count(), 40u);
  EXPECT_NEAR(m.visible_fraction(), static_cast<double>(m.pixel_count()) / (m.pixel_count() + m.hidden_pixel_count()),
              1e-12);
  const cv::Mat1b visible = full_frame(m, 224, 224), hidden = full_frame(m, 224, 224, true);
  EXPECT_EQ(cv::countNonZero(visible & hidden), 0) << "a pixel is visible or hidden, never both";
  // The pot hid what the clear view shows: together they are (about) the clear view's decal.
  const auto clear = render(request());
  EXPECT_NEAR(static_cast<double>(m.pixel_count() + m.hidden_pixel_count()), clear.masks(0).pixel_count(),
              0.1 * clear.masks(0).pixel_count());
  EXPECT_EQ(clear.masks(0).hidden_pixel_count(), 0u);

  auto pixel = [](const v1::RenderMasksResponse& r, int u, int v) {
    const auto* p = reinterpret_cast<const uint8_t*>(r.composited().data().data()) + (static_cast<size_t>(v) * 224 + u) * 3;
    return cv::Vec3b(p[0], p[1], p[2]);
  };
  const cv::Vec3b grey(128, 128, 128), full(64, 192, 64), faint(112, 144, 112);  // alpha 0.5, and 0.5 * kGhostFill
  for (v1::HiddenPolicy policy : {v1::GHOST, v1::HIDE, v1::SOLID}) {
    SCOPED_TRACE(v1::HiddenPolicy_Name(policy));
    req.set_hidden(policy);
    const auto resp = render(req);
    ASSERT_EQ(resp.masks_size(), 2);
    EXPECT_EQ(resp.masks(0).SerializeAsString(), m.SerializeAsString()) << "masks do not depend on the policy";
    if (policy == v1::GHOST) {
      EXPECT_EQ(resp.composited().data(), unset.composited().data()) << "GHOST is the default";
    }
    const cv::Mat1b place = full_frame(resp.masks(1), 224, 224) | full_frame(resp.masks(1), 224, 224, true);
    int hidden_full = 0, hidden_faint = 0, wrong = 0;
    for (int v = 0; v < 224; ++v) {
      for (int u = 0; u < 224; ++u) {
        if (place(v, u)) continue;
        const cv::Vec3b px = pixel(resp, u, v);
        if (visible(v, u)) {
          wrong += px != full;
        } else if (!hidden(v, u)) {
          wrong += px != grey;
        } else if (policy == v1::HIDE) {
          wrong += px != grey;
        } else if (policy == v1::SOLID) {
          wrong += px != full;
        } else {
          hidden_full += px == full;
          hidden_faint += px == faint;
          wrong += px != full && px != faint;
        }
      }
    }
    EXPECT_EQ(wrong, 0);
    if (policy == v1::GHOST) {  // hatch + outline at the full alpha, the rest faint: distinguishable
      EXPECT_GT(hidden_full, 0);
      EXPECT_GT(hidden_faint, 0);
    }
  }
  // PNG mask encoding carries the same hidden pixels.
  req.set_mask_encoding(v1::PNG);
  const auto png = render(req);
  EXPECT_FALSE(png.masks(0).hidden_png().empty());
  EXPECT_EQ(png.masks(0).hidden_rle_runs_size(), 0);
  EXPECT_EQ(cv::countNonZero(full_frame(png.masks(0), 224, 224, true) != hidden), 0);
}

// Observed depth hides what the ray scene cannot know about (the robot arm, a hand): a depth image
// 20 cm from the camera over the grasp anchor's box hides every grasp pixel and leaves the place
// anchor alone; the depth of the scene itself (or unknown / nothing seen) hides nothing.
TEST_F(RenderTest, ObservedDepthHidesTheAnchorBehindIt) {
  const auto clear = render(request());
  const v1::AnchorMask& g = clear.masks(0);
  const v1::AnchorMask& p = clear.masks(1);
  ASSERT_GT(g.pixel_count(), 40u);
  ASSERT_GT(p.pixel_count(), 40u);
  auto depth_image = [](const std::vector<float>& d) {
    v1::Image img;
    img.set_width(224);
    img.set_height(224);
    img.set_encoding(v1::Image::RAW_DEPTH32F);
    img.set_data(reinterpret_cast<const char*>(d.data()), d.size() * sizeof(float));
    return img;
  };
  std::vector<float> depth(224 * 224, 0.0f);  // unknown everywhere
  auto req = request();
  *req.mutable_depth() = depth_image(depth);
  const auto unknown = render(req);
  EXPECT_EQ(unknown.masks(0).SerializeAsString(), g.SerializeAsString());
  std::fill(depth.begin(), depth.end(), std::numeric_limits<float>::infinity());  // nothing seen
  *req.mutable_depth() = depth_image(depth);
  EXPECT_EQ(render(req).masks(0).SerializeAsString(), g.SerializeAsString());

  const cv::Rect box(g.bbox().x(), g.bbox().y(), g.bbox().width(), g.bbox().height());
  ASSERT_TRUE((box & cv::Rect(p.bbox().x(), p.bbox().y(), p.bbox().width(), p.bbox().height())).empty());
  std::fill(depth.begin(), depth.end(), 0.0f);
  for (int v = box.y; v < box.y + box.height; ++v)
    for (int u = box.x; u < box.x + box.width; ++u) depth[static_cast<size_t>(v) * 224 + u] = 0.2f;
  *req.mutable_depth() = depth_image(depth);
  const auto hidden = render(req);
  EXPECT_EQ(hidden.masks(0).pixel_count(), 0u);
  EXPECT_EQ(hidden.masks(0).hidden_pixel_count(), g.pixel_count());
  EXPECT_EQ(cv::countNonZero(full_frame(hidden.masks(0), 224, 224, true) != full_frame(g, 224, 224)), 0);
  EXPECT_TRUE(hidden.masks(0).occluded());
  EXPECT_EQ(hidden.masks(0).visible_fraction(), 0.0);
  EXPECT_EQ(hidden.masks(1).SerializeAsString(), p.SerializeAsString());
  // A tolerance beyond the anchor's distance from the camera (0.5 m) hides nothing again.
  req.set_depth_tolerance_m(0.6);
  EXPECT_EQ(render(req).masks(0).pixel_count(), g.pixel_count());
  // DISK: the whole disk is hidden (its centre is), and FIXED applies the depth when it captures.
  req.clear_depth_tolerance_m();
  req.set_mode(v1::DISK);
  const auto disk = render(req);
  EXPECT_EQ(disk.masks(0).pixel_count(), 0u);
  EXPECT_GT(disk.masks(0).hidden_pixel_count(), 40u);
  req.set_mode(v1::FIXED);
  req.set_recapture_fixed(true);
  EXPECT_EQ(render(req).masks(0).SerializeAsString(), hidden.masks(0).SerializeAsString());
}

TEST_F(RenderTest, BadDepthOrHiddenPolicyNamesTheField) {
  v1::RenderMasksResponse out;
  auto req = request();
  std::vector<float> d(224 * 224, 1.0f);
  auto set_depth = [&](uint32_t w, uint32_t h, v1::Image::Encoding enc, const std::vector<float>& values) {
    req.mutable_depth()->set_width(w);
    req.mutable_depth()->set_height(h);
    req.mutable_depth()->set_encoding(enc);
    req.mutable_depth()->set_data(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(float));
  };
  set_depth(224, 224, v1::Image::RAW_DEPTH32F, d);
  EXPECT_TRUE(h().RenderMasks(req, &out).ok());
  set_depth(200, 224, v1::Image::RAW_DEPTH32F, std::vector<float>(200 * 224, 1.0f));
  EXPECT_STATUS(h().RenderMasks(req, &out), StatusCode::INVALID_ARGUMENT, "depth: 200x224 does not match camera");
  set_depth(224, 224, v1::Image::RAW_DEPTH32F, std::vector<float>(224 * 223, 1.0f));
  EXPECT_STATUS(h().RenderMasks(req, &out), StatusCode::INVALID_ARGUMENT, "depth.data");
  set_depth(224, 224, v1::Image::RAW_RGB8, d);
  EXPECT_STATUS(h().RenderMasks(req, &out), StatusCode::INVALID_ARGUMENT, "depth.encoding: RAW_RGB8");
  req.clear_depth();
  req.mutable_depth()->set_width(224);
  req.mutable_depth()->set_height(224);
  EXPECT_STATUS(h().RenderMasks(req, &out), StatusCode::INVALID_ARGUMENT, "depth.encoding");
  for (const auto& [value, needle] : {std::pair{std::numeric_limits<float>::quiet_NaN(), "pixel (17, 3) is nan"},
                                      std::pair{-0.5f, "pixel (17, 3) is -0.5 m"},
                                      std::pair{-std::numeric_limits<float>::infinity(), "pixel (17, 3) is -inf"}}) {
    std::vector<float> bad = d;
    bad[3 * 224 + 17] = value;
    set_depth(224, 224, v1::Image::RAW_DEPTH32F, bad);
    EXPECT_STATUS(h().RenderMasks(req, &out), StatusCode::INVALID_ARGUMENT, std::string("depth.data: ") + needle);
  }
  set_depth(224, 224, v1::Image::RAW_DEPTH32F, d);
  for (double tol : {-0.01, 2.0, std::numeric_limits<double>::quiet_NaN()}) {
    req.set_depth_tolerance_m(tol);
    EXPECT_STATUS(h().RenderMasks(req, &out), StatusCode::INVALID_ARGUMENT, "depth_tolerance_m");
  }
  req = request();
  req.set_hidden(static_cast<v1::HiddenPolicy>(9));
  EXPECT_STATUS(h().RenderMasks(req, &out), StatusCode::INVALID_ARGUMENT, "hidden: 9");
}

TEST_F(RenderTest, AnchorBehindTheCameraHasNoMask) {
  // Looking away from everything: masks are reported, empty, and centre_in_front is false.
  auto req = request();
  const pj::Vector3d eye = mask_camera_eye();
  *req.mutable_camera() = camera_proto(make_camera(eye, eye + (eye - kMugPosition)));
  const auto resp = render(req);
  ASSERT_EQ(resp.masks_size(), 2);
  for (const auto& m : resp.masks()) {
    EXPECT_EQ(m.pixel_count(), 0u);
    EXPECT_FALSE(m.centre_in_front());
    EXPECT_EQ(m.rle_runs_size(), 0);
  }
}

// ---- concurrency -------------------------------------------------------------------------------------------

TEST_F(RenderTest, ConcurrentRenderWhileWriting) {
  constexpr int kThreads = 4, kCalls = 50;
  std::atomic<int> failures{0}, masks_seen{0};
  std::atomic<bool> writer_done{false};
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      // Each thread its own stub over the shared channel.
      auto stub = v1::AnchorService::NewStub(h().channel());
      for (int i = 0; i < kCalls; ++i) {
        auto req = request();
        req.set_mode(i % 3 == 0 ? v1::DISK : v1::DECAL);
        if (i % 2) *req.add_object_poses() = object_state("mug", kMugPosition + pj::Vector3d(0, 0.001 * (i % 7), 0));
        if (t == 0) {
          req.mutable_rgb()->set_width(224);
          req.mutable_rgb()->set_height(224);
          req.mutable_rgb()->set_encoding(v1::Image::RAW_RGB8);
          req.mutable_rgb()->set_data(grey_frame(224, 224, 90));
        }
        Ctx ctx;
        v1::RenderMasksResponse resp;
        const Status s = stub->RenderMasks(&ctx, req, &resp);
        if (!s.ok() || resp.masks_size() < 1) {
          ++failures;
          continue;
        }
        masks_seen += resp.masks_size();
        for (const auto& m : resp.masks()) {
          uint64_t total = 0;
          for (uint32_t r : m.rle_runs()) total += r;
          if (m.pixel_count() > 0 && total != static_cast<uint64_t>(m.bbox().width()) * m.bbox().height()) ++failures;
        }
      }
    });
  }
  std::thread writer([&] {
    auto stub = v1::AnchorService::NewStub(h().channel());
    for (int i = 0; i < 20; ++i) {
      v1::CreateAnchorRequest req;
      req.set_scene_id("s");
      req.set_kind(i % 2 ? v1::PLACE : v1::GRASP);
      req.mutable_explicit_pose()->set_parent_object_id(i % 2 ? "table" : "mug");
      *req.mutable_explicit_pose()->mutable_t_parent_anchor() =
          i % 2 ? pose_at(0.15 + 0.01 * i, -0.1, 0) : pose_at(0.0, kMugRadius, 0.02 + 0.003 * i);
      v1::Anchor a;
      {
        Ctx ctx;
        if (!stub->CreateAnchor(&ctx, req, &a).ok()) ++failures;
      }
      v1::UpdateAnchorRequest up;
      up.set_anchor_id(a.anchor_id());
      up.set_radius_m(0.01 + 0.001 * i);
      up.set_active(i % 3 != 0);
      Ctx ctx;
      v1::Anchor u;
      if (!stub->UpdateAnchor(&ctx, up, &u).ok()) ++failures;
      v1::RaycastRequest ray;
      ray.set_scene_id("s");
      *ray.mutable_origin_world() = vec3(0.5, 0, 0.05);
      *ray.mutable_direction_world() = vec3(-1, 0, 0);
      Ctx rctx;
      v1::RaycastResponse hit;
      if (!stub->Raycast(&rctx, ray, &hit).ok() || !hit.hit() || hit.object_id() != "mug") ++failures;
    }
    writer_done = true;
  });
  for (auto& t : threads) t.join();
  writer.join();
  EXPECT_TRUE(writer_done);
  EXPECT_EQ(failures.load(), 0);
  EXPECT_GE(masks_seen.load(), kThreads * kCalls * 2);

  v1::ListAnchorsRequest list;
  list.set_scene_id("s");
  v1::ListAnchorsResponse listed;
  ASSERT_TRUE(h().ListAnchors(list, &listed).ok());
  EXPECT_EQ(listed.anchors_size(), 22);
  list.set_drawn_only(true);
  ASSERT_TRUE(h().ListAnchors(list, &listed).ok());
  EXPECT_EQ(listed.anchors_size(), 2 + 13);  // i % 3 == 0 (7 of 20) switched off
  const auto resp = render(request());
  EXPECT_EQ(resp.masks_size(), 15);
}

}  // namespace
}  // namespace spacevla::anchor_server::testing
