// shelfpick: one executable, one subcommand per pipeline job.

#include <algorithm>
#include <cstdio>
#include <iostream>
#include <vector>

#include "cli/commands.hpp"
#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "planner/plan_config.hpp"
#include "sim/model.hpp"

namespace shelfpick::cli {

void SettingsOptions::add(CLI::App& app, const std::vector<std::string>& sections) {
  std::string list;
  for (const auto& s : sections) list += (list.empty() ? "" : ", ") + s;
  app.add_option("--config", config_file,
                 "settings JSON: any of the sections " + list + " (see docs/formats.md)");
}

planner::PlannerConfig planner_settings(const std::string& file,
                                        const std::optional<double>& suction_mm) {
  planner::PlannerConfig pc = planner::front_end_config();
  if (!file.empty()) pc = planner::planner_config_from_file(file, pc);
  if (suction_mm) {
    if (!(*suction_mm > 0))
      throw Error("--suction-mm: must be > 0, got " + number_text(*suction_mm));
    pc.feasibility.suction_diameter = *suction_mm / 1000;
  }
  return pc;
}

void add_network_options(CLI::App& app, std::string& device, int& threads, std::string& precision) {
  app.add_option("--device", device, "cpu, cuda or cuda:N");
  app.add_option("--threads", threads, "CPU threads (0 = all)");
  app.add_option("--precision", precision,
                 "auto (bf16 where the CPU has native bf16, or CUDA), fp32 or bf16");
}

CLI::Validator at_least(long long min) {
  return CLI::Validator(
      [min](std::string& text) {
        long long value = 0;
        char tail = 0;
        if (std::sscanf(text.c_str(), "%lld%c", &value, &tail) != 1 || value < min)
          return "must be an integer >= " + std::to_string(min) + ", got '" + text + "'";
        return std::string();
      },
      ">=" + std::to_string(min));
}

const std::vector<std::string>& all_settings_sections() {
  static const std::vector<std::string> all = {
      "shelf", "material", "pile", "physics", "settle", "extraction", "camera", "labels", "noise"};
  return all;
}

GeneratorConfig SettingsOptions::load(const std::string& command,
                                      const std::vector<std::string>& applicable) {
  GeneratorConfig c;
  if (config_file.empty()) return c;
  const Json j = read_json_file(config_file);
  if (j.is_object())
    for (const auto& item : j.items()) {
      const bool known = std::count(all_settings_sections().begin(), all_settings_sections().end(),
                                    item.key()) > 0;
      if (known && !std::count(applicable.begin(), applicable.end(), item.key())) {
        std::string list;
        for (const auto& a : applicable) list += (list.empty() ? "" : ", ") + a;
        throw Error(config_file + ": section '" + item.key() + "' does not apply to " + command +
                    " (it applies: " + list + ")");
      }
      if (known) given.insert(item.key());
    }
  apply_settings(c, j, config_file);
  validate_settings(c);
  return c;
}

}  // namespace shelfpick::cli

int main(int argc, char** argv) {
  using namespace shelfpick;
  // MuJoCo's warnings go to the log at debug level (blow-ups are detected and counted as
  // "unstable"), not to stdout or MUJOCO_LOG.TXT.
  sim::route_mujoco_messages();
  CLI::App app{"shelfpick: plan bimanual shelf picking from collapse prediction"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "shelfpick 0.1.0");
  std::vector<cli::Command> commands = {
      cli::add_generate(app),  cli::add_segdata(app),  cli::add_train_segmenter(app),
      cli::add_scene(app),     cli::add_simulate(app), cli::add_render(app),
      cli::add_export(app),    cli::add_merge(app),    cli::add_pack(app),
      cli::add_train(app),     cli::add_evaluate(app), cli::add_plan(app),
      cli::add_calibrate(app), cli::add_demo(app),     cli::add_trial(app),
      cli::add_serve(app)};
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }
  try {
    for (auto& c : commands)
      if (c.app->parsed()) return c.run();
  } catch (const Error& e) {
    std::cerr << "shelfpick: error: " << e.what() << "\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "shelfpick: internal error: " << e.what() << "\n";
    return 1;
  }
  return 2;
}
