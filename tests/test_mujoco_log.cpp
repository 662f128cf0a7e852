// MuJoCo's messages go to the project's log (spdlog), never to MUJOCO_LOG.TXT in the working
// folder, and its fatal errors become Error (issue 19). The warning is a real one: MuJoCo
// checks every step for NaN velocities ("Nan, Inf or huge value in QVEL"), resets the state
// and warns.
#include <gtest/gtest.h>
#include <mujoco/mujoco.h>
#include <spdlog/sinks/ostream_sink.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <sstream>

#include "common/error.hpp"
#include "sim/model.hpp"

namespace shelfpick {
namespace {

namespace fs = std::filesystem;

/// Runs `body` with the working folder in a fresh temporary folder and the default logger
/// writing (at debug level) into `log`; restores both after.
template <class F>
void in_fresh_folder_with_log(std::ostringstream& log, const F& body) {
  const fs::path dir = fs::temp_directory_path() / ("mujoco_log_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const fs::path cwd = fs::current_path();
  const auto previous = spdlog::default_logger();
  auto logger = std::make_shared<spdlog::logger>(
      "test", std::make_shared<spdlog::sinks::ostream_sink_st>(log));
  logger->set_level(spdlog::level::debug);
  fs::current_path(dir);
  spdlog::set_default_logger(logger);
  body(dir);
  spdlog::set_default_logger(previous);
  fs::current_path(cwd);
  fs::remove_all(dir);
}

TEST(MujocoLog, AnUnstableStepIsLoggedNotWrittenToAFile) {
  std::ostringstream log;
  in_fresh_folder_with_log(log, [](const fs::path& dir) {
    sim::ModelPtr m = sim::compile_mjcf(
        "<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>");
    sim::DataPtr d = sim::make_data(*m);
    d->qvel[0] = std::nan("");
    mj_step(m.get(), d.get());
    EXPECT_FALSE(fs::exists(dir / "MUJOCO_LOG.TXT"));
  });
  EXPECT_NE(log.str().find("MuJoCo: Nan, Inf or huge value in QVEL"), std::string::npos)
      << log.str();
}

TEST(MujocoLog, AFatalErrorIsAnErrorNotAnExit) {
  std::ostringstream log;
  in_fresh_folder_with_log(log, [](const fs::path& dir) {
    sim::route_mujoco_messages();
    EXPECT_THROW(mju_error("a test error"), Error);
    EXPECT_FALSE(fs::exists(dir / "MUJOCO_LOG.TXT"));
  });
  EXPECT_NE(log.str().find("MuJoCo: a test error"), std::string::npos) << log.str();
}

}  // namespace
}  // namespace shelfpick
