// The subcommands of the `shelfpick` executable. Each adds itself to the root app and
// returns what to run when it was chosen.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "dataset/config.hpp"

namespace shelfpick::planner {
struct PlannerConfig;
}

namespace shelfpick::cli {

struct Command {
  CLI::App* app;
  std::function<int()> run;
};

Command add_scene(CLI::App& root);
Command add_simulate(CLI::App& root);
Command add_render(CLI::App& root);
Command add_generate(CLI::App& root);
Command add_segdata(CLI::App& root);
Command add_merge(CLI::App& root);
Command add_pack(CLI::App& root);
Command add_export(CLI::App& root);
Command add_train(CLI::App& root);
Command add_train_segmenter(CLI::App& root);
Command add_evaluate(CLI::App& root);
Command add_plan(CLI::App& root);
Command add_calibrate(CLI::App& root);
Command add_demo(CLI::App& root);
Command add_trial(CLI::App& root);
Command add_serve(CLI::App& root);

/// Exit codes: 0 success, 1 error (bad input), 2 usage, 3 generate stopped early, 4 no safe
/// action (plan).
constexpr int kExitNoSafeAction = 4;

/// A CLI11 check that an option is an integer >= `min`, with a readable message
/// ("must be an integer >= 1, got '0'").
CLI::Validator at_least(long long min);

/// Planner settings as plan, serve, trial and demo take them (one set of defaults,
/// planner::PlannerConfig): the defaults, then the settings file if given (plan --config
/// format: segmentation, feasibility, ...), then --suction-mm if given (mm, > 0).
planner::PlannerConfig planner_settings(const std::string& file,
                                        const std::optional<double>& suction_mm);

/// --device, --threads and --precision of the commands that run the network (plan, serve).
void add_network_options(CLI::App& app, std::string& device, int& threads, std::string& precision);

/// Options shared by commands that need generator settings.
struct SettingsOptions {
  std::string config_file;  ///< --config: settings JSON (sections of dataset.json)
  /// --config, its help naming the sections this command applies (`sections`).
  void add(CLI::App& app, const std::vector<std::string>& sections);
  /// Defaults, then the --config file, every value checked. A section that `command` cannot
  /// apply (not in `applicable`) is an error naming the file, the section and the command.
  GeneratorConfig load(const std::string& command, const std::vector<std::string>& applicable);
  /// Whether the --config file gives this section (after load).
  bool gives(const std::string& section) const { return given.count(section) > 0; }
  std::set<std::string> given;
};
/// Every section of a settings file.
const std::vector<std::string>& all_settings_sections();

}  // namespace shelfpick::cli
