// `spacevla anchors ...`: list, create and delete anchors on a running anchor server.
#pragma once

#include <CLI/CLI.hpp>

namespace spacevla::experiments {

// Adds the `anchors` subcommand (with list / scenes / create / delete) to `app`.
void add_anchors_command(CLI::App& app);

}  // namespace spacevla::experiments
