// spacevla: the project's command-line tool. Subcommands: demo (the main job), anchors (manage anchors
// on a running server). Later issues add collect, train, eval and report.
#include <CLI/CLI.hpp>

#include <iostream>

#include "anchor_client.hpp"
#include "anchors_cli.hpp"
#include "demo.hpp"

int main(int argc, char** argv) {
  using namespace spacevla::experiments;
  CLI::App app{"SpaceVLA: 3D grasp/place anchors re-projected into the images a VLA policy sees."};
  app.require_subcommand(1);

  DemoOptions demo;
  demo.assets_dir = SPACEVLA_ASSETS_DIR;
  std::vector<int> size{demo.width, demo.height};
  CLI::App* demo_cmd = app.add_subcommand(
      "demo", "anchor server + tabletop scene + ray-cast anchors, masks for an orbiting camera -> PNGs and a contact sheet");
  demo_cmd->add_option("--out", demo.out_dir, "output folder")->capture_default_str();
  demo_cmd->add_option("--frames", demo.frames, "frames around the orbit")->capture_default_str();
  demo_cmd->add_option("--size", size, "image width height, pixels")->expected(2)->capture_default_str();
  demo_cmd->add_option("--mode", demo.mode, "mask mode: decal (occlusion-aware), disk, or fixed (the paper's baseline)")
      ->check(CLI::IsMember({"decal", "disk", "fixed"}))
      ->capture_default_str();
  demo_cmd->add_option("--alpha", demo.alpha, "anchor colour blend weight in (0, 1]")->capture_default_str();
  demo_cmd->add_option("--server", demo.server, "use a running anchor server (host:port) instead of starting one");
  demo_cmd->add_option("--token", demo.token, "bearer token for --server")->envname("SPACEVLA_TOKEN");
  demo_cmd->add_option("--assets", demo.assets_dir, "asset folder")->capture_default_str();
  demo_cmd->callback([&] {
    demo.width = size[0];
    demo.height = size[1];
    run_demo(demo);
  });

  add_anchors_command(app);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const RpcError& e) {
    std::cerr << "spacevla: " << e.what() << std::endl;
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "spacevla: " << e.what() << std::endl;
    return 1;
  }
  return 0;
}
