#include "train.hpp"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "closed_loop.hpp"
#include "progress.hpp"
#include "spacevla/tinyvla/tinyvla_policy.hpp"
#include "spacevla/tinyvla/checkpoint.hpp"
#include "spacevla/tinyvla/dataset.hpp"
#include "spacevla/tinyvla/training_memory.hpp"

namespace spacevla::experiments {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

json record_json(const tinyvla::EpochRecord& r) {
  json j = {{"epoch", r.epoch},
            {"round", r.round},
            {"train_loss", r.train_loss},
            {"train_keypoint_loss", r.train_keypoint_loss},
            {"val_loss", r.val_loss},
            {"translation_error_cm", r.translation_error_cm},
            {"grasp_error_cm", r.grasp_error_cm},
            {"place_error_cm", r.place_error_cm},
            {"grasp_mark_error_px", r.grasp_mark_error_px},
            {"place_mark_error_px", r.place_mark_error_px},
            {"tcp_keypoint_error_px", r.tcp_keypoint_error_px},
            {"fovea_grasp_mark_error_px", r.fovea_grasp_mark_error_px},
            {"samples_per_s", r.samples_per_s},
            {"elapsed_s", r.elapsed_s},
            {"learning_rate", r.learning_rate},
            {"train_frames", r.train_frames}};
  if (r.closed_loop_success) j["closed_loop_success"] = *r.closed_loop_success;
  return j;
}

void write_json(const fs::path& path, const json& j) {
  const fs::path tmp = path.string() + ".tmp";
  {
    std::ofstream out(tmp);
    out << j.dump(1) << "\n";
  }
  fs::rename(tmp, path);
}

}  // namespace

