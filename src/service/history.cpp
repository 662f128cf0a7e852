#include "service/history.hpp"

#include <zip.h>

#include <memory>

#include "common/error.hpp"

namespace shelfpick::service {

std::string record_command(const PlanRecord& r) {
  std::string c = "shelfpick plan --depth " + r.depth_name + " --camera camera.json";
  for (const auto& [option, value] : r.options) c += " " + option + " " + value;
  if (!r.mask.empty()) c += " --mask mask.png";
  c += " --config settings.json";
  if (!r.model.empty()) c += " --model " + r.model;
  return c + " --out plan.json";
}

namespace {

struct ZipDeleter {
  void operator()(zip_t* z) const { zip_discard(z); }
};
struct SourceDeleter {
  void operator()(zip_source_t* s) const { zip_source_free(s); }
};

void add(zip_t* z, const std::string& name, const std::string& bytes) {
  zip_source_t* s = zip_source_buffer(z, bytes.data(), bytes.size(), 0);
  if (!s) throw Error("history: cannot add " + name + " to the zip");
  if (zip_file_add(z, name.c_str(), s, ZIP_FL_OVERWRITE | ZIP_FL_ENC_UTF_8) < 0) {
    zip_source_free(s);
    throw Error("history: cannot add " + name + " to the zip: " + zip_strerror(z));
  }
}

}  // namespace

std::string record_zip(const PlanRecord& r) {
  zip_error_t error;
  zip_error_init(&error);
  std::unique_ptr<zip_source_t, SourceDeleter> buffer(
      zip_source_buffer_create(nullptr, 0, 0, &error));
  if (!buffer) throw Error("history: cannot make a zip buffer");
  zip_source_keep(buffer.get());  // it outlives the archive, which writes into it
  std::unique_ptr<zip_t, ZipDeleter> z(zip_open_from_source(buffer.get(), ZIP_TRUNCATE, &error));
  if (!z) {
    zip_source_free(buffer.get());  // the reference the archive did not take
    throw Error("history: cannot open a zip in memory");
  }
  const std::string command = record_command(r) + "\n";
  add(z.get(), r.depth_name, r.depth);
  add(z.get(), "camera.json", r.camera);
  add(z.get(), "settings.json", r.settings);
  if (!r.mask.empty()) add(z.get(), "mask.png", r.mask);
  add(z.get(), "plan.json", r.plan);
  for (const auto& [name, png] : r.pictures) add(z.get(), "pictures/" + name, png);
  add(z.get(), "command.txt", command);
  if (zip_close(z.get()) < 0) throw Error(std::string("history: zip: ") + zip_strerror(z.get()));
  z.release();  // closed: nothing left to discard
  zip_source_t* s = buffer.get();
  zip_stat_t st;
  if (zip_source_open(s) < 0 || zip_source_stat(s, &st) < 0)
    throw Error("history: cannot read the zip back");
  std::string out(static_cast<std::size_t>(st.size), '\0');
  const zip_int64_t n = zip_source_read(s, out.data(), st.size);
  zip_source_close(s);
  if (n != static_cast<zip_int64_t>(st.size)) throw Error("history: the zip came back short");
  return out;
}

int PlanHistory::add(PlanRecord record) {
  if (capacity_ <= 0) return 0;
  std::lock_guard<std::mutex> lock(mutex_);
  record.id = next_id_++;
  records_.push_front(std::move(record));
  while (static_cast<int>(records_.size()) > capacity_) records_.pop_back();
  return records_.front().id;
}

std::optional<PlanRecord> PlanHistory::get(int id) const {
  std::lock_guard<std::mutex> lock(mutex_);
  for (const PlanRecord& r : records_)
    if (r.id == id) return r;
  return std::nullopt;
}

Json PlanHistory::list() const {
  std::lock_guard<std::mutex> lock(mutex_);
  Json out = Json::array();
  for (const PlanRecord& r : records_)
    out.push_back({{"id", r.id},
                   {"time", r.time},
                   {"summary", r.summary},
                   {"command", record_command(r)},
                   {"zip", "/history/" + std::to_string(r.id) + "/plan.zip"}});
  return out;
}

}  // namespace shelfpick::service
