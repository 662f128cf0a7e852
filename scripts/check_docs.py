#!/usr/bin/env python3
"""Runs every command of the README and docs/*.md, so that none goes stale (ctest runs it as
Docs.EveryCommandRuns).

Each page's fenced code blocks are read in order; every command line in them (continuation
lines joined, comments dropped) is run in a scratch folder of its own per page, where build/,
configs/, models/, tests/, docs/, scripts/ and bench/ link to the checkout, so that the paths
of the docs work and what they write stays in the scratch folder. ```python blocks are run with
this interpreter and the module on PYTHONPATH.

The commands run as written except for what this file says below, command by command:
- sizes: generate --scenes at most 2 (8 with --num-shards, one pile per shard), trial --trials
  2, train --epochs 1 (added when absent), make_corpus.sh with PILES=1, segdata --piles 2
  --views 2, train-segmenter --steps 2;
- files the docs assume the reader has (a photo, a point cloud, a mask from another segmenter,
  a test set) are made first, by shelfpick itself, from a pile;
- serve's port becomes a free one (curl follows it) and curl gets --fail, so that an HTTP
  error fails the check.
A command that no rule covers fails the check, and so does one that exits non-zero; the few that
cannot run here are skipped with the reason and the test that covers them instead.

Usage: check_docs.py [--build DIR] [--keep] [PAGE ...]   (default: README.md docs/*.md)
"""
import argparse
import json
import os
import pathlib
import re
import shlex
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request

ROOT = pathlib.Path(__file__).resolve().parents[1]
LINKS = ["configs", "models", "tests", "docs", "scripts", "bench"]
COMMAND_WORDS = ("build/", "bash", "curl", "python3", "/usr/bin/python3", "export", "shelfpick")

SKIP = [
    (r"^bash scripts/test\.sh$", "the test command: CI runs it, and this check is one of its tests"),
    (r"^bash scripts/main\.sh$",
     "install-deps.sh and build.sh (the build this check runs on), then `shelfpick demo`, which "
     "docs/usage.md's `demo --seed 3` runs here"),
    (r"scripts/slurm/submit\.sh",
     "needs a SLURM cluster; SlurmLocal.ArrayAndMergeEqualTheSingleProcessRun runs generate "
     "--shard auto on a one-node SLURM instead"),
    (r"import torch, torchvision",
     "needs PyTorch and ImageNet weights from the internet; the file format is tested by "
     "Model.VggWeightImportLandsEveryTensorInItsLayer"),
    (r"--vgg-weights vgg16_features\.pt", "needs the file of the line above (not made here)"),
]


def code_blocks(text):
    """(language, [lines]) of every fenced block."""
    blocks, lang, lines = [], None, None
    for line in text.splitlines():
        m = re.match(r"^```(\w*)\s*$", line)
        if m and lines is None:
            lang, lines = m.group(1), []
        elif line.startswith("```") and lines is not None:
            blocks.append((lang, lines))
            lines = None
        elif lines is not None:
            lines.append(line)
    return blocks


def command_lines(lines):
    """Commands of a shell block: continuations joined, comments dropped. A block with a command
    is a shell block, and every other line in it is an error (a command the check cannot run);
    blocks without any (file listings, JSON) give none."""
    out, other, current = [], [], ""
    for line in lines:
        current += line.strip()
        if current.endswith("\\"):
            current = current[:-1] + " "
            continue
        tokens = shlex.split(current, comments=True) if current else []
        background = bool(tokens) and tokens[-1] == "&"
        if background:
            tokens.pop()
        text = shlex.join(tokens) + (" &" if background else "")
        words = tokens[0] if tokens else ""
        while "=" in words and not words.startswith(("-", "/")) and len(tokens) > 1:
            tokens = tokens[1:]  # VAR=value prefixes
            words = tokens[0]
        if tokens and words.startswith(COMMAND_WORDS):
            out.append(current if "$" in current else text)
        elif tokens:
            other.append(current)
        current = ""
    if out and other:
        raise RuntimeError("a shell block has lines that are not commands the check knows: %s"
                           % other)
    return out


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def option(tokens, name):
    return tokens[tokens.index(name) + 1] if name in tokens else None


