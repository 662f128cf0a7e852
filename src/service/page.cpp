// The page `serve` answers at GET / (issue 41): plain HTML, CSS and JavaScript in this file,
// compiled into the binary, nothing fetched from anywhere but the service itself (POST /plan).
#include "service/page.hpp"

namespace shelfpick::service {

const char* page_html() {
  return R"PAGE(<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>shelfpick: what the planner saw</title>
<style>
body { font: 14px/1.4 system-ui, sans-serif; margin: 1em 2em; color: #222; }
h1 { font-size: 1.3em; margin: 0 0 .5em; }
form { display: grid; grid-template-columns: max-content 1fr; gap: .4em 1em; max-width: 56em;
       padding: .8em; background: #f4f4f4; border-radius: 6px; }
form label { font-weight: 600; }
textarea { font: 12px monospace; width: 100%; height: 4.5em; }
#error { color: #b00; font-weight: 600; margin: .6em 0; white-space: pre-wrap; }
#summary { margin: .6em 0; font-size: 1.05em; }
#command { font: 12px monospace; background: #f4f4f4; padding: .4em; overflow-x: auto; }
#pictures { display: flex; flex-wrap: wrap; gap: 1em; }
#pictures figure { margin: 0; }
#pictures img { max-width: 480px; border: 1px solid #ccc; image-rendering: pixelated; }
#pictures img.click { cursor: crosshair; }
table { border-collapse: collapse; margin: .6em 0; }
th, td { border: 1px solid #ccc; padding: .15em .5em; text-align: right; }
th { background: #eee; cursor: pointer; user-select: none; }
tr.chosen td { background: #dfd; font-weight: 600; }
#candidates tbody tr { cursor: pointer; }
#candidates tr.selected td { outline: 2px solid #c80; }
#candidate-view canvas { max-width: 640px; border: 1px solid #ccc; image-rendering: pixelated; }
#candidate-grid { display: flex; flex-wrap: wrap; gap: .4em; max-width: 72em; }
#candidate-grid figure { margin: 0; cursor: pointer; border: 3px solid transparent; font-size: 12px; }
#candidate-grid figure.chosen { border-color: #0a0; }
#candidate-grid figure.selected { border-color: #c80; }
#candidate-grid canvas { display: block; }
.hidden { display: none; }
</style>
</head>
<body>
<h1>shelfpick: what the planner saw</h1>
<form id="plan-form">
  <label for="depth">depth image</label>
  <input id="depth" name="depth" type="file" accept=".png,.jpg,.jpeg,.tif,.tiff" required>
  <label for="camera-file">camera JSON</label>
  <span><input id="camera-file" type="file" accept=".json"> or paste it:
    <textarea id="camera" placeholder='{"width": 256, "height": 256, "fx": 380, ...}'></textarea></span>
  <label for="depth-range">depth range (8-bit)</label>
  <input id="depth-range" placeholder="NEAR,FAR in mm, e.g. 600,800">
  <label for="mode">mode</label>
  <select id="mode"><option>safest</option><option>target</option></select>
  <label for="target-pixel">target pixel</label>
  <input id="target-pixel" placeholder="U,V (click the segmentation picture)">
  <label for="settings">planner settings</label>
  <textarea id="settings" placeholder='optional JSON, as plan --config'></textarea>
  <span></span><button id="submit" type="submit">Plan</button>
</form>
<div id="error" role="alert"></div>
<div id="result" class="hidden">
  <div id="summary"></div>
  <div id="command"></div>
  <div id="pictures"></div>
  <h2>Candidates</h2>
  <div id="candidate-grid"></div>
  <figure id="candidate-view"><canvas id="candidate-canvas"></canvas>
    <figcaption id="candidate-caption"></figcaption></figure>
  <table id="candidates"><thead></thead><tbody></tbody></table>
  <h2>The estimated pile</h2>
  <div id="picture-summary"></div>
  <table id="picture"><thead><tr><th>box</th><th>segment</th><th>size (mm)</th>
  <th>residual (mm)</th><th>sigma x, y (mm)</th><th>sigma yaw (deg)</th></tr></thead>
  <tbody></tbody></table>
  <h2>Timing</h2>
  <table id="timing"><tbody></tbody></table>
</div>
<h2>History</h2>
<div id="history-note"></div>
<table id="history"><thead><tr><th>plan</th><th>time (UTC)</th><th>result</th><th>files</th>
<th>command line</th></tr></thead><tbody></tbody></table>
<script>
"use strict";
const $ = (id) => document.getElementById(id);
let plan = null, sortKey = "rank", sortUp = true, selected = null, greyData = null;

function fmt(v) {
  if (v === null || v === undefined) return "";
  if (typeof v === "number") return Number.isInteger(v) ? String(v) : v.toFixed(3);
  return String(v);
}

function columns(cands) {
  const cols = [["rank", c => c.rank], ["extract", c => c.extract],
                ["support", c => c.support === null ? "none" : c.support],
                ["feasible", c => c.feasible ? "yes" : "no"], ["r_c", c => c.risk],
                ["outcome risk", c => c.outcome_risk], ["mean p_C", c => c.mean_p_collapse]];
  if (cands.some(c => c.sim_risk !== undefined))
    cols.push(["simulated risk", c => c.sim_risk]);
  cols.push(["why not", c => c.infeasible_reason]);
  return cols;
}

function showCandidates() {
  const cands = plan.candidates || [];
  const cols = columns(cands);
  const head = $("candidates").tHead, body = $("candidates").tBodies[0];
  head.innerHTML = "";
  body.innerHTML = "";
  const tr = head.insertRow();
  for (const [name] of cols) {
    const th = document.createElement("th");
    th.textContent = name + (name === sortKey ? (sortUp ? " \u25b2" : " \u25bc") : "");
    th.onclick = () => { sortUp = name === sortKey ? !sortUp : true; sortKey = name; showCandidates(); };
    tr.appendChild(th);
  }
  const get = (cols.find(c => c[0] === sortKey) || cols[0])[1];
  const rows = cands.slice().sort((a, b) => {
    const x = get(a), y = get(b);
    const r = (x === undefined || x === null) ? 1 : (y === undefined || y === null) ? -1
            : (x < y ? -1 : x > y ? 1 : 0);
    return sortUp ? r : -r;
  });
  const act = plan.action;
  for (const c of rows) {
    const row = body.insertRow();
    row.dataset.rank = c.rank;
    if (act && c.extract === act.extract && c.support === act.support) row.classList.add("chosen");
    if (c.rank === selected) row.classList.add("selected");
    row.title = "click: show this candidate's predicted collapse region";
    row.onclick = () => select(c.rank);
    for (const [, f] of cols) row.insertCell().textContent = fmt(f(c));
  }
}

// Run lengths (row-major, outside first) -> calls f(pixel index) for every pixel inside.
function eachInside(runs, f) {
  let at = 0;
  for (let k = 0; k < runs.length; ++k) {
    if (k % 2 === 1) for (let i = at; i < at + runs[k]; ++i) f(i);
    at += runs[k];
  }
}

// A candidate painted from plan.regions as the service paints its pictures: depth grey,
// predicted C red, S blue, E green (each 65 % colour over 35 % grey). Returns a canvas at the
// image's size and the number of C pixels painted.
function paint(c) {
  const r = plan.regions, w = r.width, h = r.height;
  const out = document.createElement("canvas");
  out.width = w; out.height = h;
  const ctx = out.getContext("2d");
  const img = ctx.createImageData(w, h), px = img.data;
  px.set(greyData);
  const label = new Uint8Array(w * h);
  const rc = r.candidates.find(x => x.rank === c.rank);
  if (rc && rc.collapse_runs) eachInside(rc.collapse_runs, i => { label[i] = 3; });
  const seg = (id) => r.segments.find(s => s.id === id);
  if (c.support !== null && seg(c.support)) eachInside(seg(c.support).runs, i => { label[i] = 2; });
  if (seg(c.extract)) eachInside(seg(c.extract).runs, i => { label[i] = 1; });
  const colour = [null, [0, 200, 0], [0, 80, 230], [230, 0, 0]];
  let red = 0;
  for (let i = 0; i < w * h; ++i) {
    const k = label[i];
    if (!k) continue;
    if (k === 3) ++red;
    for (let ch = 0; ch < 3; ++ch) px[4 * i + ch] = Math.round(0.35 * px[4 * i + ch] + 0.65 * colour[k][ch]);
  }
  ctx.putImageData(img, 0, 0);
  return {canvas: out, red: red, tools: rc};
}

// The tools on a canvas drawn `scale` times the image's size: suction o, support x.
function markTools(ctx, tools, scale, m) {
  ctx.lineWidth = Math.max(1, m / 3);
  ctx.strokeStyle = "#fff";
  if (tools && tools.suction_px) {
    ctx.beginPath();
    ctx.arc(tools.suction_px[0] * scale, tools.suction_px[1] * scale, m, 0, 2 * Math.PI);
    ctx.stroke();
  }
  if (tools && tools.support_px) {
    const [x, y] = [tools.support_px[0] * scale, tools.support_px[1] * scale];
    ctx.beginPath();
    ctx.moveTo(x - m, y - m); ctx.lineTo(x + m, y + m); ctx.moveTo(x + m, y - m); ctx.lineTo(x - m, y + m);
    ctx.stroke();
  }
}

function pairText(c) {
  return "E" + c.extract + (c.support === null ? " -" : " S" + c.support);
}

// Every candidate as a small picture in rank order (the chosen framed, infeasible crossed out);
// a click shows it large.
function drawGrid() {
  const box = $("candidate-grid");
  box.innerHTML = "";
  if (!plan.regions || !greyData) return;
  const r = plan.regions, act = plan.action, tw = 160, th = Math.round(160 * r.height / r.width);
  for (const c of plan.candidates || []) {
    const p = paint(c);
    const fig = document.createElement("figure");
    const cv = document.createElement("canvas");
    cv.width = tw; cv.height = th;
    const ctx = cv.getContext("2d");
    ctx.drawImage(p.canvas, 0, 0, tw, th);
    markTools(ctx, p.tools, tw / r.width, 4);
    if (!c.feasible) {
      ctx.strokeStyle = "#e00"; ctx.lineWidth = 2;
      ctx.beginPath(); ctx.moveTo(0, 0); ctx.lineTo(tw, th); ctx.moveTo(tw, 0); ctx.lineTo(0, th); ctx.stroke();
    }
    cv.dataset.rank = c.rank;
    if (act && c.extract === act.extract && c.support === act.support) fig.classList.add("chosen");
    if (c.rank === selected) fig.classList.add("selected");
    fig.onclick = () => select(c.rank);
    fig.title = "click: show this candidate large";
    const cap = document.createElement("figcaption");
    cap.textContent = "#" + c.rank + " " + pairText(c) + (c.risk !== null ? " " + fmt(c.risk) : "");
    fig.append(cv, cap);
    box.appendChild(fig);
  }
}

// The selected candidate, large.
function drawCandidate() {
  const c = (plan.candidates || []).find(x => x.rank === selected);
  const canvas = $("candidate-canvas");
  if (!plan.regions || !c || !greyData) { $("candidate-view").classList.add("hidden"); return; }
  $("candidate-view").classList.remove("hidden");
  const r = plan.regions, scale = 2, p = paint(c);
  canvas.width = r.width * scale; canvas.height = r.height * scale;
  const ctx = canvas.getContext("2d");
  ctx.imageSmoothingEnabled = false;
  ctx.drawImage(p.canvas, 0, 0, canvas.width, canvas.height);
  markTools(ctx, p.tools, scale, Math.max(6, canvas.width / 80));
  canvas.dataset.rank = selected;
  $("candidate-caption").textContent = "candidate #" + c.rank + ": extract " + c.extract
      + (c.support === null ? ", no support" : ", hold " + c.support)
      + (c.risk !== null ? ", r_c " + fmt(c.risk) : ", not scored") + (c.feasible ? "" : ", infeasible")
      + ", predicted C " + p.red + " px (red; p_C > " + r.threshold + ")"
      + " \u2014 click a row of the table or a small picture for another";
}

function select(rank) {
  selected = rank;
  showCandidates();
  drawCandidate();
  for (const f of $("candidate-grid").children)
    f.classList.toggle("selected", Number(f.firstChild.dataset.rank) === rank);
}

function showPictures(pictures) {
  const box = $("pictures");
  box.innerHTML = "";
  const first = ["segmentation.png", "chosen.png", "candidates.png", "estimate.png"];
  const rank = (n) => first.includes(n) ? first.indexOf(n) : first.length;
  const entries = Object.entries(pictures || {}).sort((a, b) => rank(a[0]) - rank(b[0]));
  for (const [name, data] of entries) {
    const fig = document.createElement("figure");
    const img = document.createElement("img");
    img.src = "data:image/png;base64," + data;
    img.alt = name;
    if (name === "segmentation.png") {
      img.className = "click";
      img.title = "click: plan with this pixel as the target";
      img.onclick = (e) => {
        const u = Math.round(e.offsetX * img.naturalWidth / img.clientWidth);
        const v = Math.round(e.offsetY * img.naturalHeight / img.clientHeight);
        $("target-pixel").value = u + "," + v;
        $("mode").value = "target";
        $("plan-form").requestSubmit();
      };
    }
    const cap = document.createElement("figcaption");
    cap.textContent = name;
    fig.append(img, cap);
    box.appendChild(fig);
  }
}

function command() {
  const f = $("depth").files[0];
  let c = "shelfpick plan --depth " + (f ? f.name : "DEPTH") + " --camera camera.json";
  if ($("depth-range").value.trim()) c += " --depth-range " + $("depth-range").value.trim();
  if ($("mode").value === "target") c += " --mode target";
  if ($("target-pixel").value.trim()) c += " --target-pixel " + $("target-pixel").value.trim();
  if ($("settings").value.trim()) c += " --config settings.json";
  return c;
}

function show(j) {
  plan = j;
  $("result").classList.remove("hidden");
  const a = j.action;
  $("summary").textContent = a
      ? "Extract segment " + a.extract + (a.support === null ? ", no support" : ", hold segment " + a.support)
        + " (r_c " + fmt(a.risk) + (a.outcome_risk !== undefined ? ", outcome risk " + fmt(a.outcome_risk) : "")
        + (a.sim_risk !== undefined ? ", simulated risk " + fmt(a.sim_risk) : "")
        + "), " + (j.segments || []).length + " segments, " + (j.candidates || []).length + " candidates"
      : "No safe action: " + (j.no_action_reason || j.status);
  $("command").textContent = command();
  showPictures(j.pictures);
  const act = j.action, first = (j.candidates || [])[0];
  const chosen = act && (j.candidates || []).find(c => c.extract === act.extract && c.support === act.support);
  selected = chosen ? chosen.rank : (first ? first.rank : null);
  showCandidates();
  greyData = null;
  drawCandidate();
  drawGrid();
  if (j.regions && j.regions.depth_grey_png) {
    const g = new Image();
    g.onload = () => {
      if (plan !== j) return;  // a newer plan came first
      const k = document.createElement("canvas");
      k.width = j.regions.width; k.height = j.regions.height;
      const ctx = k.getContext("2d");
      ctx.drawImage(g, 0, 0);
      greyData = ctx.getImageData(0, 0, k.width, k.height).data;
      drawCandidate();
      drawGrid();
    };
    g.src = "data:image/png;base64," + j.regions.depth_grey_png;
  }
  const pb = $("picture").tBodies[0];
  pb.innerHTML = "";
  const pic = j.picture;
  $("picture-summary").textContent = !pic ? "No estimate (verification off)." :
      "Render residual " + fmt(pic.residual_mm) + " mm over the objects' pixels (" +
      fmt(pic.residual_before_fit_mm) + " mm before the fit); " + pic.boxes.length + " boxes, " +
      pic.boxes.filter((b) => b.hidden).length + " hidden; " + pic.completions.length +
      " completions; " + fmt(pic.ms.total) + " ms.";
  if (pic) pic.boxes.forEach((b, i) => {
    const r = pb.insertRow();
    r.insertCell().textContent = i;
    r.insertCell().textContent = b.hidden ? "hidden" : b.segment;
    r.insertCell().textContent = b.size_m.map((v) => Math.round(v * 1000)).join(" x ");
    r.insertCell().textContent = b.residual_mm < 0 ? "-" : fmt(b.residual_mm);
    r.insertCell().textContent = fmt(b.sigma_position_m[0] * 1000) + ", " +
        fmt(b.sigma_position_m[1] * 1000);
    r.insertCell().textContent = fmt(b.sigma_rotation_deg[2]);
  });
  const t = $("timing").tBodies[0];
  t.innerHTML = "";
  for (const [k, v] of Object.entries(j.timing_ms || {})) {
    const r = t.insertRow();
    r.insertCell().textContent = k;
    r.insertCell().textContent = fmt(v) + " ms";
  }
}

async function showHistory(current) {
  let h = null;
  try { h = await (await fetch("/history")).json(); } catch (_) { return; }
  const body = $("history").tBodies[0];
  body.innerHTML = "";
  $("history-note").textContent = h.kept > 0 ? "The service keeps its last " + h.kept + " plans."
                                             : "The service keeps no plans (serve --history 0).";
  for (const p of h.plans || []) {
    const row = body.insertRow();
    if (p.id === current) row.className = "chosen";
    row.insertCell().textContent = p.id;
    row.insertCell().textContent = p.time;
    row.insertCell().textContent = p.summary;
    const a = document.createElement("a");
    a.href = p.zip;
    a.textContent = "plan-" + p.id + ".zip";
    row.insertCell().appendChild(a);
    const cmd = row.insertCell();
    cmd.textContent = p.command;
    cmd.style.textAlign = "left";
    cmd.style.fontFamily = "monospace";
    if (p.id === current) $("command").textContent = p.command;
  }
}
showHistory(null);

$("camera-file").onchange = async () => {
  const f = $("camera-file").files[0];
  if (f) $("camera").value = await f.text();
};

$("plan-form").onsubmit = async (e) => {
  e.preventDefault();
  $("error").textContent = "";
  const fd = new FormData();
  const depth = $("depth").files[0];
  if (!depth) { $("error").textContent = "depth: choose a depth image"; return; }
  fd.append("depth", depth, depth.name);
  fd.append("camera", $("camera").value.trim() || "{}");
  for (const [id, key] of [["depth-range", "depth_range"], ["target-pixel", "target_pixel"],
                           ["settings", "settings"]])
    if ($(id).value.trim()) fd.append(key, $(id).value.trim());
  fd.append("mode", $("mode").value);
  $("submit").disabled = true;
  try {
    const res = await fetch("/plan?pictures=page", { method: "POST", body: fd });
    let j = null;
    try { j = await res.json(); } catch (_) { j = null; }
    if (!res.ok || !j) {
      $("error").textContent = (j && j.error) ? j.error : ("the service answered " + res.status);
      return;
    }
    show(j);
    const kept = res.headers.get("X-Shelfpick-History");
    await showHistory(kept ? Number(kept) : null);
  } catch (err) {
    $("error").textContent = "no answer from the service: " + err;
  } finally {
    $("submit").disabled = false;
  }
};
</script>
</body>
</html>
)PAGE";
}

}  // namespace shelfpick::service
