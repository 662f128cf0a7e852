// Model files (weights + architecture config in one LibTorch archive) and VGG-16 import.
#pragma once

#include <filesystem>
#include <string>

#include "model/net.hpp"

namespace shelfpick::model {

/// Archive keys: "format" = "shelfpick-model", "version" = 1, "config" = JSON text of
/// ModelConfig, "net" = the network's parameters and buffers. Written atomically.
void save_model(CollapseNet& net, const std::filesystem::path& path);

/// The same content into / out of an archive (checkpoints nest it).
void write_model(CollapseNet& net, torch::serialize::OutputArchive& archive);
CollapseNet read_model(torch::serialize::InputArchive& archive, const std::string& where);

/// A model folder (a run folder or models/NAME) stands for the best.model inside it; any other
/// path is returned as given. Throws Error if a folder holds no best.model.
std::filesystem::path resolve_model_path(const std::filesystem::path& path);

/// Loads a model file (or folder: resolve_model_path) and builds the network it describes (on the
/// CPU; move it with ->to()). Throws Error naming the file if it is missing, not a shelfpick model,
/// or its tensors do not match its own architecture.
CollapseNet load_model(const std::filesystem::path& path);

/// Copies the weights of `from` into `to`; both must have the same architecture (or `to` the
/// same with outcome heads that `from` lacks: they keep their fresh weights), otherwise throws
/// Error(context: tensor ... has shape ..., expected ...).
void copy_weights(CollapseNet& from, CollapseNet& to, const std::string& context);

/// Loads VGG-16 conv weights into the depth encoder. The file is a TorchScript archive of
/// torchvision's `vgg16().features` (parameters "0.weight", "0.bias", ... "28.bias"), e.g.
///   m = torch.jit.script(torchvision.models.vgg16(weights="IMAGENET1K_V1").features)
///   m.save("vgg16_features.pt")
/// Only width 1 models take these weights. Returns the number of tensors loaded (26).
int load_vgg_weights(CollapseNet& net, const std::filesystem::path& path);

/// Freezes (requires_grad = false) the first `layers` layers of the VGG encoder, counted as
/// torchvision's indices (the authors froze 15, i.e. blocks 1-3 except the last conv's ReLU).
void freeze_vgg_layers(CollapseNet& net, int layers);

}  // namespace shelfpick::model
