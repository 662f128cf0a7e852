#include "model/model_file.hpp"

#include <torch/script.h>
#include <zlib.h>

#include <sstream>

#include "common/atomic_file.hpp"
#include "common/error.hpp"

namespace shelfpick::model {

namespace {

constexpr const char* kFormat = "shelfpick-model";
/// Version 2 adds "checksum"; version 1 files (no checksum) still load.
constexpr std::int64_t kVersion = 2;

/// Parameters and buffers in a fixed order, by their module path names.
std::vector<std::pair<std::string, torch::Tensor>> named_state(CollapseNet& net) {
  std::vector<std::pair<std::string, torch::Tensor>> out;
  for (const auto& p : net->named_parameters()) out.emplace_back(p.key(), p.value());
  for (const auto& b : net->named_buffers()) out.emplace_back(b.key(), b.value());
  return out;
}

std::string shape_string(const torch::Tensor& t) {
  std::string s = "[";
  for (std::int64_t i = 0; i < t.dim(); ++i) s += (i ? ", " : "") + std::to_string(t.size(i));
  return s + "]";
}

/// CRC-32 (zlib) of the architecture text and of every tensor's name, type and bytes, in order:
/// a flipped bit anywhere in the weights changes it.
std::int64_t checksum(const std::string& config_text,
                      const std::vector<std::pair<std::string, torch::Tensor>>& state) {
  uLong crc = crc32(0L, Z_NULL, 0);
  auto add = [&](const void* data, std::size_t n) {
    const auto* p = static_cast<const Bytef*>(data);
    while (n > 0) {
      const uInt chunk = static_cast<uInt>(std::min<std::size_t>(n, 1u << 30));
      crc = crc32(crc, p, chunk);
      p += chunk, n -= chunk;
    }
  };
  add(config_text.data(), config_text.size());
  for (const auto& [name, tensor] : state) {
    add(name.data(), name.size());
    const torch::Tensor t = tensor.detach().to(torch::kCPU).contiguous();
    const auto type = static_cast<std::int32_t>(t.scalar_type());
    add(&type, sizeof type);
    add(t.data_ptr(), t.numel() * t.element_size());
  }
  return static_cast<std::int64_t>(crc);
}

}  // namespace

void write_model(CollapseNet& net, torch::serialize::OutputArchive& archive) {
  archive.write("format", c10::IValue(std::string(kFormat)));
  archive.write("version", c10::IValue(kVersion));
  const std::string config_text = to_json(net->config()).dump();
  archive.write("config", c10::IValue(config_text));
  const auto state = named_state(net);
  archive.write("checksum", c10::IValue(checksum(config_text, state)));
  c10::List<std::string> names;
  for (const auto& [name, t] : state) names.push_back(name);
  archive.write("tensor_names", c10::IValue(names));
  torch::NoGradGuard no_grad;
  for (std::size_t i = 0; i < state.size(); ++i)
    archive.write("t" + std::to_string(i), state[i].second.detach().to(torch::kCPU), true);
}

void save_model(CollapseNet& net, const std::filesystem::path& path) {
  torch::serialize::OutputArchive archive;
  write_model(net, archive);
  std::ostringstream bytes;
  archive.save_to(bytes);
  write_file_atomic(path, bytes.str());
}

std::filesystem::path resolve_model_path(const std::filesystem::path& path) {
  if (!std::filesystem::is_directory(path)) return path;
  const std::filesystem::path inside = path / "best.model";
  if (!std::filesystem::is_regular_file(inside))
    throw Error("model folder " + path.string() + ": holds no best.model");
  return inside;
}

CollapseNet load_model(const std::filesystem::path& given) {
  const std::filesystem::path path = resolve_model_path(given);
  const std::string where = "model file " + path.string();
  if (!std::filesystem::is_regular_file(path)) throw Error(where + ": no such file");
  const std::string bytes = read_file(path);
  torch::serialize::InputArchive archive;
  try {
    std::istringstream in(bytes);
    archive.load_from(in);
  } catch (const c10::Error&) {
    throw Error(where + ": not a LibTorch archive (not a shelfpick model, or corrupt)");
  }
  return read_model(archive, where);
}

CollapseNet read_model(torch::serialize::InputArchive& archive, const std::string& where) {
  c10::IValue format, version, config_text, names, stored_sum;
  if (!archive.try_read("format", format) || !format.isString() || format.toStringRef() != kFormat)
    throw Error(where + ": not a shelfpick model (no \"format\": \"shelfpick-model\")");
  if (!archive.try_read("version", version) || !version.isInt() || version.toInt() < 1 ||
      version.toInt() > kVersion)
    throw Error(where + ": unsupported model file version");
  const bool has_sum = version.toInt() >= 2;
  if (has_sum && (!archive.try_read("checksum", stored_sum) || !stored_sum.isInt()))
    throw Error(where + ": no checksum (a version-2 model file must carry one)");
  if (!archive.try_read("config", config_text) || !config_text.isString())
    throw Error(where + ": no architecture config");
  const ModelConfig config =
      model_config_from_json(parse_json(config_text.toStringRef(), where), where + ": config");
  CollapseNet net(config);
  if (!archive.try_read("tensor_names", names) || !names.isList())
    throw Error(where + ": no tensor list");
  const auto stored = names.toList();
  auto state = named_state(net);
  if (stored.size() != state.size())
    throw Error(where + ": holds " + std::to_string(stored.size()) +
                " tensors, its architecture has " + std::to_string(state.size()));
  torch::NoGradGuard no_grad;
  for (std::size_t i = 0; i < state.size(); ++i) {
    const c10::IValue name = stored.get(i);
    if (!name.isString() || name.toStringRef() != state[i].first)
      throw Error(where + ": tensor " + std::to_string(i) + " is not '" + state[i].first + "'");
    torch::Tensor t;
    if (!archive.try_read("t" + std::to_string(i), t, true))
      throw Error(where + ": tensor '" + state[i].first + "' is missing");
    if (!t.sizes().equals(state[i].second.sizes()))
      throw Error(where + ": tensor '" + state[i].first + "' has shape " + shape_string(t) +
                  ", its architecture needs " + shape_string(state[i].second));
    if (t.scalar_type() != state[i].second.scalar_type())
      throw Error(where + ": tensor '" + state[i].first + "' has the wrong element type");
    state[i].second.copy_(t);
  }
  if (has_sum && checksum(config_text.toStringRef(), state) != stored_sum.toInt())
    throw Error(where +
                ": checksum mismatch: the file is corrupt (its weights are not those "
                "it was saved with)");
  return net;
}

void copy_weights(CollapseNet& from, CollapseNet& to, const std::string& context) {
  const auto a = named_state(from);
  auto b = named_state(to);
  // A model without outcome heads may start one with them (the heads start fresh): `to`'s
  // extra tensors must all be the heads'.
  const bool heads_fresh = from->config().outcomes == 0 && to->config().outcomes > 0;
  std::size_t fresh = 0;
  for (const auto& [name, t] : b) fresh += heads_fresh && name.rfind("outcome.", 0) == 0;
  if (a.size() + fresh != b.size())
    throw Error(context + ": the architectures differ (" + std::to_string(a.size()) + " vs " +
                std::to_string(b.size()) + " tensors)");
  torch::NoGradGuard no_grad;
  std::size_t i = 0;
  for (auto& [name, t] : b) {
    if (heads_fresh && name.rfind("outcome.", 0) == 0) continue;
    if (a[i].first != name || !a[i].second.sizes().equals(t.sizes()))
      throw Error(context + ": tensor '" + a[i].first + "' has shape " + shape_string(a[i].second) +
                  ", expected '" + name + "' " + shape_string(t));
    t.copy_(a[i].second.to(t.device()));
    ++i;
  }
}

int load_vgg_weights(CollapseNet& net, const std::filesystem::path& path) {
  const std::string where = "VGG weights " + path.string();
  if (!std::filesystem::is_regular_file(path)) throw Error(where + ": no such file");
  torch::jit::Module m;
  try {
    m = torch::jit::load(path.string(), torch::kCPU);
  } catch (const c10::Error&) {
    throw Error(where + ": not a TorchScript archive of vgg16().features");
  }
  std::map<std::string, torch::Tensor> stored;
  for (const auto& p : m.named_parameters(true)) stored[p.name] = p.value;
  int loaded = 0;
  torch::NoGradGuard no_grad;
  for (const auto& p : net->vgg()->named_parameters(true)) {
    const auto it = stored.find(p.key());
    if (it == stored.end()) throw Error(where + ": has no tensor '" + p.key() + "'");
    if (!it->second.sizes().equals(p.value().sizes()))
      throw Error(where + ": tensor '" + p.key() + "' has shape " + shape_string(it->second) +
                  ", the depth encoder needs " + shape_string(p.value()) +
                  " (VGG weights need a width-1 model)");
    p.value().copy_(it->second);
    ++loaded;
  }
  if (static_cast<std::size_t>(loaded) != stored.size())
    throw Error(where + ": has " + std::to_string(stored.size()) + " tensors, VGG-16 has " +
                std::to_string(loaded));
  return loaded;
}

void freeze_vgg_layers(CollapseNet& net, int layers) {
  if (layers < 0 || layers > static_cast<int>(net->vgg()->size()))
    throw Error("--freeze-vgg: must be in [0, " + std::to_string(net->vgg()->size()) + "]");
  for (int i = 0; i < layers; ++i)
    for (auto& p : net->vgg()[i]->parameters()) p.set_requires_grad(false);
}

}  // namespace shelfpick::model
