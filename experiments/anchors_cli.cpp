#include "anchors_cli.hpp"

#include <iomanip>
#include <iostream>
#include <memory>

#include "spacevla/loop/anchor_client.hpp"

namespace spacevla::experiments {

using loop::AnchorClient;

namespace {

struct AnchorsOptions {
  std::string server = "127.0.0.1:50051";
  std::string token;
  std::string scene;
  std::string kind = "grasp";
  std::string object;
  std::vector<double> position{0, 0, 0};
  std::vector<double> quaternion{1, 0, 0, 0};
  double radius_m = 0.02;
  std::string author;
  std::string anchor_id;
};

void print_anchor(const v1::Anchor& a) {
  std::cout << std::left << std::setw(20) << a.anchor_id() << std::setw(6) << (a.kind() == v1::GRASP ? "grasp" : "place")
            << std::setw(12) << (a.parent_object_id().empty() ? "(world)" : a.parent_object_id()) << std::right
            << std::fixed << std::setprecision(3) << " p_world (" << a.p_world().x() << ", " << a.p_world().y() << ", "
            << a.p_world().z() << ") r " << a.radius_m() << (a.active() ? "" : " inactive")
            << (a.retired() ? " retired" : "") << (a.author().empty() ? "" : "  by " + a.author()) << "\n";
}

}  // namespace

void add_anchors_command(CLI::App& app) {
  auto opts = std::make_shared<AnchorsOptions>();
  CLI::App* cmd = app.add_subcommand("anchors", "list, create and delete anchors on a running anchor server");
  cmd->add_option("--server", opts->server, "anchor server host:port")->capture_default_str();
  cmd->add_option("--token", opts->token, "bearer token (default: $SPACEVLA_TOKEN)")->envname("SPACEVLA_TOKEN");
  cmd->require_subcommand(1);
  using Stub = v1::AnchorService::Stub;

  CLI::App* scenes = cmd->add_subcommand("scenes", "list scenes and their objects");
  scenes->callback([opts] {
    AnchorClient client(opts->server, opts->token);
    const auto resp = client.call<v1::ListScenesRequest, v1::ListScenesResponse>("ListScenes", &Stub::ListScenes, {});
    for (const v1::Scene& s : resp.scenes()) {
      std::cout << s.scene_id() << "  stage " << v1::TaskStage_Name(s.stage()) << "  " << s.anchor_count() << " anchors  objects:";
      for (const auto& o : s.objects()) std::cout << " " << o.object_id();
      std::cout << "\n";
    }
  });

  CLI::App* list = cmd->add_subcommand("list", "list a scene's anchors");
  list->add_option("--scene", opts->scene, "scene id")->required();
  list->callback([opts] {
    AnchorClient client(opts->server, opts->token);
    v1::ListAnchorsRequest req;
    req.set_scene_id(opts->scene);
    const auto resp = client.call<v1::ListAnchorsRequest, v1::ListAnchorsResponse>("ListAnchors", &Stub::ListAnchors, req);
    for (const v1::Anchor& a : resp.anchors()) print_anchor(a);
    std::cout << resp.anchors_size() << " anchors\n";
  });

  CLI::App* create = cmd->add_subcommand("create", "create an anchor at an explicit pose in an object's (or the world) frame");
  create->add_option("--scene", opts->scene, "scene id")->required();
  create->add_option("--kind", opts->kind, "grasp or place")->check(CLI::IsMember({"grasp", "place"}))->capture_default_str();
  create->add_option("--object", opts->object, "parent object id (omit for the world frame)");
  create->add_option("--position", opts->position, "x y z in the parent frame, metres")->expected(3);
  create->add_option("--quaternion", opts->quaternion, "qw qx qy qz of the anchor frame in the parent frame")->expected(4);
  create->add_option("--radius", opts->radius_m, "radius, metres")->capture_default_str();
  create->add_option("--author", opts->author, "who placed it");
  create->callback([opts] {
    AnchorClient client(opts->server, opts->token);
    v1::CreateAnchorRequest req;
    req.set_scene_id(opts->scene);
    req.set_kind(opts->kind == "grasp" ? v1::GRASP : v1::PLACE);
    req.set_radius_m(opts->radius_m);
    req.set_author(opts->author);
    v1::ExplicitPlacement* p = req.mutable_explicit_pose();
    p->set_parent_object_id(opts->object);
    v1::Pose* pose = p->mutable_t_parent_anchor();
    pose->mutable_translation()->set_x(opts->position[0]);
    pose->mutable_translation()->set_y(opts->position[1]);
    pose->mutable_translation()->set_z(opts->position[2]);
    pose->mutable_rotation()->set_qw(opts->quaternion[0]);
    pose->mutable_rotation()->set_qx(opts->quaternion[1]);
    pose->mutable_rotation()->set_qy(opts->quaternion[2]);
    pose->mutable_rotation()->set_qz(opts->quaternion[3]);
    print_anchor(client.call<v1::CreateAnchorRequest, v1::Anchor>("CreateAnchor", &Stub::CreateAnchor, req));
  });

  CLI::App* del = cmd->add_subcommand("delete", "delete an anchor");
  del->add_option("--id", opts->anchor_id, "anchor id")->required();
  del->callback([opts] {
    AnchorClient client(opts->server, opts->token);
    v1::DeleteAnchorRequest req;
    req.set_anchor_id(opts->anchor_id);
    client.call<v1::DeleteAnchorRequest, v1::DeleteAnchorResponse>("DeleteAnchor", &Stub::DeleteAnchor, req);
    std::cout << "deleted " << opts->anchor_id << "\n";
  });
}

}  // namespace spacevla::experiments
