// nf-pin report.html: the 3-D arms (meshcat's viewer) and the plots (uPlot) on one time cursor.
// Everything this script reads is in the page: #nf-report-meta (JSON), #nf-report-scene (meshcat
// commands, msgpack + base64), #nf-report-data (float32 series, byte-shuffled, gzip, base64).
(function () {
  "use strict";
  var R = JSON.parse(document.getElementById("nf-report-meta").textContent);
  var N = R.n, RATE = R.motion_rate;
  var byName = {};
  R.scenarios.forEach(function (s) { byName[s.name] = s; });
  var state = { scenario: R.scenarios[0].name, t: 0, playing: false, speed: 1, signal: "norm",
                selected: {}, focus: null, log: true };
  // selected at first: every controller whose runs all completed (a diverged run's torques would
  // flatten every other curve); the reader can add it back
  function divergedSomewhere(name) {
    return R.scenarios.some(function (s) { return s.runs[name] && s.runs[name].diverged; });
  }
  R.controllers.forEach(function (c) { state.selected[c.name] = !divergedSomewhere(c.name); });
  if (!R.controllers.some(function (c) { return state.selected[c.name]; })) {
    R.controllers.forEach(function (c) { state.selected[c.name] = true; });
  }
  state.focus = R.controllers.some(function (c) { return c.name === "nf"; }) ? "nf" : R.controllers[0].name;
  var series = {};      // key -> Float32Array (motion q, plot envelopes)
  var charts = [];      // {u, cursor, panel}
  var nodes = {};       // controller / "desired" -> [SceneNode per geometry]
  var trails = {};      // scenario -> {controller: THREE.Line, desired: THREE.Line}
  var viewer = null, THREE = null;
  var readyResolve, readyReject;
  var ready = new Promise(function (res, rej) { readyResolve = res; readyReject = rej; });

  // ------------------------------------------------------------------ data
  function b64bytes(text) {
    var bin = atob(text.trim()), out = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
    return out;
  }
  function inflate(bytes) {
    var stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("gzip"));
    return new Response(stream).arrayBuffer().then(function (buf) { return new Uint8Array(buf); });
  }
  function unshuffle(raw, offset, count) {
    var out = new Uint8Array(4 * count);
    for (var b = 0; b < 4; b++) {
      var plane = offset + b * count;
      for (var i = 0; i < count; i++) out[4 * i + b] = raw[plane + i];
    }
    return new Float32Array(out.buffer);
  }

  // ------------------------------------------------------------------ kinematics (Pinocchio's oMi)
  // 4x4 matrices, column-major (three.js order): m[c * 4 + r].
  function mul(a, b) {
    var o = new Float64Array(16);
    for (var c = 0; c < 4; c++) for (var r = 0; r < 4; r++) {
      var s = 0;
      for (var k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k];
      o[c * 4 + r] = s;
    }
    return o;
  }
  function jointMotion(j, q) {
    var a = j.axis, m = new Float64Array(16);
    m[15] = 1;
    if (j.kind === "P") {
      m[0] = m[5] = m[10] = 1;
      m[12] = a[0] * q; m[13] = a[1] * q; m[14] = a[2] * q;
      return m;
    }
    var c = Math.cos(q), s = Math.sin(q), v = 1 - c, x = a[0], y = a[1], z = a[2];  // Rodrigues
    m[0] = c + x * x * v;     m[4] = x * y * v - z * s; m[8] = x * z * v + y * s;
    m[1] = y * x * v + z * s; m[5] = c + y * y * v;     m[9] = y * z * v - x * s;
    m[2] = z * x * v - y * s; m[6] = z * y * v + x * s; m[10] = c + z * z * v;
    return m;
  }
  var LOG_FLOOR = 1e-15;  // rad: the log-scale error plot's lowest floor (the axis starts at the data's smallest value)
  var SPIKE_UNTIL = 1.0;  // s: torque axes are scaled to t >= 1 s; the t = 0 spike of the initial error is marked
  var IDENTITY = new Float64Array([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]);
  var jointPlacements = R.tree.joints.map(function (j) { return new Float64Array(j.placement); });
  function forward(q) {  // oMi for i = 0 (universe) .. n
    var oMi = [IDENTITY];
    R.tree.joints.forEach(function (j, k) {
      oMi.push(mul(mul(oMi[j.parent], jointPlacements[k]), jointMotion(j, q[k])));
    });
    return oMi;
  }
  var toolPlacement = new Float64Array(R.tree.tool.placement);
  function tipOf(oMi) {
    var m = mul(oMi[R.tree.tool.joint], toolPlacement);
    return [m[12], m[13], m[14]];
  }

  // ------------------------------------------------------------------ time series
  function motion(key) { return series[key]; }
  function qAt(arr, count, t) {  // linear interpolation of the motion samples at time t
    var f = Math.max(0, Math.min(count - 1, (t - sc().t0) * RATE)), i = Math.min(Math.floor(f), count - 2), w = f - i;
    var q = new Array(N);
    if (count < 2) { for (var j = 0; j < N; j++) q[j] = arr[j]; return q; }
    for (var k = 0; k < N; k++) q[k] = (1 - w) * arr[i * N + k] + w * arr[(i + 1) * N + k];
    return q;
  }
  function sc() { return byName[state.scenario]; }
  function runEnd(name) { var r = sc().runs[name]; return r ? r.end : 0; }

  // ------------------------------------------------------------------ 3-D scene
  function setupScene() {
    THREE = MeshCat.THREE;
    var pane = document.getElementById("scene");
    viewer = new MeshCat.Viewer(pane);
    window.viewer = viewer;
    // meshcat sizes its canvas to the window's height (on load and resize): size it to the pane
    var paneSize = viewer.set_3d_pane_size.bind(viewer);
    viewer.set_3d_pane_size = function (w, h) {
      paneSize(w === undefined ? pane.clientWidth : w, h === undefined ? pane.clientHeight : h);
    };
    JSON.parse(document.getElementById("nf-report-scene").textContent).forEach(function (c) {
      viewer.handle_command_bytearray(b64bytes(c));
    });
    var groups = R.controllers.map(function (c) { return c.name; }).concat(["desired"]);
    groups.forEach(function (g) {
      nodes[g] = R.geoms.map(function (geom) {
        return viewer.scene_tree.find(["meshcat", R.root, "arms", g, "visuals", geom.node]);
      });
    });
    R.scenarios.forEach(function (s) {
      trails[s.name] = {};
      var entries = R.controllers.filter(function (c) { return s.runs[c.name]; })
        .map(function (c) { return [c.name, s.name + "/" + c.name + "/q", s.runs[c.name].samples, c.color]; });
      entries.push(["desired", s.name + "/qd", s.motion_samples, R.desired_color]);
      entries.forEach(function (e) {
        var arr = motion(e[1]), count = e[2], pos = new Float32Array(3 * count), q = new Array(N), ok = 0;
        for (var k = 0; k < count; k++) {
          for (var j = 0; j < N; j++) q[j] = arr[k * N + j];
          var p = tipOf(forward(q));
          if (!isFinite(p[0] + p[1] + p[2])) break;
          pos[3 * k] = p[0]; pos[3 * k + 1] = p[1]; pos[3 * k + 2] = p[2]; ok = k + 1;
        }
        var geometry = new THREE.BufferGeometry();
        geometry.setAttribute("position", new THREE.BufferAttribute(pos, 3));
        geometry.setDrawRange(0, ok);
        var line = new THREE.Line(geometry, new THREE.LineBasicMaterial({ color: e[3], linewidth: 2 }));
        line.userData.count = ok;
        line.frustumCulled = false;
        viewer.scene_tree.find(["meshcat", R.root, "tips", s.name, e[0]]).set_object(line);
        trails[s.name][e[0]] = line;
      });
    });
    var cam = R.camera;  // the camera sits in meshcat's y-up "rotated" frame: world (x, y, z) -> (x, z, -y)
    viewer.camera.position.set(cam.eye[0], cam.eye[2], -cam.eye[1]);
    viewer.controls.target.set(cam.target[0], cam.target[2], -cam.target[1]);
    viewer.controls.update();
    resizeScene();
    window.addEventListener("resize", resizeScene);
  }
  function resizeScene() {
    var pane = document.getElementById("scene");
    viewer.set_3d_pane_size(pane.clientWidth, pane.clientHeight);
  }
  function updateScene() {
    var s = sc(), t = state.t;
    R.controllers.forEach(function (c) {
      var run = s.runs[c.name], show = !!(run && state.selected[c.name]);
      if (show) place(nodes[c.name], qAt(motion(s.name + "/" + c.name + "/q"), run.samples, Math.min(t, run.end)));
      nodes[c.name].forEach(function (n) { n.object.visible = show; });
    });
    place(nodes.desired, qAt(motion(s.name + "/qd"), s.motion_samples, t));
    R.scenarios.forEach(function (other) {
      var group = trails[other.name];
      Object.keys(group).forEach(function (name) {
        var line = group[name], on = other.name === s.name && (name === "desired" || state.selected[name]);
        line.visible = on;
        if (on && name !== "desired") {
          var k = Math.max(0, Math.min(line.userData.count, Math.floor((Math.min(t, runEnd(name)) - s.t0) * RATE) + 1));
          var start = Math.max(0, k - Math.round(R.trail_seconds * RATE));  // the last trail_seconds
          line.geometry.setDrawRange(start, k - start);
        }
      });
    });
    viewer.set_dirty();
  }
  function place(list, q) {
    var oMi = forward(q);
    list.forEach(function (node, k) {
      var g = R.geoms[k];
      node.set_transform(Array.from(mul(oMi[g.joint], new Float64Array(g.placement))));
    });
  }

  // ------------------------------------------------------------------ overlay
  function updateOverlay() {
    var s = sc(), t = state.t, html = ["<div class='row'><b>" + s.name + "</b> t = " + t.toFixed(2) + " s</div>"];
    var qd = qAt(motion(s.name + "/qd"), s.motion_samples, t);
    R.controllers.forEach(function (c) {
      var run = s.runs[c.name];
      if (!run || !state.selected[c.name]) return;
      var text;
      if (t > run.end + 1e-9) text = "stopped at " + run.end.toFixed(2) + " s" + (run.diverged ? " (diverged)" : "");
      else {
        var q = qAt(motion(s.name + "/" + c.name + "/q"), run.samples, t), e = 0;
        for (var j = 0; j < N; j++) e += (q[j] - qd[j]) * (q[j] - qd[j]);
        text = "&#8214;e&#8214; = " + Math.sqrt(e).toExponential(2) + " rad";
      }
      html.push("<div class='row'><span class='swatch' style='background:" + c.color + "'></span>" + esc(c.label) +
                ": " + text + "</div>");
    });
    if (s.disturbance) {
      var on = t >= s.disturbance.onset;
      html.push("<span class='dist " + (on ? "on" : "off") + "'>" + (on ? "disturbance ON: &tau;<sub>d</sub> = [" +
        s.disturbance.torque.map(function (v) { return v.toPrecision(3); }).join(", ") + "] N m" :
        "disturbance off until t = " + s.disturbance.onset + " s") + "</span>");
    }
    if (s.payload) html.push("<div class='row'>payload +" + s.payload.toPrecision(3) + " kg (unknown to the controllers)</div>");
    document.getElementById("overlay").innerHTML = html.join("");
    document.getElementById("clock").textContent = "t = " + t.toFixed(2) + " / " + (s.t0 + s.duration).toFixed(2) + " s";
    var slider = document.getElementById("slider");
    slider.max = String(s.t0 + s.duration);
    slider.min = String(s.t0);
    if (document.activeElement !== slider) slider.value = String(t);
    document.getElementById("play").innerHTML = state.playing ? "&#10074;&#10074;" : "&#9654;";
  }
  function esc(text) {
    return String(text).replace(/[&<>"']/g, function (ch) {
      return { "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" }[ch];
    });
  }

  // ------------------------------------------------------------------ plots
  function plotX(s) {
    if (!series[s.name + "/xs"]) series[s.name + "/xs"] = Array.from(series[s.name + "/x"]);
    return series[s.name + "/xs"];
  }
  function column(s, c, col) {  // one column of a run's plot envelope (NaN -> null: a gap)
    var key = s.name + "/" + c + "/plot/" + col;
    if (series[key]) return series[key];
    var arr = series[s.name + "/" + c + "/plot"], width = 1 + 2 * N, count = s.plot_points, out = new Array(count);
    for (var i = 0; i < count; i++) {
      var v = arr ? arr[i * width + col] : NaN;
      out[i] = isFinite(v) ? v : null;
    }
    series[key] = out;
    return out;
  }
  function cursorPlugin(panel) {
    return { hooks: { ready: function (u) {
      var line = document.createElement("div");
      line.className = "nf-cursor";
      u.over.appendChild(line);
      var entry = { u: u, line: line, panel: panel };
      charts.push(entry);
      updateCursors();
      var dragging = false;
      function seekFrom(ev) {
        var rect = u.over.getBoundingClientRect(), x = u.posToVal(ev.clientX - rect.left, "x");
        if (isFinite(x)) seek(x, true);
      }
      u.over.addEventListener("pointerdown", function (ev) { dragging = true; pause(); seekFrom(ev); });
      u.over.addEventListener("pointermove", function (ev) { if (dragging) seekFrom(ev); });
      window.addEventListener("pointerup", function () { if (dragging) { dragging = false; writeHash(); } });
    } } };
  }
  function chartWidth(id) { return Math.max(280, document.getElementById(id).clientWidth - 2); }
  function makeChart(id, seriesSpec, data, opts) {
    var el = document.getElementById(id);
    el.innerHTML = "";
    var spec = {
      width: chartWidth(id), height: opts.height || 190, plugins: [cursorPlugin(opts.panel || null)],
      cursor: { drag: { x: false, y: false }, points: { show: false } },
      legend: { show: opts.legend !== false, live: false },
      scales: { x: { time: false }, y: opts.log ? { distr: 3, log: 10 } : { auto: true } },
      axes: [{ label: "t (s)", size: 36 }, { size: 70, space: 24, values: function (u, v) {
        var step = v.length > 1 ? Math.abs(v[1] - v[0]) : 0;
        return v.map(function (x) {
          if (x === null) return "";
          if (Math.abs(x) < step * 1e-6 || x === 0) return "0";
          if (opts.log) return x.toExponential(0);
          if (Math.abs(x) < 1e-3 || Math.abs(x) >= 1e4) return x.toExponential(step && Math.abs(x / step) >= 10 ? 2 : 1);
          return +x.toPrecision(3) + "";
        });
      } }],
      series: [{ label: "t" }].concat(seriesSpec),
    };
    if (opts.xrange) spec.scales.x.range = function () { return opts.xrange; };
    var yr = yRange(opts.rangeData || data, opts);
    if (yr) spec.scales.y.range = function () { return yr; };
    return new uPlot(spec, data, el);
  }
  function yRange(data, opts) {
    // the y axis covers the data (from opts.from s on when given): padded, never a collapsed range
    var lo = Infinity, hi = -Infinity, x = data[0];
    for (var k = 1; k < data.length; k++) {
      var col = data[k];
      for (var i = 0; i < col.length; i++) {
        var v = col[i];
        if (v === null || !isFinite(v) || (opts.from !== undefined && x[i] < opts.from)) continue;
        if (opts.log && v <= 0) continue;
        if (v < lo) lo = v;
        if (v > hi) hi = v;
      }
    }
    if (!isFinite(lo) || !isFinite(hi)) return null;
    if (opts.log) return [Math.max(lo / 2, LOG_FLOOR), Math.max(hi * 2, lo * 10)];
    var pad = (hi - lo) * 0.08 || Math.max(Math.abs(hi) * 0.1, 1e-12);
    return [lo - pad, hi + pad];
  }
  function destroyCharts(panel) {
    charts = charts.filter(function (e) {
      if (e.panel === panel) { e.u.destroy(); return false; }
      return true;
    });
  }
  function buildMainPlots() {
    destroyCharts("main");
    var s = sc(), x = plotX(s), names = R.controllers.filter(function (c) { return s.runs[c.name]; });
    var errCol = state.signal === "norm" ? 0 : 1 + Number(state.signal);
    var tauJoint = state.signal === "norm" ? 0 : Number(state.signal);
    var log = state.log && state.signal === "norm";
    var err = [x], tau = [x];
    var spec = names.map(function (c) {
      var col = column(s, c.name, errCol);
      if (log) col = col.map(function (v) { return v === null ? null : Math.max(v, LOG_FLOOR); });
      err.push(col);
      tau.push(column(s, c.name, 1 + N + tauJoint));
      return { label: c.label, stroke: c.color, width: 1.25, show: !!state.selected[c.name] };
    });
    var shown = function (data) {  // the selected controllers' columns, for the axis ranges
      return [data[0]].concat(data.slice(1).filter(function (_, k) { return spec[k].show; }));
    };
    makeChart("plot-error", spec, err, { panel: "main", log: log, height: 210, legend: false, rangeData: shown(err) });
    makeChart("plot-torque", spec.map(function (o) { return Object.assign({}, o); }), tau,
              { panel: "main", height: 210, legend: false, from: s.t0 + SPIKE_UNTIL, rangeData: shown(tau) });
    document.querySelectorAll("#right .plot-title")[0].innerHTML =
      state.signal === "norm" ? "tracking error norm &#8214;e&#8214; = &#8214;q &minus; q<sub>d</sub>&#8214; (rad)"
                              : "tracking error e = q<sub>" + (tauJoint + 1) + "</sub> &minus; q<sub>d," + (tauJoint + 1) + "</sub> (rad)";
    var spike = 0;  // the largest |tau| before t = 1 s among the shown runs: off the axis, marked in the title
    tau.slice(1).forEach(function (col, k) {
      if (!spec[k].show) return;
      for (var i = 0; i < x.length && x[i] < s.t0 + SPIKE_UNTIL; i++) if (col[i] !== null) spike = Math.max(spike, Math.abs(col[i]));
    });
    document.querySelectorAll("#right .plot-title")[1].innerHTML =
      "control torque &tau;<sub>" + (tauJoint + 1) + "</sub> (N m)" + (state.signal === "norm" ? " (joint 1; pick a joint above)" : "") +
      " <span class='spike'>axis scaled to t &ge; " + SPIKE_UNTIL + " s; the t = 0 spike of the initial error reaches |&tau;| = " +
      (+spike.toPrecision(3)) + " N m</span>";
    updateCursors();
  }
  function buildPaperPanels() {
    destroyCharts("paper");
    var s = sc(), x = plotX(s), c = state.focus, end = s.t0 + s.duration;
    var ranges = [[s.t0, Math.min(end, s.t0 + 10)], [Math.max(s.t0, end - 10), end]];
    var dash = [[], [2, 3], [7, 3], [7, 3, 2, 3]], color = (R.controllers.filter(function (k) { return k.name === c; })[0] || {}).color;
    ["panel-a", "panel-b"].forEach(function (id, p) {
      var lo = ranges[p][0], hi = ranges[p][1], idx = [];
      for (var i = 0; i < x.length; i++) if (x[i] >= lo && x[i] <= hi) idx.push(i);
      var data = [idx.map(function (i) { return x[i]; })], spec = [];
      for (var j = 0; j < N; j++) {
        var col = column(s, c, 1 + j);
        data.push(idx.map(function (i) { return col[i]; }));
        spec.push({ label: "e" + (j + 1) + " (" + R.joint_names[j] + ")", stroke: color, dash: dash[j % dash.length],
                    width: 1.25 });
      }
      makeChart(id, spec, data, { panel: "paper", xrange: [lo, hi], height: 190 });
    });
    updateCursors();
  }
  function updateCursors() {
    charts.forEach(function (e) {
      var x = e.u.valToPos(state.t, "x"), min = e.u.scales.x.min, max = e.u.scales.x.max;
      e.line.style.display = state.t >= min && state.t <= max ? "block" : "none";
      e.line.style.left = x + "px";
    });
  }
  function applySelectionToPlots() {  // rebuilt: the axes cover the selected runs' data
    if (charts.length) buildMainPlots();
  }

  // ------------------------------------------------------------------ tables
  function norm(v) {
    if (Array.isArray(v)) return Math.sqrt(v.reduce(function (a, x) { return a + x * x; }, 0));
    return typeof v === "number" ? v : NaN;
  }
  function fmt(v, digits) {
    digits = digits || 3;
    if (v === null || v === undefined) return "-";
    if (Array.isArray(v)) return v.map(function (x) { return fmt(x, digits); }).join(", ");
    if (typeof v === "number") return isFinite(v) ? +v.toPrecision(digits) + "" : String(v);
    if (typeof v === "boolean") return v ? "yes" : "no";
    return esc(v);
  }
  function windowLabel() {
    var w = R.metrics.length && typeof R.metrics[0].window === "number" ? R.metrics[0].window : 10;
    return +w.toPrecision(3) + " s";
  }
  var COLUMNS = [["scenario", "scenario"], ["controller", "controller"], ["status", "status"], ["neurons", "neurons"],
    ["rms_first10", "RMS first " + windowLabel() + " (rad)"], ["rms_last10", "RMS last " + windowLabel() + " (rad)"],
    ["max_last10", "max last " + windowLabel() + " (rad)"],
    ["tau_rms", "RMS torque (N m)"], ["tau_peak_after1", "max torque after 1 s (N m)"],
    ["saturated_fraction", "saturated (fraction of time)"], ["limits", "URDF limits"]];
  function limitsText(m) {  // what the run asked beyond the URDF (Metrics' *_limit_exceeded)
    var parts = [], e = m.effort_limit_exceeded, v = m.velocity_limit_exceeded, q = m.position_limit_exceeded;
    if (e) parts.push("torque " + (+e.max_ratio.toPrecision(3)) + "x");
    if (v) parts.push("velocity " + (+v.max_ratio.toPrecision(3)) + "x" +
                      (typeof v.until === "number" && v.until < 1 ? " (t < 1 s only)" : ""));
    if (q) parts.push("range +" + (+q.max_excess.toPrecision(3)));
    return parts.length ? parts.join(", ") : "within";
  }
  // the windowed figures Metrics.to_dict() withholds for a diverged run
  var WITHHELD = ["rms_first10", "max_first10", "rms_last10", "max_last10", "tau_peak_after1", "tau_rms_last10",
    "tau_max_last10"];
  function statusText(m) {
    if (m.status === "diverged" || m.diverged)
      return "diverged" + (typeof m.t_diverged === "number" ? " at t = " + (+m.t_diverged.toPrecision(4)) + " s" : "");
    return m.status || "tracking";
  }
  var sortBy = { key: null, dir: 1 };
  function metricsTable() {
    var rows = R.metrics.slice();
    if (sortBy.key) rows.sort(function (a, b) {
      var x = a[sortBy.key], y = b[sortBy.key];
      var nx = Array.isArray(x) || typeof x === "number" ? norm(x) : null, ny = Array.isArray(y) || typeof y === "number" ? norm(y) : null;
      var r = nx !== null && ny !== null ? (nx - ny) : String(x).localeCompare(String(y));
      return sortBy.dir * (isNaN(r) ? 0 : r);
    });
    var h = ["<table id='metrics-data'><thead><tr>"];
    COLUMNS.forEach(function (c) {
      var cls = sortBy.key === c[0] ? (sortBy.dir > 0 ? "sorted-asc" : "sorted-desc") : "";
      h.push("<th data-key='" + c[0] + "' class='" + cls + "'>" + c[1] + "</th>");
    });
    h.push("</tr></thead><tbody>");
    rows.forEach(function (m) {
      h.push("<tr class='" + (m.scenario === state.scenario ? "current" : "") + "'>");
      COLUMNS.forEach(function (c) {
        var v = m[c[0]], bad = c[0] === "status" && statusText(m) !== "tracking";
        if (c[0] === "status") v = statusText(m);
        if (c[0] === "limits") { v = limitsText(m); bad = v !== "within" && v.indexOf("only") < 0; }
        var withheld = (v === null || v === undefined) && m.diverged && WITHHELD.indexOf(c[0]) >= 0;
        h.push("<td class='" + (typeof v === "number" || Array.isArray(v) ? "num" : "") + (bad ? " bad" : "") + "'>" +
               (withheld ? "<span title='the run diverged: no error figures'>(diverged)</span>" :
                fmt(v, c[0].indexOf("tau") === 0 ? 4 : 3)) + "</td>");
      });
      h.push("</tr>");
    });
    h.push("</tbody></table><p class='hint'>Per-joint values are listed q1, q2, ...; sorting uses their Euclidean norm. " +
           "A diverged run shows no error figures (its torques are those of what was run). " +
           "metrics.csv and metrics.json hold the same numbers.</p>");
    var el = document.getElementById("metrics-table");
    el.innerHTML = h.join("");
    el.querySelectorAll("th").forEach(function (th) {
      th.addEventListener("click", function () {
        var key = th.getAttribute("data-key");
        sortBy.dir = sortBy.key === key ? -sortBy.dir : 1;
        sortBy.key = key;
        metricsTable();
      });
    });
  }
  function checkTables() {
    var p = R.properties, el = document.getElementById("properties");
    if (!p || !p.properties) el.innerHTML = "<p>Not checked in this run (see <code>nf-pin verify</code>).</p>";
    else {
      var h = ["<table><thead><tr><th>property</th><th>holds</th><th>explanation</th></tr></thead><tbody>"];
      p.properties.forEach(function (x) {
        h.push("<tr><td>" + esc(x.name) + "</td><td class='" + (x.holds ? "good" : "bad") + "'>" + (x.holds ? "yes" : "no") +
               "</td><td>" + esc(x.explanation || "") + "</td></tr>");
      });
      el.innerHTML = h.join("") + "</tbody></table>";
    }
    var g = R.gain_conditions, keys = Object.keys(g || {}).sort(), gh = [];
    keys.forEach(function (k) {
      var gc = g[k];
      if (gc.error) gh.push("<li>" + esc(k) + ": could not be evaluated (" + esc(gc.error) + ")</li>");
      else gh.push("<li>" + esc(k) + ": K_m = " + fmt(gc.K_m, 4) + " vs M_G + 3/2 V_max (1 + 1/r_m) = " + fmt(gc.rhs, 4) +
                   " (M_G = " + fmt(gc.M_G, 4) + ", V_max = " + fmt(gc.V_max, 4) + "): <b class='" +
                   (gc.holds ? "good" : "bad") + "'>" + (gc.holds ? "holds" : "does not hold") + "</b></li>");
    });
    document.getElementById("gains").innerHTML = gh.length ? "<ul>" + gh.join("") + "</ul>" : "<p>No NF run in this report.</p>";
    var ch = (R.claims || []).map(function (v) {
      var good = /^holds/.test(v.verdict);
      return "<li>" + esc(v.claim) + " <b class='" + (good ? "good" : "bad") + "'>" + esc(v.verdict) + ".</b> " +
             esc(v.evidence || "") + "</li>";
    });
    document.getElementById("claim-list").innerHTML = ch.length ? "<ul>" + ch.join("") + "</ul>" :
      "<p>No claim is checked for a single run (see <code>nf-pin reproduce</code>).</p>";
  }

  // ------------------------------------------------------------------ controls, time, hash
  function buildControls() {
    var tabs = document.getElementById("tabs");
    R.scenarios.forEach(function (s) {
      var b = document.createElement("button");
      b.type = "button"; b.textContent = s.name; b.setAttribute("data-scenario", s.name);
      b.addEventListener("click", function () { setScenario(s.name); writeHash(); });
      tabs.appendChild(b);
    });
    var sel = document.getElementById("selection");
    R.controllers.forEach(function (c) {
      var l = document.createElement("label");
      l.innerHTML = "<input type='checkbox' data-controller='" + esc(c.name) + "'" + (state.selected[c.name] ? " checked" : "") +
        "><span class='swatch' style='background:" + c.color + "'></span>" + esc(c.label) +
        " <span class='bad diverged-note' data-controller='" + esc(c.name) + "'></span>";
      l.querySelector("input").addEventListener("change", function (ev) {
        state.selected[c.name] = ev.target.checked; applySelectionToPlots(); render(); writeHash();
      });
      sel.appendChild(l);
    });
    var d = document.createElement("label");
    d.innerHTML = "<span class='swatch' style='background:" + R.desired_color + "'></span>desired arm and tip path";
    sel.appendChild(d);
    var signal = document.getElementById("signal");
    signal.innerHTML = "<option value='norm'>error norm</option>" + R.joint_names.map(function (n, j) {
      return "<option value='" + j + "'>joint " + (j + 1) + " (" + esc(n) + ")</option>";
    }).join("");
    signal.addEventListener("change", function () { state.signal = signal.value; buildMainPlots(); });
    document.getElementById("logscale").addEventListener("change", function (ev) { state.log = ev.target.checked; buildMainPlots(); });
    var focus = document.getElementById("focus");
    focus.innerHTML = R.controllers.map(function (c) { return "<option value='" + esc(c.name) + "'>" + esc(c.label) + "</option>"; }).join("");
    focus.value = state.focus;
    focus.addEventListener("change", function () { state.focus = focus.value; buildPaperPanels(); });
    document.getElementById("play").addEventListener("click", function () { state.playing ? pause() : play(); });
    document.getElementById("speed").addEventListener("change", function (ev) { state.speed = Number(ev.target.value); writeHash(); });
    var slider = document.getElementById("slider");
    slider.addEventListener("input", function () { pause(); seek(Number(slider.value), false); });
    slider.addEventListener("change", writeHash);
    document.addEventListener("keydown", function (ev) {
      if (ev.key === " " && ev.target.tagName !== "INPUT" && ev.target.tagName !== "SELECT") {
        ev.preventDefault(); state.playing ? pause() : play();
      }
    });
    window.addEventListener("resize", function () {
      charts.forEach(function (e) { e.u.setSize({ width: chartWidth(e.u.root.parentNode.id), height: e.u.height }); });
      updateCursors();
    });
  }
  function setScenario(name) {
    if (!byName[name]) return;
    state.scenario = name;
    document.querySelectorAll("#tabs button").forEach(function (b) {
      b.classList.toggle("active", b.getAttribute("data-scenario") === name);
    });
    document.getElementById("scenario-description").textContent = sc().description;
    var s = sc();
    document.querySelectorAll(".diverged-note").forEach(function (el) {  // per scenario: this tab's runs
      var run = s.runs[el.getAttribute("data-controller")];
      el.textContent = run && run.diverged ? "(diverged on " + s.name + ")" : "";
    });
    state.t = Math.max(s.t0, Math.min(s.t0 + s.duration, state.t));
    buildMainPlots(); buildPaperPanels(); metricsTable(); render();
  }
  function seek(t, updateHash) {
    var s = sc();
    state.t = Math.max(s.t0, Math.min(s.t0 + s.duration, Number(t)));
    render();
    if (updateHash) writeHash();
  }
  var last = null;
  function play() {
    var s = sc();
    if (state.t >= s.t0 + s.duration - 1e-9) state.t = s.t0;
    state.playing = true; last = null; render();
  }
  function pause() { if (state.playing) { state.playing = false; render(); writeHash(); } }
  function render() { updateScene(); updateOverlay(); updateCursors(); }
  function tick(now) {
    if (state.playing) {
      if (last !== null) {
        var s = sc(), t = state.t + state.speed * (now - last) / 1000;
        if (t >= s.t0 + s.duration) { t = s.t0 + s.duration; state.playing = false; writeHash(); }
        state.t = t;
        render();
      }
      last = now;
    } else last = null;
    requestAnimationFrame(tick);
  }
  function parseHash() {
    var out = {};
    location.hash.replace(/^#/, "").split("&").forEach(function (kv) {
      var i = kv.indexOf("=");
      if (i > 0) out[decodeURIComponent(kv.slice(0, i))] = decodeURIComponent(kv.slice(i + 1));
    });
    return out;
  }
  function applyHash() {
    var h = parseHash();
    if (h.controllers) {
      var want = h.controllers.split(",");
      R.controllers.forEach(function (c) { state.selected[c.name] = want.indexOf(c.name) >= 0; });
      document.querySelectorAll("#selection input").forEach(function (i) {
        i.checked = !!state.selected[i.getAttribute("data-controller")];
      });
    }
    if (h.speed && isFinite(Number(h.speed)) && Number(h.speed) > 0) {
      state.speed = Number(h.speed);
      var sp = document.getElementById("speed");
      if (!Array.prototype.some.call(sp.options, function (o) { return Number(o.value) === state.speed; })) {
        var o = document.createElement("option"); o.textContent = String(state.speed); sp.appendChild(o);
      }
      sp.value = String(state.speed);
      Array.prototype.forEach.call(sp.options, function (o) { if (Number(o.value) === state.speed) sp.value = o.value; });
    }
    var scen = h.scenario && byName[h.scenario] ? h.scenario : state.scenario;
    var t = h.t !== undefined && isFinite(parseFloat(h.t)) ? parseFloat(h.t) : null;
    if (t !== null) { state.playing = false; state.t = t; }
    if (scen !== state.scenario || !charts.length) setScenario(scen);
    applySelectionToPlots();
    seek(state.t, false);
    return t !== null;
  }
  var writing = false;
  function writeHash() {
    var sel = R.controllers.filter(function (c) { return state.selected[c.name]; }).map(function (c) { return c.name; });
    var h = "#t=" + state.t.toFixed(2) + "&scenario=" + encodeURIComponent(state.scenario);
    if (sel.length !== R.controllers.length) h += "&controllers=" + sel.join(",");
    if (state.speed !== 1) h += "&speed=" + state.speed;
    writing = true;
    history.replaceState(null, "", h);
    writing = false;
  }

  // ------------------------------------------------------------------ start
  inflate(b64bytes(document.getElementById("nf-report-data").textContent)).then(function (raw) {
    Object.keys(R.manifest).forEach(function (key) {
      var m = R.manifest[key];
      series[key] = unshuffle(raw, m[0], m[1]);
    });
    setupScene();
    buildControls();
    checkTables();
    var paused = applyHash();
    window.addEventListener("hashchange", function () { if (!writing) applyHash(); });
    if (!paused) play();
    requestAnimationFrame(tick);
    readyResolve(true);
  }).catch(function (err) {
    document.getElementById("overlay").textContent = "This page could not be read: " + err;
    readyReject(err);
    throw err;
  });

  window.nfReport = {
    ready: ready, meta: R,
    time: function () { return state.t; },
    scenario: function () { return state.scenario; },
    playing: function () { return state.playing; },
    seek: function (t) { pause(); seek(t, true); },
    play: play, pause: pause,
    setScenario: function (name) { setScenario(name); writeHash(); },
    select: function (names) {
      R.controllers.forEach(function (c) { state.selected[c.name] = names.indexOf(c.name) >= 0; });
      applySelectionToPlots(); render();
    },
    tip: function (controller, t) {  // the page's forward kinematics, for tests
      var s = sc(), run = controller === "desired" ? null : s.runs[controller];
      var q = run ? qAt(motion(s.name + "/" + controller + "/q"), run.samples, t) : qAt(motion(s.name + "/qd"), s.motion_samples, t);
      return tipOf(forward(q));
    },
    charts: function () { return charts.length; },
    axes: function () {  // per plot: [y min, y max, the y ticks drawn], for tests
      var out = {};
      charts.forEach(function (e) {
        var splits = (e.u.axes[1] && e.u.axes[1]._splits) || [];
        out[e.u.root.parentNode.id] = [e.u.scales.y.min, e.u.scales.y.max, splits.filter(function (v) { return v !== null; })];
      });
      return out;
    },
  };
})();
