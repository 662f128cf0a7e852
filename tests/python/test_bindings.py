"""Tests of `import shelfpick` (src/python/module.cpp), run by ctest as Python.Bindings.

The bindings must give what the CLI gives: the same scene for a seed, the same physics verdicts
(a known answer: a bridge over two pillars falls when a pillar is pulled out, and stays when it is
held), and the same plan as `shelfpick plan` on the same depth image. Bad inputs raise
shelfpick.Error (a ValueError) with a message naming the input.
"""
import copy
import json
import os
import pathlib
import subprocess

import numpy as np
import pytest

import shelfpick

ROOT = pathlib.Path(__file__).resolve().parents[2]
BINARY = os.environ.get("SHELFPICK_BINARY", str(ROOT / "build" / "shelfpick"))


@pytest.fixture(scope="module")
def planner():
    return shelfpick.Planner(model=str(ROOT / "models" / "default"))


@pytest.fixture(scope="module")
def pile():
    return shelfpick.make_pile(seed=7, num_objects=6)


def box(x, y, z, w, d, h):
    return {"type": "box", "size_m": [w, d, h], "position_m": [x, y, z],
            "quaternion_wxyz": [1, 0, 0, 0]}


def bridge(template):
    """A (0) lies across the pillars B (1) and C (2), which stand with a gap between them."""
    scene = copy.deepcopy(template)
    scene["objects"] = [box(0, 0.2, 0.09, 0.20, 0.08, 0.02),
                        box(-0.05, 0.2, 0.04, 0.08, 0.10, 0.08),
                        box(0.05, 0.2, 0.04, 0.08, 0.10, 0.08)]
    return scene


def test_make_pile_is_a_scene_and_repeats_for_a_seed(pile):
    assert pile["format"] == "shelfpick-scene"
    assert len(pile["objects"]) == 6
    assert shelfpick.make_pile(seed=7, num_objects=6) == pile
    other = shelfpick.make_pile(seed=8, num_objects=6)
    assert other["objects"] != pile["objects"]
    # Settled on the shelf: every box above the floor and inside the shelf's width.
    half = pile["shelf"]["width_m"] / 2
    for o in pile["objects"]:
        assert o["position_m"][2] > 0
        assert abs(o["position_m"][0]) < half


def test_make_pile_equals_the_cli_scene(tmp_path):
    out = tmp_path / "scene.json"
    subprocess.run([BINARY, "scene", "--objects", shelfpick.default_objects, "--seed", "7",
                    "--out", str(out)], check=True, capture_output=True)
    cli = json.loads(out.read_text())
    mine = shelfpick.make_pile(seed=7, num_objects=6)
    assert [o["position_m"] for o in mine["objects"]] == [o["position_m"] for o in cli["objects"]]


def test_simulate_known_answers(pile):
    # Pull a pillar: the bridge loses half its support and tips down on that side.
    free = shelfpick.simulate(bridge(pile), extract=1)
    assert free["target_removed"]
    assert 0 in free["collapsed"]
    assert free["verdict"] == "collapse"
    # Hold the bridge: it is fixed, and the other pillar is untouched.
    held = shelfpick.simulate(bridge(pile), extract=1, support=0)
    assert held["collapse_free"]
    assert held["support"] == 0
    other = [m for m in held["motions"] if m["id"] == 2][0]
    assert other["translation_mm"] < 1.0
    # The tools reach: the cup on the pillar's 80 mm high front face, the rod on the bridge's top.
    assert held["access"]["reachable"]
    assert held["access"]["rod"]["face"] == "top"
    # A 12 mm high target cannot hold the 15 mm cup: unreachable, not simulated.
    low = bridge(pile)
    low["objects"] = [box(0, 0.2, 0.006, 0.10, 0.10, 0.012)]
    out = shelfpick.simulate(low, extract=0)
    assert out["verdict"] == "unreachable"
    assert out["access"]["tool"] == "cup"
    assert not out["target_removed"]


