// Scripted expert (sim_backend/expert) on its own: the grasp it derives per affordance. Its closed-loop
// behaviour (clamps, determinism, full-task success, label == motion) runs through the episode runner
// and is tested with it, in tests/loop/expert_episode_test.cpp.
#include "spacevla/sim_backend/expert.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>

#include "spacevla/sim_backend/tabletop.hpp"

namespace sb = spacevla::sim_backend;

TEST(ScriptedExpert, GraspForUnknownAffordanceFails) {
  sb::TabletopSpec s;
  s.object = "mug";
  sb::MjModelPtr m = sb::load_tabletop(s);
  const sb::TabletopIndices idx = sb::TabletopIndices::find(m.get());
  EXPECT_THROW(sb::expert_grasp_for(m.get(), idx, "spout"), std::invalid_argument);
  const sb::ExpertGrasp rim = sb::expert_grasp_for(m.get(), idx, "rim");
  EXPECT_NEAR(std::abs(rim.closing_axis_object.x()), 1.0, 1e-9);  // across the wall (radial)
  const sb::ExpertGrasp handle = sb::expert_grasp_for(m.get(), idx, "handle");
  EXPECT_NEAR(std::abs(handle.closing_axis_object.y()), 1.0, 1e-9);  // across the vertical tube
}