def set_option(tokens, name, value):
    tokens = list(tokens)
    if name in tokens:
        tokens[tokens.index(name) + 1] = str(value)
    else:
        tokens += [name, str(value)]
    return tokens


class Page:
    def __init__(self, path, build, keep):
        self.path, self.build = path, build
        self.dir = pathlib.Path(tempfile.mkdtemp(prefix="docs-" + path.stem + "-"))
        self.keep = keep
        (self.dir / "build").symlink_to(build)
        for name in LINKS:
            (self.dir / name).symlink_to(ROOT / name)
        self.env = dict(os.environ)
        self.env["PYTHONPATH"] = str(build / "python")
        self.servers, self.port, self.shard_command = [], None, None
        self.ran, self.skipped = 0, 0

    def close(self):
        for p in self.servers:
            p.terminate()
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
        if not self.keep:
            shutil.rmtree(self.dir, ignore_errors=True)

    def shelfpick(self, *args):
        args = [str(a) for a in args]
        self.run_tokens([str(self.build / "shelfpick"), *args], "(fixture) " + " ".join(args))

    def run_tokens(self, tokens, shown, env=None, timeout=900):
        t = time.time()
        r = subprocess.run(tokens, cwd=self.dir, env=env or self.env, capture_output=True,
                           text=True, timeout=timeout)
        if r.returncode != 0:
            raise RuntimeError("%s: `%s` exited %d:\n%s%s" % (self.path.name, shown, r.returncode,
                                                              r.stdout[-3000:], r.stderr[-3000:]))
        print("  ok  %5.1f s  %s" % (time.time() - t, shown[:150]), flush=True)

    # Files the docs assume the reader has.
    def fixtures(self, tokens):
        need = set(tokens)
        if need & {"photo.jpg", "intrinsics.json", "cloud.pcd", "camera.json", "instances.png"}:
            if not (self.dir / "fixture-pile.json").exists():
                self.shelfpick("scene", "--objects", "configs/objects/various.json", "--seed", "5",
                               "--out", "fixture-pile.json")
        if "photo.jpg" in need and not (self.dir / "photo.jpg").exists():
            # An 8-bit JPEG of 600-800 mm, as a structured-light camera stores it, and its
            # intrinsics without the pose.
            self.shelfpick("render", "--scene", "fixture-pile.json", "--depth", "photo.jpg",
                           "--depth-range", "600,800", "--black-outside-range",
                           "--camera-json", "fixture-camera.json")
            cam = json.loads((self.dir / "fixture-camera.json").read_text())
            for k in ("position_m", "look_at_m"):
                cam.pop(k, None)
            (self.dir / "intrinsics.json").write_text(json.dumps(cam))
        if need & {"cloud.pcd", "instances.png"} and not (self.dir / "cloud.pcd").exists():
            self.make_cloud_and_mask()
        # A dataset the page reads but does not make (the test set of another seed, a big one
        # made on a cluster): two piles of the various set.
        for i, t in enumerate(tokens[:-1]):
            data = tokens[i + 1]
            if t == "--data" and data.startswith("data/") and not data.endswith(".tar") and \
                    not (self.dir / data).exists():
                self.shelfpick("generate", "--objects", "configs/objects/various.json",
                               "--scenes", "1" if "test" in data else "2", "--out", data,
                               "--seed", "2")

    def make_cloud_and_mask(self):
        """cloud.pcd (organized, camera frame, m) and instances.png (0 none, k object k) of a
        rendered pile, with camera.json: what another sensor driver and segmenter would give."""
        from PIL import Image
        import numpy as np
        self.shelfpick("render", "--scene", "fixture-pile.json", "--depth", "fixture-depth.png",
                       "--instance", "fixture-instance.png", "--camera-json", "camera.json")
        cam = json.loads((self.dir / "camera.json").read_text())
        z = np.asarray(Image.open(self.dir / "fixture-depth.png"), dtype=np.float64) / 1000
        v, u = np.mgrid[0:z.shape[0], 0:z.shape[1]]
        x = (u - cam["cx"]) * z / cam["fx"]
        y = (v - cam["cy"]) * z / cam["fy"]
        pts = np.stack([x, y, z], axis=-1).reshape(-1, 3)
        pts[pts[:, 2] == 0] = np.nan
        h, w = z.shape
        header = ("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                  "WIDTH %d\nHEIGHT %d\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS %d\nDATA ascii\n"
                  % (w, h, w * h))
        with open(self.dir / "cloud.pcd", "w") as f:
            f.write(header)
            np.savetxt(f, pts, fmt="%.6f")
        inst = np.asarray(Image.open(self.dir / "fixture-instance.png")).copy()
        inst[inst == 255] = 0  # the shelf is not an object
        Image.fromarray(inst.astype(np.uint8)).save(self.dir / "instances.png")

    def run_command(self, text):
        for pattern, reason in SKIP:
            if re.search(pattern, text):
                print("  skip          %s\n                (%s)" % (text[:150], reason))
                self.skipped += 1
                return
        background = text.endswith(" &") or text.startswith("build/shelfpick serve ")
        if text.endswith(" &"):
            text = text[:-2]
        if text.startswith("export "):
            name, value = text[len("export "):].split("=", 1)
            self.env[name] = os.path.expandvars(value.replace("$PWD", str(self.dir)))
            print("  ok           %s" % text)
            self.ran += 1
            return
        tokens = shlex.split(os.path.expandvars(text.replace("$PWD", str(self.dir))))
        env = dict(self.env)
        while "=" in tokens[0] and not tokens[0].startswith(("-", "/")):
            name, value = tokens.pop(0).split("=", 1)
            env[name] = value
        shown = text
        if tokens[0] == "bash" and tokens[1] == "scripts/make_corpus.sh":
            env.update(PILES="1", OUT=str(self.dir / "data/corpus"),
                       BIN=str(self.build / "shelfpick"))
            shown += "   [PILES=1]"
        elif tokens[0] in ("build/shelfpick", "shelfpick"):
            tokens, note = self.scale(tokens)
            shown += note
        elif tokens[0] == "curl":
            if self.port is None:
                raise RuntimeError("%s: curl before a serve command" % self.path.name)
            tokens = ["curl", "-sS", "--fail"] + [
                re.sub(r"127\.0\.0\.1:\d+", "127.0.0.1:%d" % self.port, t) for t in tokens[1:]]
            shown += "   [port %d, --fail]" % self.port
        elif tokens[0] in ("python3", "/usr/bin/python3"):
            tokens[0] = sys.executable
        self.fixtures(tokens)
        if background:
            self.serve(tokens, shown)
        else:
            self.run_tokens(tokens, shown, env)
        self.ran += 1

    def scale(self, tokens):
        """The command at a size that runs in seconds (the options stay those of the docs)."""
        sub, note = tokens[1], []
        if sub == "generate":
            scenes = 8 if "--num-shards" in tokens else 2
            if int(option(tokens, "--scenes") or scenes) > scenes:
                tokens = set_option(tokens, "--scenes", scenes)
                note.append("--scenes %d" % scenes)
            if "--num-shards" in tokens:
                self.shard_command = list(tokens)
        elif sub == "segdata":
            tokens = set_option(set_option(tokens, "--piles", 2), "--views", 2)
            note.append("--piles 2 --views 2")
        elif sub == "train-segmenter":
            tokens = set_option(set_option(set_option(tokens, "--steps", 2), "--eval-every", 2),
                                "--val-images", 2)
            note.append("--steps 2 --eval-every 2 --val-images 2")
        elif sub == "trial":
            tokens = set_option(tokens, "--trials", 2)
            note.append("--trials 2")
        elif sub == "train":
            tokens = set_option(tokens, "--epochs", 1)
            note.append("--epochs 1")
        elif sub == "merge":
            tokens = self.merge_inputs(tokens)
            note.append("shards made as the shard command above")
            out = option(tokens, "--out")
            if (self.dir / out).exists():  # made by the page's generate command
                tokens = set_option(tokens, "--out", out + "-merged")
                note.append("--out %s-merged" % out)
        elif sub == "serve":
            self.port = free_port()
            tokens = set_option(tokens, "--port", self.port)
            note.append("--port %d" % self.port)
        tokens[0] = str(self.build / "shelfpick")
        return tokens, ("   [" + ", ".join(note) + "]") if note else ""

    def merge_inputs(self, tokens):
        """`A-0 A-1 ... A-7`: every shard, each made by the generate --shard command above."""
        if "..." in tokens:
            i = tokens.index("...")
            first, last = tokens[i - 1], tokens[i + 1]
            stem = first.rsplit("-", 1)[0]
            lo, hi = int(first.rsplit("-", 1)[1]) + 1, int(last.rsplit("-", 1)[1])
            tokens = tokens[:i] + ["%s-%d" % (stem, k) for k in range(lo, hi)] + tokens[i + 1:]
        if self.shard_command is None:
            raise RuntimeError("%s: merge before a generate --shard command" % self.path.name)
        for t in tokens[2:]:
            m = re.match(r"(.+)-(\d+)$", t)
            if m and not (self.dir / t).exists():
                cmd = set_option(set_option(self.shard_command, "--shard", m.group(2)),
                                 "--out", t)
                cmd[0] = str(self.build / "shelfpick")
                self.run_tokens(cmd, "(fixture) generate shard %s" % m.group(2))
        return tokens

    def serve(self, tokens, shown):
        log = open(self.dir / "serve.log", "w")
        p = subprocess.Popen(tokens, cwd=self.dir, env=self.env, stdout=log, stderr=log)
        self.servers.append(p)
        deadline = time.time() + 300
        while time.time() < deadline:
            if p.poll() is not None:
                raise RuntimeError("%s: `%s` exited %d:\n%s" % (
                    self.path.name, shown, p.returncode, (self.dir / "serve.log").read_text()))
            try:
                with urllib.request.urlopen("http://127.0.0.1:%d/health" % self.port,
                                            timeout=5) as r:
                    if r.status == 200:
                        print("  ok           %s   (serving)" % shown[:150], flush=True)
                        return
            except OSError:
                time.sleep(0.5)
        raise RuntimeError("%s: `%s` did not answer /health in 300 s" % (self.path.name, shown))

    def run_python(self, lines):
        code = "\n".join(lines)
        t = time.time()
        r = subprocess.run([sys.executable, "-c", code], cwd=self.dir, env=self.env,
                           capture_output=True, text=True, timeout=900)
        if r.returncode != 0:
            raise RuntimeError("%s: python block exited %d:\n%s%s" % (
                self.path.name, r.returncode, r.stdout[-3000:], r.stderr[-3000:]))
        print("  ok  %5.1f s  (python block, %d lines)" % (time.time() - t, len(lines)))
        self.ran += 1


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", default=str(ROOT / "build"))
    ap.add_argument("--keep", action="store_true", help="keep the scratch folders")
    ap.add_argument("pages", nargs="*")
    args = ap.parse_args()
    build = pathlib.Path(args.build).resolve()
    pages = [pathlib.Path(p).resolve() for p in args.pages] or (
        [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md")))
    total_ran = total_skipped = 0
    failures = []
    for path in pages:
        page = Page(path, build, args.keep)
        print("%s (in %s)" % (os.path.relpath(path, ROOT), page.dir), flush=True)
        try:
            for lang, lines in code_blocks(path.read_text()):
                if lang == "python":
                    page.run_python(lines)
                elif lang in ("", "sh", "bash", "console"):
                    for command in command_lines(lines):
                        page.run_command(command)
        except (RuntimeError, subprocess.TimeoutExpired) as e:
            failures.append(str(e))
            print("  FAILED: %s" % e, flush=True)
        finally:
            page.close()
        total_ran += page.ran
        total_skipped += page.skipped
    print("%d commands run, %d skipped (reasons above), %d pages failed" % (
        total_ran, total_skipped, len(failures)))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