def test_render_sees_every_box(pile):
    obs = shelfpick.render(pile)
    cam = shelfpick.default_camera()
    assert obs["depth"].dtype == np.uint16 and obs["mask"].dtype == np.uint8
    assert obs["depth"].shape == (cam["height"], cam["width"])
    assert obs["mask"].shape == obs["depth"].shape
    ids = set(np.unique(obs["mask"])) - {0}
    assert ids <= set(range(1, 7)) and len(ids) >= 4  # some boxes may be hidden behind others
    assert (obs["depth"][obs["mask"] > 0] > 0).all()


def test_plan_equals_the_cli_plan(planner, pile, tmp_path):
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps(pile))
    depth, camera = tmp_path / "depth.png", tmp_path / "camera.json"
    subprocess.run([BINARY, "render", "--scene", str(scene), "--depth", str(depth),
                    "--camera-json", str(camera)], check=True, capture_output=True)
    out = tmp_path / "plan.json"
    subprocess.run([BINARY, "plan", "--depth", str(depth), "--camera", str(camera),
                    "--out", str(out)], check=True, capture_output=True)
    cli = json.loads(out.read_text())
    obs = shelfpick.render(str(scene))
    mine = planner.plan(obs["depth"], json.loads(camera.read_text()))
    assert mine["status"] == cli["status"]
    assert (mine["action"]["extract"], mine["action"]["support"]) == (
        cli["action"]["extract"], cli["action"]["support"])
    assert len(mine["candidates"]) == len(cli["candidates"])
    for a, b in zip(mine["candidates"], cli["candidates"]):
        assert a["extract"] == b["extract"] and a["support"] == b["support"]
        assert a["risk"] == pytest.approx(b["risk"], abs=0.02)  # bf16 and thread order
    assert set(cli) <= set(mine)


def test_plan_matches_the_schema(planner, pile):
    jsonschema = pytest.importorskip("jsonschema")
    obs = shelfpick.render(pile)
    plan = planner.plan(obs["depth"], obs["camera"])
    schema = json.loads((ROOT / "docs" / "plan.schema.json").read_text())
    jsonschema.validate(plan, schema)
    assert plan["status"] == "action"


def test_metres_and_millimetres_give_the_same_plan(planner, pile):
    obs = shelfpick.render(pile)
    mm = planner.plan(obs["depth"], obs["camera"])
    metres = obs["depth"].astype(np.float32) / 1000
    metres[obs["depth"] == 0] = np.nan
    m = planner.plan(metres, obs["camera"])
    assert m["action"] == mm["action"]
    assert [c["risk"] for c in m["candidates"]] == pytest.approx(
        [c["risk"] for c in mm["candidates"]], abs=1e-6)


def test_external_mask_target_mode_and_pictures(planner, pile):
    obs = shelfpick.render(pile)
    # Mask value k is object k - 1 (render's mask holds id + 1), and segment k - 1.
    visible = [int(i) - 1 for i in np.unique(obs["mask"]) if i]
    plan = planner.plan(obs["depth"], obs["camera"], mask=obs["mask"].astype(np.int64),
                        mode="target", target=visible[0], pictures=True)
    assert {s["id"] for s in plan["segments"]} <= set(visible)
    assert visible[0] in {s["id"] for s in plan["segments"]}
    assert plan["candidates"] and all(c["extract"] == visible[0] for c in plan["candidates"])
    pics = plan["pictures"]
    assert pics and all(p.ndim == 3 and p.shape[2] == 3 and p.dtype == np.uint8
                        for p in pics.values())


def test_call_settings_apply_on_top_of_the_planners(pile):
    p = shelfpick.Planner(settings={"score_infeasible": False, "max_risk": 0.9})
    obs = shelfpick.render(pile)
    plan = p.plan(obs["depth"], obs["camera"], settings={"threshold": 0.3})
    assert plan["threshold"] == 0.3 and plan["max_risk"] == 0.9
    assert plan["score_infeasible"] is False
    assert all(c["risk"] is None for c in plan["candidates"] if not c["feasible"])
    assert p.plan(obs["depth"], obs["camera"])["threshold"] == 0.4  # the call's only


