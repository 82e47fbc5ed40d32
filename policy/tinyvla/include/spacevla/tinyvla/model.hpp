// tinyvla: SpaceVLA's own small vision-language-action network (libtorch), trained on the 2-core CPU.
//
// In:  the anchor-marked RGB frame, area-downsampled to image_size² (features.hpp), with two CoordConv
//      channels; the instruction as word ids (instruction_vocab.hpp); proprioception (TCP position,
//      the first two columns of R_world_tcp, gripper opening, task stage; normalised, features.hpp).
// Out: a chunk of `chunk` future actions, each of the 7 dimensions as a distribution over OpenVLA's
//      255 action-bin centres on [-1, 1] (action_tokenizer.hpp): BOUNDS_Q99-normalised deltas, the
//      gripper's raw [0, 1] value. Decoded by expectation, so outputs mean what OpenVLA's would.
//
// Why this shape (robomimic / ACT's small-data habits, sized for 2 CPU cores):
//   * 4 strided convolutions with GroupNorm (batch statistics are noisy at batch 64 and meaningless at
//     inference), then a 1x1 convolution to `keypoints` maps and a spatial softmax: each map becomes an
//     expected (x, y) image position — where the green / blue marks, the gripper and the object are —
//     to sub-cell precision, which is what a reaching policy needs; a global average of the last
//     features adds appearance (which object, which way it faces).
//   * CoordConv channels let the first layers know absolute image position (the camera is fixed per
//     episode: a pixel's place says where on the table it is).
//   * The head predicts all chunk x 7 distributions from one 256-d code as a mixture of
//     `mixture_components` Gaussians per (step, dimension) — weight, mean, width — evaluated on the 255
//     bin centres and normalised over them (a discretised Gaussian mixture, log-softmax over the bins).
//     Why not free logits: a target 1.5 bins wide needs bin logits that differ by thousands, which a
//     freely parameterised decoder only reaches after many thousand steps (the first head, a low-rank
//     bin decoder, plateaued at 0.44 cm next-step error against 0.54 cm for standing still); a mixture
//     reaches any sharp target with its mean in [-1, 1], keeps the gripper's two modes, and is still a
//     distribution over OpenVLA's bins, decoded by expectation.
//   * Keypoints 0 and 1 may be supervised (trainer.hpp: keypoint_weight) to sit on the green (grasp)
//     and blue (place) marks: the network is told where the intent is instead of having to find a
//     3-pixel mark through the action loss alone.
//   * With use_depth, a sixth input channel carries the depth, and every keypoint also reads out a 3D
//     point: the attention-weighted mean over the feature cells of each cell's point (its centre ray,
//     from the training data's field of view, times the nearest depth in it; camera frame). Why: from
//     one static camera a mark's pixel fixes a ray, not a point; at 128² the grasp mark's keypoint is
//     0.5 cm off across the ray and its depth along it is guessed from appearance, which is where the
//     policy's last centimetre went (docs/DESIGN.md §3). With the point, "TCP minus target" is linear in
//     the features (the camera-to-world map of a static camera is one rigid transform).
//   * With fovea_size, a second, smaller encoder sees a fovea_size² window of the full-resolution frame
//     centred on the TCP's image (features.hpp cut_fovea: the measured TCP position projected through
//     the recording camera). Why: at 128² a pixel is 0.65 cm on the table and the TCP's keypoint sat
//     1.2 cm off, while the grasp needs ~4 mm; the window keeps the frame's own 0.37 cm pixels where the
//     fingers meet the mark, and its centre is the TCP exactly, so "where is the mark relative to the
//     gripper" is read off the window instead of inferred across the whole table. Its keypoints 0 / 1
//     may be supervised onto the grasp / place mark (in window coordinates), like the main ones.
//   * With mark_window_size (needs a fovea), a third encoder sees a window of the full-resolution frame
//     centred on the grasp mark as the frame shows it (its green pixels, features.hpp
//     mark_window_origin; after the grasp, on the TCP). It is the fovea's encoder with a second stride
//     (cells of 4 frame pixels, about a third of its cost) and its own weights: it is there to tell what the
//     mark is on, not to place the fingers. Why it was tried: a side grasp (pot and mug handles, the
//     thermos body) starts by tilting the tool at the controller's limit from the first step, so which
//     grasp the mark asks for is decided from the few 128² pixels around it, and the TCP's fovea is
//     elsewhere until the gripper arrives; the window shows the part under the mark at the frame's own
//     resolution from step 0. Measured, it did not change which side grasps start (docs/DESIGN.md §3):
//     the first-step decision fails on layouts, not on pixels.
#pragma once

