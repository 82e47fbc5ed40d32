// Objects at rest stay at rest: with the robot holding still, no episode's object may move by itself
// (MuJoCo 2.2's box-box collider can push boxes resting face to face on the table top apart).
#include <gtest/gtest.h>

#include <cstdio>

#include "spacevla/sim_backend/simulator.hpp"

namespace spacevla::sim_backend {
namespace {

TEST(RestingObjects, StayPutWhileTheRobotHoldsStill) {
  SimOptions options;
  options.assets_dir = SPACEVLA_ASSETS_DIR;
  Simulator sim(options);
  int moved = 0, episodes = 0;
  for (const char* object : kTabletopObjects) {
    for (uint64_t seed = 1; seed <= 8; ++seed) {
      EpisodeConfig config;
      config.seed = seed;
      config.object = object;
      config.width = config.height = 16;
      const Eigen::Vector3d p0 = sim.reset(config).T_world_object.translation();
      double worst_m = 0;
      int worst_step = 0;
      for (int k = 1; k <= 80; ++k) {  // 8 s
        const Eigen::Vector3d p = sim.step({0, 0, 0, 0, 0, 0, 1}).T_world_object.translation();
        if ((p - p0).norm() > worst_m) {
          worst_m = (p - p0).norm();
          worst_step = k;
        }
      }
      ++episodes;
      if (worst_m > 0.005) {
        ++moved;
        ADD_FAILURE() << object << " seed " << seed << " moved " << worst_m << " m by itself (worst at step "
                      << worst_step << ")";
      }
    }
  }
  std::printf("%d of %d resting objects moved by themselves\n", moved, episodes);
}

}  // namespace
}  // namespace spacevla::sim_backend
