// RAII ownership of MuJoCo models and data.
#pragma once

#include <mujoco/mujoco.h>

#include <memory>
#include <string>

namespace shelfpick::sim {

struct ModelDeleter {
  void operator()(mjModel* m) const { mj_deleteModel(m); }
};
struct DataDeleter {
  void operator()(mjData* d) const { mj_deleteData(d); }
};
using ModelPtr = std::unique_ptr<mjModel, ModelDeleter>;
using DataPtr = std::unique_ptr<mjData, DataDeleter>;

/// Sends MuJoCo's warnings to the log (spdlog, debug level) and turns its fatal errors into
/// Error, instead of its default MUJOCO_LOG.TXT in the working folder. Done once per process
/// (compile_mjcf calls it); safe from several threads.
void route_mujoco_messages();

/// Compile MJCF text into a model. Safe to call from several threads (MuJoCo's XML parser
/// keeps global state, so compilation is serialised). Throws Error on compile errors.
ModelPtr compile_mjcf(const std::string& xml);

/// A deep copy of a model (e.g. to modify masses for one extraction).
ModelPtr copy_model(const mjModel& m);

DataPtr make_data(const mjModel& m);

}  // namespace shelfpick::sim