#include <torch/torch.h>

#include <cstdint>

#include "spacevla/projection/camera.hpp"

namespace spacevla::tinyvla {

inline constexpr int kActionDims = 7;
inline constexpr int kBinCentres = 255;   // OpenVLA: 256 bin edges on [-1, 1], 255 centres
inline constexpr int kProprioDims = 11;   // features.hpp

struct TinyVlaConfig {
  int image_size = 128;   // input side, pixels (frames are area-downsampled to it)
  int channels1 = 16, channels2 = 32, channels3 = 64;
  int keypoints = 32;
  int chunk = 8;          // future actions predicted per step
  int hidden = 256;
  int mixture_components = 3;  // Gaussians per (chunk step, action dimension)
  int word_dim = 16;
  int vocab_size = 2;     // instruction_vocab.hpp: 0 padding, 1 unknown, then the words
  bool use_proprio = true;
  // Off (needs use_proprio): the TCP's orientation (features.hpp: the 6 rotation entries) goes in as its
  // training mean (zeros after standardisation) whatever it is, so the network must read the tool's
  // tilt and turn from the image. The question it answers: in the demonstrations the orientation reached so far predicts the
  // next rotation (a tilt under way goes on), so a network that sees it may learn the side grasp's
  // "tilt or not" from the first frame of each episode alone. Measured with the shipped recipe
  // (assets/policies/README.md): no better, and the near pots still do not tilt.
  bool proprio_orientation = true;
  // Initial spatial-softmax temperature, as log(scale) on the keypoint maps. At 0 (scale 1) the maps
  // of a fresh network are nearly flat over the 32 x 32 cells, every keypoint sits at the image centre
  // and the image pathway learns slowly; a larger scale starts the keypoints peaked.
  double keypoint_log_temperature = 0.0;
  // Depth input (features.hpp) and the 3D keypoints (above). The rays of the point map come from the
  // camera the data was recorded with: tan of half the horizontal / vertical field of view
  // (width / (2 fx), height / (2 fy)); a policy so trained assumes that camera at run time.
  bool use_depth = false;
  double tan_half_fov_x = 0, tan_half_fov_y = 0;
  // The TCP-centred fovea (above): 0 = none; else the window's side in pixels of the recording camera's
  // frame (fed at that size: no resampling), its keypoints, and that camera (its intrinsics give the frame
  // size a policy so trained requires; its pose, where the TCP appears: a static camera).
  int fovea_size = 0;
  int fovea_keypoints = 16;
  projection::Camera fovea_camera;
  // The grasp-mark window (above): 0 = none; else its side in frame pixels and its keypoints. Cut
  // from the fovea's camera's frames.
  int mark_window_size = 0;
  int mark_window_keypoints = 16;
};

// Channels of the fovea encoder's three convolutions (fixed: the window is small).
inline constexpr int kFoveaChannels1 = 16, kFoveaChannels2 = 32;

class TinyVlaNetImpl : public torch::nn::Module {
 public:
  explicit TinyVlaNetImpl(const TinyVlaConfig& config);

  // images: float (B, 3, S, S) in [0, 1]; proprio: float (B, kProprioDims), normalised; words: int64
  // (B, L), 0-padded. Returns log-probabilities (B, chunk, kActionDims, kBinCentres), normalised over the
  // bins. `keypoint_log_maps`, when given, receives each keypoint's log-softmax over the feature cells
  // (B, keypoints, H, W), with its gradient (the trainer's keypoint loss).
  torch::Tensor forward(const torch::Tensor& images, const torch::Tensor& proprio, const torch::Tensor& words,
                        torch::Tensor* keypoint_log_maps = nullptr) {
    return forward(images, torch::Tensor(), proprio, words, keypoint_log_maps);
  }
  // The same with depth_m, float (B, 1, S, S) metres along the optical axis (features.hpp: no surface
  // already kFarDepthM), which a use_depth network requires (std::invalid_argument without it) and
  // any other ignores.
  torch::Tensor forward(const torch::Tensor& images, const torch::Tensor& depth_m, const torch::Tensor& proprio,
                        const torch::Tensor& words, torch::Tensor* keypoint_log_maps = nullptr) {
    return forward(images, depth_m, torch::Tensor(), proprio, words, keypoint_log_maps);
  }
  // The same with the fovea, float (B, 3, F, F) in [0, 1], F = fovea_size, which a fovea network
  // requires (std::invalid_argument without it) and any other ignores. `fovea_log_maps` receives its
  // keypoints' log-softmax maps (B, fovea_keypoints, F/2, F/2).
  torch::Tensor forward(const torch::Tensor& images, const torch::Tensor& depth_m, const torch::Tensor& fovea,
                        const torch::Tensor& proprio, const torch::Tensor& words,
                        torch::Tensor* keypoint_log_maps = nullptr, torch::Tensor* fovea_log_maps = nullptr) {
    return forward(images, depth_m, fovea, torch::Tensor(), proprio, words, keypoint_log_maps, fovea_log_maps);
  }
  // The same with the mark window, float (B, 3, M, M) in [0, 1], M = mark_window_size, which a mark-window
  // network requires (std::invalid_argument without it) and any other ignores.
  torch::Tensor forward(const torch::Tensor& images, const torch::Tensor& depth_m, const torch::Tensor& fovea,
                        const torch::Tensor& mark_window, const torch::Tensor& proprio, const torch::Tensor& words,
                        torch::Tensor* keypoint_log_maps, torch::Tensor* fovea_log_maps);