void write_loss_curve(const std::vector<tinyvla::EpochRecord>& history, const std::string& png_path) {
  const int W = 900, H = 420, left = 70, right = 20, top = 40, bottom = 50;
  cv::Mat3b img(H, W, cv::Vec3b(255, 255, 255));
  if (history.empty()) {
    cv::imwrite(png_path, img);
    return;
  }
  // Two panels: losses (left), event-level errors in cm (right).
  const int panel_w = (W - left - right - 60) / 2;
  auto draw_panel = [&](int x0, const std::string& title, const std::vector<std::pair<std::string, std::vector<double>>>& series,
                        const std::vector<cv::Scalar>& colours) {
    double lo = 1e30, hi = -1e30;
    for (const auto& [name, v] : series)
      for (double x : v) {
        lo = std::min(lo, x);
        hi = std::max(hi, x);
      }
    if (hi <= lo) hi = lo + 1;
    lo = std::min(lo, 0.0);
    const int y0 = top, h = H - top - bottom;
    cv::rectangle(img, {x0, y0}, {x0 + panel_w, y0 + h}, cv::Scalar(180, 180, 180));
    cv::putText(img, title, {x0, y0 - 12}, cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
    for (int t = 0; t <= 4; ++t) {
      const double v = lo + (hi - lo) * t / 4;
      const int y = y0 + h - static_cast<int>(h * t / 4.0);
      char buf[32];
      std::snprintf(buf, sizeof buf, "%.3g", v);
      cv::putText(img, buf, {x0 - 55, y + 4}, cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar(80, 80, 80), 1, cv::LINE_AA);
      cv::line(img, {x0, y}, {x0 + panel_w, y}, cv::Scalar(235, 235, 235));
    }
    const std::size_t n = history.size();
    for (std::size_t s = 0; s < series.size(); ++s) {
      const auto& v = series[s].second;
      cv::Point prev;
      for (std::size_t i = 0; i < v.size(); ++i) {
        const int x = x0 + (n > 1 ? static_cast<int>(panel_w * double(i) / double(n - 1)) : panel_w / 2);
        const int y = y0 + h - static_cast<int>(h * (v[i] - lo) / (hi - lo));
        cv::Point p(x, y);
        if (i > 0) cv::line(img, prev, p, colours[s], 2, cv::LINE_AA);
        cv::circle(img, p, 3, colours[s], cv::FILLED, cv::LINE_AA);
        prev = p;
      }
      cv::putText(img, series[s].first, {x0 + 10, y0 + 18 + 16 * static_cast<int>(s)}, cv::FONT_HERSHEY_SIMPLEX, 0.45,
                  colours[s], 1, cv::LINE_AA);
    }
    cv::putText(img, "epoch 1.." + std::to_string(n), {x0 + panel_w / 2 - 40, H - 15}, cv::FONT_HERSHEY_SIMPLEX, 0.45,
                cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  };
  std::vector<double> train, val, grasp, place, next;
  for (const auto& r : history) {
    train.push_back(r.train_loss);
    val.push_back(r.val_loss);
    grasp.push_back(r.grasp_error_cm);
    place.push_back(r.place_error_cm);
    next.push_back(r.translation_error_cm);
  }
  // Colours are BGR (cv::imwrite).
  draw_panel(left, "loss (soft cross-entropy per dim)", {{"train", train}, {"val", val}},
             {cv::Scalar(200, 120, 0), cv::Scalar(0, 100, 230)});
  draw_panel(left + panel_w + 60 + 10, "val action error, cm", {{"grasp event", grasp}, {"place event", place}, {"next step", next}},
             {cv::Scalar(60, 160, 40), cv::Scalar(200, 60, 40), cv::Scalar(120, 120, 120)});
  cv::imwrite(png_path, img);
}

namespace {
tinyvla::FoveaLoad fovea_load(const TrainCommandOptions& o) {
  return {o.model.fovea_size, o.model.fovea_size > 0 ? std::max(0, o.fovea_shift_px) : 0, o.model.mark_window_size};
}
}  // namespace

int run_train(const TrainCommandOptions& o) {
  if (o.model.mark_window_size > 0 && o.model.fovea_size <= 0) {
    std::cerr << "spacevla train: --mark-window needs --fovea (the window falls back to the TCP's image)\n";
    return 2;
  }
  // A third more steps in the same budget: each step's tensors reuse the last step's memory instead of
  // fresh pages from the kernel (training_memory.hpp, measured there).
  if (!tinyvla::keep_freed_memory_for_reuse())
    std::cerr << "spacevla train: the C library refused the heap settings; training runs, slower\n";
  torch::set_num_threads(std::max(1, o.threads));
  tinyvla::LoadedDataset data;
  const auto t0 = std::chrono::steady_clock::now();
  try {
    std::unique_ptr<Progress> progress;
    data = tinyvla::load_dataset(
        o.data_dir, o.model.image_size, o.threads,
        [&](int done, int total) {
          if (o.quiet) return;
          if (!progress) progress = std::make_unique<Progress>("load", total, 0);
          progress->advance();
          (void)done;
        },
        o.model.use_depth, fovea_load(o));
    if (progress) progress->finish();
  } catch (const tinyvla::DatasetError& e) {
    std::cerr << "spacevla train: " << e.what() << "\n";
    return 2;
  }
  const double load_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::fprintf(stderr, "loaded %zu train / %zu val frames of %zu episodes from %s in %.0f s (key \"%s\")\n",
               data.frames(true), data.frames(false), data.episodes.size(), o.data_dir.c_str(), load_s,
               data.unnorm_key.c_str());
  const fs::path out(o.out_dir);
  fs::create_directories(out);
  tinyvla::Trainer trainer(o.model, std::move(data), o.train.seed);
  if (!o.init_dir.empty()) {
    try {
      trainer.load_weights(tinyvla::load_checkpoint(o.init_dir));
    } catch (const std::exception& e) {
      std::cerr << "spacevla train: " << e.what() << "\n";
      return 2;
    }
    std::fprintf(stderr, "starting from the weights of %s\n", o.init_dir.c_str());
  }
  double best_score = 1e30;
  int best_epoch = 0;
  json log = {{"command", "spacevla train"},
              {"data", o.data_dir},
              {"init", o.init_dir},
              {"model", tinyvla::config_to_json(trainer.checkpoint().config)},
              {"options",
               {{"epochs", o.train.epochs},
                {"budget_minutes", o.train.budget_minutes},
                {"batch", o.train.batch},
                {"learning_rate", o.train.learning_rate},
                {"final_learning_rate", o.train.final_learning_rate},
                {"weight_decay", o.train.weight_decay},
                {"shift_px", o.train.shift_px},
                {"fovea_shift_px", fovea_load(o).margin},
                {"keypoint_weight", o.train.keypoint_weight},
                {"brightness", o.train.brightness},
                {"contrast", o.train.contrast},
                {"sigma_bins", o.train.sigma_bins},
                {"gripper_change_weight", o.train.gripper_change_weight},
                {"tilt_weight", o.train.tilt_weight},
                {"seed", o.train.seed},
                {"threads", o.threads}}},
              {"train_frames", trainer.data().frames(true)},
              {"val_frames", trainer.data().frames(false)},
              {"load_s", load_s}};
  const std::size_t parameters = [&] {
    std::size_t n = 0;
    for (const auto& p : trainer.net()->parameters()) n += static_cast<std::size_t>(p.numel());
    return n;
  }();
  log["parameters"] = parameters;
  if (o.model.mark_window_size > 0) {
    // The pixel-found grasp mark against annotations.json's (features.hpp grasp_mark_centre_px).
    const tinyvla::MarkWindowCheck c = trainer.data().mark_check();
    const double mean_px = c.both > 0 ? c.offset_sum_px / double(c.both) : -1.0;
    log["mark_window_check"] = {{"frames_found_and_annotated", c.both},
                                {"mean_offset_px", mean_px},
                                {"max_offset_px", c.offset_max_px},
                                {"frames_found_only", c.found_only},
                                {"frames_annotated_only", c.annotated_only}};
    std::fprintf(stderr,
                 "mark window: grasp mark found in %ld annotated frames (centre %.2f px from the annotation on "
                 "average, at most %.1f), found without an annotated mark in %ld, not found in %ld annotated\n",
                 c.both, mean_px, c.offset_max_px, c.found_only, c.annotated_only);
  }
  std::fprintf(stderr, "tinyvla: %zu parameters, %dx%d input, chunk %d\n", parameters, o.model.image_size,
               o.model.image_size, o.model.chunk);
  // The held-out episodes' seeds (closed-loop evaluation), whether the data is marked (closed-loop
  // runs then mark their frames too) and the expert that recorded it (DAgger's labeller), from the manifest.
  const DatasetLoopSettings dataset_loop = [&] {
    std::ifstream in(fs::path(o.data_dir) / "dataset.json");
    return loop_settings_from_manifest(json::parse(in), static_cast<std::size_t>(std::max(0, o.eval_episodes)));
  }();
  const std::vector<uint64_t>& val_seeds = dataset_loop.val_seeds;
  auto closed_loop_options = [&](std::vector<uint64_t> seeds, int max_steps) {
    ClosedLoopOptions c;
    c.seeds = std::move(seeds);
    c.max_steps = max_steps;
    c.anchors = dataset_loop.anchors;
    c.labeller_step_m = dataset_loop.labeller_step_m;
    c.labeller_place_tolerance_m = dataset_loop.labeller_place_tolerance_m;
    if (!o.assets_dir.empty()) c.assets_dir = o.assets_dir;
    c.workers = o.workers;
    // The closed loop renders the frames the data was recorded at (a fovea is cut from them 1:1).
    if (const auto& cam = trainer.data().camera) {
      c.width = cam->intrinsics.width;
      c.height = cam->intrinsics.height;
    }
    return c;
  };
  auto policy_factory = [&]() -> PolicyFactory {
    auto snapshot = std::make_shared<tinyvla::Checkpoint>(trainer.snapshot());
    const int threads = std::max(1, o.threads / std::max(1, o.workers));
    return [snapshot, threads]() -> std::unique_ptr<policy::Policy> {
      tinyvla::TinyVlaPolicyOptions po;
      po.threads = threads;
      // Each worker's policy has its own network: the ensemble state and the forward pass are per copy.
      return std::make_unique<tinyvla::TinyVlaPolicy>(tinyvla::clone_checkpoint(*snapshot), po);
    };
  };
  json closed_loop_log = json::array();
  auto evaluate = [&](tinyvla::EpochRecord& r) {
    if (val_seeds.empty()) return;
    std::unique_ptr<Progress> bar;
    if (!o.quiet) bar = std::make_unique<Progress>("closed loop", static_cast<int>(val_seeds.size()), 0);
    const ClosedLoopSummary s = run_closed_loop(policy_factory(), closed_loop_options(val_seeds, 300),
                                                [&](const ClosedLoopEpisode& e) {
                                                  if (bar) bar->advance(e.full_success ? "success" : e.end_reason);
                                                });
    if (bar) bar->finish();
    torch::set_num_threads(std::max(1, o.threads));
    r.closed_loop_success = s.success_rate();
    json episodes = json::array();
    for (const auto& e : s.episodes) episodes.push_back(episode_json(e));
    closed_loop_log.push_back({{"epoch", r.epoch}, {"round", r.round}, {"full_success", s.full_successes()},
                               {"grasp_success", s.grasp_successes()}, {"episodes", s.episodes.size()},
                               {"per_episode", episodes}});
    std::fprintf(stderr, "closed loop after epoch %d (round %d): full task %d/%zu, grasp %d/%zu\n", r.epoch, r.round,
                 s.full_successes(), s.episodes.size(), s.grasp_successes(), s.episodes.size());
  };
  auto on_epoch = [&](tinyvla::EpochRecord& r) {
    if (r.last_of_call) evaluate(r);  // closed loop once per training call: it costs minutes
    tinyvla::Checkpoint ck = trainer.checkpoint();
    ck.training = record_json(r);
    tinyvla::save_checkpoint(ck, (out / "last").string());
    // Closed-loop success first (when measured), validation loss second.
    const double score = r.closed_loop_success ? -*r.closed_loop_success * 1000.0 + r.val_loss
                                               : (val_seeds.empty() ? r.val_loss : 1e20);
    if (score < best_score || best_epoch == 0) {
      best_score = score;
      best_epoch = r.epoch;
      tinyvla::save_checkpoint(ck, (out / "best").string());
    }
    std::fprintf(stderr,
                 "%sepoch %d  train %.4f  val %.4f  next-step %.3f cm  grasp %.3f cm  place %.3f cm  keypoints %.1f / %.1f / %.1f px  "
                 "%s%.0f samples/s%s\n",
                 o.quiet ? "" : "\r\033[K", r.epoch, r.train_loss, r.val_loss, r.translation_error_cm, r.grasp_error_cm,
                 r.place_error_cm, r.grasp_mark_error_px, r.place_mark_error_px, r.tcp_keypoint_error_px,
                 r.fovea_grasp_mark_error_px >= 0
                     ? ("fovea " + std::to_string(r.fovea_grasp_mark_error_px).substr(0, 4) + " px  ").c_str()
                     : "",
                 r.samples_per_s, best_epoch == r.epoch ? "  (best)" : "");
    json epochs = json::array();
    for (const auto& h : trainer.history()) epochs.push_back(record_json(h));
    epochs.push_back(record_json(r));
    log["epochs"] = epochs;
    log["best_epoch"] = best_epoch;
    log["closed_loop"] = closed_loop_log;
    write_json(out / "training.json", log);
    std::vector<tinyvla::EpochRecord> all = trainer.history();
    all.push_back(r);
    write_loss_curve(all, (out / "loss_curve.png").string());
  };
  auto on_progress = [&](const tinyvla::TrainProgress& p) {
    if (o.quiet) return;
    std::fprintf(stderr, "\r\033[Ktrain epoch %d/%d  step %ld/%ld  loss %.4f  %.0f samples/s  ETA %s", p.epoch, p.epochs,
                 p.step, p.steps, p.loss, p.samples_per_s, Progress::format_duration(p.eta_s).c_str());
    std::fflush(stderr);
  };
  trainer.train(o.train, on_epoch, on_progress);
  json dagger_log = json::array();
  for (int round = 1; round <= o.dagger_rounds; ++round) {
    DaggerOptions d;
    std::vector<uint64_t> seeds;
    for (int i = 0; i < o.dagger_episodes; ++i)
      seeds.push_back(o.dagger_seed + static_cast<uint64_t>(round) * 10000 + static_cast<uint64_t>(i));
    d.rollout = closed_loop_options(seeds, o.dagger_max_steps);
    d.image_size = o.model.image_size;
    d.depth = o.model.use_depth;
    d.fovea = fovea_load(o);
    std::unique_ptr<Progress> bar;
    if (!o.quiet) bar = std::make_unique<Progress>("dagger r" + std::to_string(round), o.dagger_episodes, 0);
    ClosedLoopSummary rollouts;
    auto episodes = collect_dagger(policy_factory(), d, "r" + std::to_string(round), &rollouts,
                                   [&](const ClosedLoopEpisode& e) {
                                     if (bar) bar->advance(e.full_success ? "success" : e.end_reason);
                                   });
    if (bar) bar->finish();
    torch::set_num_threads(std::max(1, o.threads));
    std::size_t added = 0;
    for (auto& e : episodes) {
      added += e.images.size();
      trainer.add_episode(std::move(e));
    }
    std::fprintf(stderr, "dagger round %d: policy rollouts %d/%d full task; %zu expert-labelled frames added (%zu in all)\n",
                 round, rollouts.full_successes(), o.dagger_episodes, added, trainer.data().frames(true));
    dagger_log.push_back({{"round", round}, {"rollout_full_success", rollouts.full_successes()},
                          {"rollouts", o.dagger_episodes}, {"frames_added", added},
                          {"train_frames", trainer.data().frames(true)}});
    log["dagger"] = dagger_log;
    trainer.set_round(round);
    tinyvla::TrainOptions more = o.train;
    more.epochs = o.dagger_epochs;
    more.learning_rate = o.train.learning_rate * 0.3;
    more.budget_minutes = 0;
    trainer.train(more, on_epoch, on_progress);
  }
  std::fprintf(stderr, "best epoch %d -> %s\n", best_epoch, (out / "best").string().c_str());
  return 0;
}

}  // namespace spacevla::experiments