def test_verify_settings_simulate_the_best_candidates(planner, pile):
    obs = shelfpick.render(pile)
    plan = planner.plan(obs["depth"], obs["camera"],
                        settings={"verify": {"candidates": 2, "hypotheses": 2}})
    v = plan["verification"]
    assert v["candidates"] == 2 and v["hypotheses"] == 2
    seen = [b for b in plan["picture"]["boxes"] if not b["hidden"]]
    assert len(seen) == len(plan["segments"])
    if v["hypotheses_usable"]:
        assert "sim_risk" in plan["candidates"][0]
    # Verification is on by default (issue 39: K = 3), and a setting turns it off.
    assert planner.plan(obs["depth"], obs["camera"])["verification"]["candidates"] == 3
    off = planner.plan(obs["depth"], obs["camera"], settings={"verify": {"candidates": 0}})
    assert "verification" not in off


def test_replay_frames_are_arrays(planner, pile):
    # replay=True (serve's ?replay=1): each verified candidate's simulation per hypothesis, its
    # frames one array: frames x the hypothesis' boxes x (x, y, z, qw, qx, qy, qz).
    obs = shelfpick.render(pile)
    plan = planner.plan(obs["depth"], obs["camera"], mask=obs["mask"].astype(np.int64),
                        replay=True)
    verified = [c for c in plan["candidates"] if "sim_risk" in c]
    # one replay per hypothesis simulated (an unreachable or path-blocked one is not)
    assert any(c.get("replay") for c in verified)
    for c in verified:
        assert len(c.get("replay", [])) <= plan["verification"]["hypotheses_usable"]
        for r in c.get("replay", []):
            assert r["verdict"] in c["sim_verdicts"]
            f = r["frames"]
            assert isinstance(f, np.ndarray) and f.dtype == np.float64
            assert f.ndim == 3 and f.shape[0] >= 2 and f.shape[2] == 7
            assert f.shape[1] == len(plan["picture"]["hypotheses"][r["hypothesis"]]["objects"])
            assert np.allclose(np.linalg.norm(f[:, :, 3:], axis=2), 1, atol=1e-3)
    assert all("replay" not in c for c in planner.plan(obs["depth"], obs["camera"])["candidates"])


def test_bad_inputs_raise_errors_naming_them(planner, pile):
    obs = shelfpick.render(pile)
    cam = obs["camera"]
    cases = [
        (lambda: planner.plan(obs["depth"][:100], cam), "depth"),
        (lambda: planner.plan(np.zeros((3, 4, 5), np.uint16), cam), "2-D"),
        (lambda: planner.plan(obs["depth"].astype(np.int32), cam), "dtype"),
        (lambda: planner.plan(np.zeros_like(obs["depth"]), cam), "no valid pixel"),
        (lambda: planner.plan(obs["depth"], "camera.json"), "camera"),
        (lambda: planner.plan(obs["depth"], {"width": 256}), "missing intrinsics"),
        (lambda: planner.plan(obs["depth"].astype(np.uint8), cam), "depth range"),
        (lambda: planner.plan(obs["depth"], cam, mask=obs["mask"][:10]), "mask"),
        (lambda: planner.plan(obs["depth"], cam, mask=np.full_like(obs["mask"], 300,
                                                                   np.int32)), "1..254"),
        (lambda: planner.plan(obs["depth"], cam, mode="grab"), "mode"),
        (lambda: planner.plan(obs["depth"], cam, mode="target", target=99), "99"),
        (lambda: planner.plan(obs["depth"], cam, settings={"feasibility": {"nope": 1}}), "nope"),
        (lambda: shelfpick.Planner(model="/nonexistent/model"), "/nonexistent/model"),
        (lambda: shelfpick.simulate(pile, extract=42), "extract"),
        (lambda: shelfpick.simulate(pile, extract=0, support=0), "support"),
        (lambda: shelfpick.make_pile(num_objects=0), "num_objects"),
        (lambda: shelfpick.make_pile(style="heap"), "heap"),
        (lambda: shelfpick.make_pile(objects="/nonexistent/objects.json"), "nonexistent"),
        (lambda: shelfpick.render({"format": "nope"}), "scene"),
    ]
    for call, word in cases:
        with pytest.raises(shelfpick.Error) as e:
            call()
        assert word in str(e.value), str(e.value)
    # And the planner still plans after them.
    assert planner.plan(obs["depth"], cam)["status"] == "action"

