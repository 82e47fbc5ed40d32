// `spacevla demo`: the main job on embedded defaults. At this stage: start the anchor server, load a
// tabletop (table, mug, pot), place a grasp anchor on the mug handle and a place anchor on the table by
// ray-casting, then render masks for an orbiting camera and write overlay PNGs, a contact sheet and
// per-frame mask statistics.
#pragma once

#include <string>

namespace spacevla::experiments {

struct DemoOptions {
  std::string out_dir = "out/demo";
  std::string assets_dir;        // defaults to the source tree's assets/
  std::string server;            // host:port of a running anchor server; empty = start one in-process
  std::string token;             // bearer token for --server
  std::string mode = "decal";    // decal | disk | fixed
  int frames = 24;
  int width = 480;
  int height = 360;
  double alpha = 0.5;
  double grasp_radius_m = 0.015;
  double place_radius_m = 0.03;
};

// Returns the process exit code; throws on bad options or failed calls (messages say which).
int run_demo(const DemoOptions& options);

}  // namespace spacevla::experiments
