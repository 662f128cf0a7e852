// Packed datasets (issue 21): one uncompressed tar file per dataset or shard, read in place by
// every reader. GNU tar and Python's tarfile are the independent judges of the format: what
// `shelfpick pack` writes, GNU tar lists and extracts to the same files, and what GNU tar packs,
// shelfpick reads.
#include <gtest/gtest.h>
#include <unistd.h>

#include <opencv2/core.hpp>

#include "common/atomic_file.hpp"
#include "common/error.hpp"
#include "common/file_lock.hpp"
#include "dataset/reader.hpp"
#include "dataset/store.hpp"
#include "test_util.hpp"

namespace shelfpick {
namespace {
namespace fs = std::filesystem;
using test::cli;
using test::expect_error;

fs::path small_dataset(const fs::path& work) {
  const auto d = work / "data";
  const auto r = test::generate_small_dataset(d, work / "cfg");
  EXPECT_EQ(r.code, 0) << r.out;
  return d;
}

bool same_image(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && cv::countNonZero(a != b) == 0;
}

void expect_same_dataset(const Dataset& a, const Dataset& b) {
  ASSERT_EQ(a.size(), b.size());
  ASSERT_EQ(a.scenes().size(), b.scenes().size());
  EXPECT_EQ(a.config(), b.config());
  for (std::size_t i = 0; i < a.size(); ++i) {
    const Sample x = a.sample(i), y = b.sample(i);
    EXPECT_EQ(x.record.depth, y.record.depth);
    EXPECT_TRUE(same_image(x.depth, y.depth)) << i;
    EXPECT_TRUE(same_image(x.label, y.label)) << i;
    EXPECT_TRUE(same_image(x.extract_mask, y.extract_mask)) << i;
    EXPECT_TRUE(same_image(x.support_mask, y.support_mask)) << i;
  }
  for (std::size_t i = 0; i < a.scenes().size(); ++i)
    EXPECT_EQ(to_json(a.scene(i).scene), to_json(b.scene(i).scene));
}

int sh(const std::string& cmd) { return std::system(cmd.c_str()); }

TEST(Pack, APackedDatasetReadsLikeItsFolderAndGnuTarAgrees) {
  const auto dir = test::work_dir("pack_basic");
  const auto data = small_dataset(dir);
  const auto r = cli("pack --data " + data.string() + " --out " + (dir / "d.tar").string());
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("packed "), std::string::npos) << r.out;
  expect_same_dataset(Dataset(data), Dataset(dir / "d.tar"));
  // Deterministic: the same dataset packs to the same bytes.
  ASSERT_EQ(pack_dataset(data, dir / "again.tar"), pack_dataset(data, dir / "again2.tar"));
  EXPECT_EQ(read_file(dir / "d.tar"), read_file(dir / "again.tar"));
  // GNU tar extracts exactly the dataset's files (the lock file is not data).
  fs::create_directories(dir / "x");
  ASSERT_EQ(sh("tar -xf " + (dir / "d.tar").string() + " -C " + (dir / "x").string()), 0);
  fs::remove(data / FolderLock::kFileName);
  EXPECT_EQ(test::tree_digest(data), test::tree_digest(dir / "x"));
  // And shelfpick reads what GNU tar packs ("./"-prefixed names, folder members).
  ASSERT_EQ(sh("tar -cf " + (dir / "gnu.tar").string() + " -C " + data.string() + " ."), 0);
  expect_same_dataset(Dataset(data), Dataset(dir / "gnu.tar"));
}

TEST(Pack, EveryReaderTakesThePackedFile) {
  const auto dir = test::work_dir("pack_readers");
  const auto data = small_dataset(dir);
  ASSERT_EQ(pack_dataset(data, dir / "d.tar") > 0, true);
  // export: the same pictures.
  ASSERT_EQ(cli("export --data " + data.string() + " --out " + (dir / "e1").string()).code, 0);
  const auto e =
      cli("export --data " + (dir / "d.tar").string() + " --out " + (dir / "e2").string());
  ASSERT_EQ(e.code, 0) << e.out;
  EXPECT_EQ(test::tree_digest(dir / "e1"), test::tree_digest(dir / "e2"));
  // train: the same curve (all but the wall-clock column) from the folder and the file.
  const std::string train =
      " --input-size 32 --epochs 2 --batch 2 --threads 1 --precision fp32 "
      "--val-fraction 0.34 --quiet --run ";
  ASSERT_EQ(cli("train --data " + data.string() + train + (dir / "t1").string()).code, 0);
  const auto t = cli("train --data " + (dir / "d.tar").string() + train + (dir / "t2").string());
  ASSERT_EQ(t.code, 0) << t.out;
  auto curve = [](const fs::path& csv) {
    std::istringstream in(read_file(csv));
    std::string out;
    for (std::string l; std::getline(in, l);) out += l.substr(0, l.rfind(',')) + "\n";
    return out;
  };
  EXPECT_EQ(curve(dir / "t1/metrics.csv"), curve(dir / "t2/metrics.csv"));
  // evaluate.
  const std::string model = std::string(SHELFPICK_SOURCE_DIR) + "/models/default";
  const auto v =
      cli("evaluate --model " + model + " --data " + (dir / "d.tar").string() + " --threads 1");
  EXPECT_EQ(v.code, 0) << v.out;
  // merge: packed shards merge into the same folder as the shard folders.
  for (int k = 0; k < 2; ++k) {
    const auto shard = dir / ("s" + std::to_string(k));
    ASSERT_EQ(cli("generate --objects " + std::string(SHELFPICK_SOURCE_DIR) +
                  "/configs/objects/various.json --scenes 3 --num-objects 3 --seed 4 --workers 1 "
                  "--quiet --config " +
                  (dir / "cfg/small.json").string() + " --shard " + std::to_string(k) +
                  " --num-shards 2 --out " + shard.string())
                  .code,
              0);
    pack_dataset(shard, shard.string() + ".tar");
  }
  ASSERT_EQ(cli("merge --out " + (dir / "m1").string() + " " + (dir / "s0").string() + " " +
                (dir / "s1").string())
                .code,
            0);
  const auto m = cli("merge --out " + (dir / "m2").string() + " " + (dir / "s0.tar").string() +
                     " " + (dir / "s1.tar").string());
  ASSERT_EQ(m.code, 0) << m.out;
  EXPECT_EQ(test::tree_digest(dir / "m1"), test::tree_digest(dir / "m2"));
}

/// Python's tarfile writes the hostile archives (names and types no honest pack makes).
void python_tar(const fs::path& out, const std::string& members) {
  const std::string py =
      "import io,sys,tarfile\n"
      "t=tarfile.open(sys.argv[1],'w',format=tarfile.USTAR_FORMAT)\n"
      "def f(n,b=b'x',k=tarfile.REGTYPE,link=''):\n"
      "  i=tarfile.TarInfo(n); i.size=len(b) if k==tarfile.REGTYPE else 0; i.type=k\n"
      "  i.linkname=link; t.addfile(i, io.BytesIO(b) if k==tarfile.REGTYPE else None)\n" +
      members + "\nt.close()\n";
  write_file_atomic(out.string() + ".py", py);
  ASSERT_EQ(sh("python3 " + out.string() + ".py " + out.string()), 0);
}

TEST(Pack, HostileArchivesAreRefused) {
  const auto dir = test::work_dir("pack_hostile");
  const auto data = small_dataset(dir);
  pack_dataset(data, dir / "good.tar");
  const std::string good = read_file(dir / "good.tar");
  auto refused = [&](const fs::path& f, const std::string& mentions) {
    try {
      Dataset d(f);
      for (std::size_t i = 0; i < d.size(); ++i) d.sample(i);
      ADD_FAILURE() << f << " was accepted";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(mentions), std::string::npos) << e.what();
    }
  };
  python_tar(dir / "dotdot.tar", "f('../escape')");
  refused(dir / "dotdot.tar", "member '../escape' leaves the archive");
  python_tar(dir / "abs.tar", "f('/etc/passwd')");
  refused(dir / "abs.tar", "absolute path");
  python_tar(dir / "link.tar", "f('dataset.json',k=tarfile.SYMTYPE,link='/etc/passwd')");
  refused(dir / "link.tar", "tar type '2'");
  python_tar(dir / "twice.tar", "f('dataset.json');f('dataset.json')");
  refused(dir / "twice.tar", "stored twice");
  python_tar(dir / "empty.tar", "pass");
  refused(dir / "empty.tar", "dataset.json: missing");
  write_file_atomic(dir / "trunc.tar", good.substr(0, good.size() / 2));
  refused(dir / "trunc.tar", "truncated");
  std::string flipped = good;
  flipped[124 + 3] ^= 1;  // the first member's size field: the header checksum no longer holds
  write_file_atomic(dir / "sum.tar", flipped);
  refused(dir / "sum.tar", "checksum mismatch");
  write_file_atomic(dir / "noise.tar", std::string(4096, 'z'));
  refused(dir / "noise.tar", "neither a dataset folder nor a packed dataset");
  // A manifest in the archive that points out of it, or at a member that is not there.
  std::string text = read_file(data / "manifest.jsonl");
  const auto at = text.find("scenes/000000/depth.png");
  write_file_atomic(data / "manifest.jsonl",
                    text.substr(0, at) + "../../etc/passwd" + text.substr(at + 23));
  ASSERT_EQ(sh("tar -cf " + (dir / "out.tar").string() + " -C " + data.string() + " ."), 0);
  refused(dir / "out.tar", "manifest.jsonl:1: 'depth' must not leave the dataset folder");
  write_file_atomic(data / "manifest.jsonl",
                    text.substr(0, at) + "scenes/000000/nothing.png" + text.substr(at + 23));
  ASSERT_EQ(sh("tar -cf " + (dir / "miss.tar").string() + " -C " + data.string() + " ."), 0);
  refused(dir / "miss.tar", "'depth' names no file ('scenes/000000/nothing.png')");
  // pack itself checks the folder first: it will not pack a dataset that fails to open.
  expect_error(cli("pack --data " + data.string() + " --out " + (dir / "bad.tar").string()),
               "names no file");
  EXPECT_FALSE(fs::exists(dir / "bad.tar"));
  EXPECT_FALSE(fs::exists(dir / "bad.tar.tmp"));
}

TEST(Pack, BadRequests) {
  const auto dir = test::work_dir("pack_bad");
  const auto data = small_dataset(dir);
  const std::string pack = "pack --data " + data.string() + " --out ";
  expect_error(cli("pack --data " + (dir / "none").string() + " --out " + (dir / "x.tar").string()),
               "dataset folder does not exist");
  write_file_atomic(dir / "exists.tar", "x");
  expect_error(cli(pack + (dir / "exists.tar").string()), "exists");
  expect_error(cli(pack + (data / "inside.tar").string()), "inside the dataset folder");
  {  // a generate run still writing the folder holds its lock
    FolderLock held(data, "test");
    expect_error(cli(pack + (dir / "locked.tar").string()), "in use by");
  }
  EXPECT_FALSE(fs::exists(dir / "locked.tar"));
  EXPECT_EQ(cli(pack + (dir / "ok.tar").string()).code, 0);
}

}  // namespace
}  // namespace shelfpick
