#include "sim/model.hpp"

#include <spdlog/spdlog.h>

#include <cstring>
#include <mutex>

#include "common/error.hpp"

namespace shelfpick::sim {

namespace {

/// Owns a heap-allocated mjVFS (the struct is several MB) and its files.
struct Vfs {
  Vfs() : vfs(std::make_unique<mjVFS>()) { mj_defaultVFS(vfs.get()); }
  ~Vfs() { mj_deleteVFS(vfs.get()); }
  Vfs(const Vfs&) = delete;
  Vfs& operator=(const Vfs&) = delete;
  std::unique_ptr<mjVFS> vfs;
};

std::mutex& parser_mutex() {
  static std::mutex m;  // guards MuJoCo's global XML parser state (mj_loadXML)
  return m;
}

}  // namespace

void route_mujoco_messages() {
  static std::once_flag once;  // MuJoCo's handlers are process-wide function pointers
  std::call_once(once, [] {
    // Warnings (e.g. "Nan, Inf or huge value in QACC": an unstable step, which the simulator
    // detects and counts itself) at debug level; without a handler MuJoCo appends them to
    // MUJOCO_LOG.TXT in the working folder and prints them on stdout.
    mju_user_warning = [](const char* msg) { spdlog::debug("MuJoCo: {}", msg); };
    // Fatal errors: MuJoCo would print, write MUJOCO_LOG.TXT and exit; an Error instead.
    mju_user_error = [](const char* msg) {
      spdlog::error("MuJoCo: {}", msg);
      throw Error(std::string("MuJoCo: ") + msg);
    };
  });
}

ModelPtr compile_mjcf(const std::string& xml) {
  route_mujoco_messages();
  Vfs vfs;
  const char* name = "shelfpick_scene.xml";
  if (mj_makeEmptyFileVFS(vfs.vfs.get(), name, static_cast<int>(xml.size())) != 0)
    throw Error("MuJoCo: cannot create in-memory model file");
  const int idx = mj_findFileVFS(vfs.vfs.get(), name);
  std::memcpy(vfs.vfs->filedata[idx], xml.data(), xml.size());
  char error[1000] = "";
  mjModel* m = nullptr;
  {
    std::lock_guard<std::mutex> lock(parser_mutex());
    m = mj_loadXML(name, vfs.vfs.get(), error, sizeof error);
  }
  if (!m) throw Error(std::string("MuJoCo could not compile the scene: ") + error);
  return ModelPtr(m);
}

ModelPtr copy_model(const mjModel& m) {
  mjModel* c = mj_copyModel(nullptr, &m);
  if (!c) throw Error("MuJoCo: out of memory copying a model");
  return ModelPtr(c);
}

DataPtr make_data(const mjModel& m) {
  mjData* d = mj_makeData(&m);
  if (!d) throw Error("MuJoCo: out of memory allocating simulation data");
  return DataPtr(d);
}

}  // namespace shelfpick::sim