  // The spatial-softmax keypoints of the last forward(), detached: (B, keypoints, 2) in image-normalised
  // coordinates (keypoint_xy_of_pixel), for pictures of what the network attends to.
  const torch::Tensor& last_keypoints() const { return keypoints_xy_; }
  // use_depth: each keypoint's 3D point of the last forward(), detached: (B, keypoints, 3), metres in
  // the camera frame (x right, y down, z along the optical axis).
  const torch::Tensor& last_points_cam() const { return points_cam_; }
  // fovea_size: the fovea's keypoints of the last forward(), detached: (B, fovea_keypoints, 2),
  // normalised coordinates of the window.
  const torch::Tensor& last_fovea_keypoints() const { return fovea_keypoints_xy_; }
  const TinyVlaConfig& config() const { return config_; }

 private:
  TinyVlaConfig config_;
  torch::nn::Sequential encoder_{nullptr};
  torch::nn::Conv2d keypoint_conv_{nullptr};
  torch::Tensor softmax_log_temperature_;
  torch::nn::Embedding words_{nullptr};
  torch::nn::Linear proprio_fc_{nullptr}, fc1_{nullptr}, fc2_{nullptr}, to_mixture_{nullptr};
  torch::Tensor mean_offsets_;               // (mixture_components,): spreads the components' initial means
  torch::Tensor proprio_mask_;               // (1, kProprioDims): 0 on what proprio_orientation withholds
  torch::Tensor coords_;                     // (1, 2, S, S) CoordConv channels
  torch::Tensor rays_;                       // use_depth: (1, 2, S, S) x / z and y / z of each pixel's ray
  torch::nn::Sequential fovea_encoder_{nullptr};
  torch::nn::Conv2d fovea_keypoint_conv_{nullptr};
  torch::Tensor fovea_coords_;               // (1, 2, F, F) CoordConv channels of the window
  torch::nn::Sequential mark_encoder_{nullptr};
  torch::nn::Conv2d mark_keypoint_conv_{nullptr};
  torch::Tensor mark_coords_;                // (1, 2, M, M)
  torch::Tensor keypoints_xy_;
  torch::Tensor points_cam_;
  torch::Tensor fovea_keypoints_xy_;
};
TORCH_MODULE(TinyVlaNet);

// The value of each bin centre, (kBinCentres,) float: OpenVLA's centres on [-1, 1].
torch::Tensor bin_centres();

// Image-normalised coordinates, the keypoints' frame: pixel centre u of a w-pixel-wide image (u = 0 at
// the left pixel's centre) -> 2 (u + 0.5) / w - 1, so -1 / +1 are the image's outer edges, whatever its
// resolution; y likewise, down.
inline double keypoint_xy_of_pixel(double u_px, int size_px) { return 2.0 * (u_px + 0.5) / size_px - 1.0; }

// The image-normalised coordinates of the centres of `cells` feature cells across an image side: cell
// i spans pixels [i S / cells, (i + 1) S / cells), its centre is at 2 (i + 0.5) / cells - 1. (cells,) float.
torch::Tensor keypoint_cell_centres(int64_t cells);

// Expected value per (step, dimension) of logits (..., kBinCentres) -> (...,).
torch::Tensor decode_expectation(const torch::Tensor& logits);

// Soft targets: for values (..., ) in [-1, 1], a Gaussian over the bin centres with sigma_bins bin widths,
// normalised (..., kBinCentres). sigma_bins 0: one-hot on the nearest centre.
torch::Tensor gaussian_bin_targets(const torch::Tensor& values, double sigma_bins);

}  // namespace spacevla::tinyvla
