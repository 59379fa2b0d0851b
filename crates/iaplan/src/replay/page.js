"use strict";
(function () {
  var D = JSON.parse(document.getElementById("replay-data").textContent);
  var frames = D.frames || [];
  var plans = D.plans || [];
  var N = frames.length;
  var step = D.step_s || 0.1;
  var t0 = N ? frames[0].t : 0;
  var tEnd = N ? frames[N - 1].t : 0;
  var STATUS_CLASS = D.statuses || ["optimal", "approximate", "fallback"];
  var STATUS_COLOR = ["#2bb673", "#e8b62c", "#e5484d"];
  var EGO = "#ff9f1c";
  var PLAN = "#5fd3ff";
  var PRED = "240, 120, 200";

  // ---- query parameters: ?autoplay=0|1, ?rate=2, ?t=12.5, ?window=400 ----
  var params = new URLSearchParams(window.location.search);
  function num(name, dflt) {
    var v = parseFloat(params.get(name));
    return isFinite(v) ? v : dflt;
  }

  var sizes = {};
  (D.vehicles || []).forEach(function (v) { sizes[v.id] = v; });
  function size(id) { return sizes[id] || { length: 4.8, width: 1.9 }; }

  // The latest kept plan at or before each frame (-1: none yet).
  var planAt = new Int32Array(Math.max(N, 1)).fill(-1);
  (function () {
    var j = -1;
    for (var i = 0; i < N; i++) {
      while (j + 1 < plans.length && plans[j + 1].frame <= i) j++;
      planAt[i] = j;
    }
  })();

  var lanes = (D.road && D.road.lanes) || [];
  var roadLen = (D.road && D.road.length) || 0;
  var yMin = Infinity, yMax = -Infinity;
  lanes.forEach(function (l) {
    yMin = Math.min(yMin, l.center - l.width / 2);
    yMax = Math.max(yMax, l.center + l.width / 2);
  });
  if (!isFinite(yMin)) { yMin = -2; yMax = 2; }
  // A road along a reference line (SPEC §14): its lane edges as world polylines, drawn as
  // they are; the view follows the ego in x and y.
  var edges = (D.road && D.road.edges) || [];
  var curved = edges.length >= 2;
  var bbox = { x0: Infinity, y0: Infinity, x1: -Infinity, y1: -Infinity };
  edges.forEach(function (l) {
    l.forEach(function (p) {
      bbox.x0 = Math.min(bbox.x0, p[0]); bbox.x1 = Math.max(bbox.x1, p[0]);
      bbox.y0 = Math.min(bbox.y0, p[1]); bbox.y1 = Math.max(bbox.y1, p[1]);
    });
  });
  function drawEdges(g, sx, sy, width) {
    // Asphalt between the outer edges, solid outer edges, dashed lines between lanes.
    var r = edges[0], l = edges[1];
    g.fillStyle = "#2f3b45";
    g.beginPath();
    r.forEach(function (p, i) { if (i === 0) g.moveTo(sx(p[0]), sy(p[1])); else g.lineTo(sx(p[0]), sy(p[1])); });
    for (var i = l.length - 1; i >= 0; i--) g.lineTo(sx(l[i][0]), sy(l[i][1]));
    g.closePath();
    g.fill();
    edges.forEach(function (line, k) {
      g.strokeStyle = k < 2 ? "#e8edf1" : "rgba(232,237,241,0.7)";
      g.lineWidth = width;
      g.setLineDash(k < 2 ? [] : [3, 9].map(function (v) { return v * Math.max(width, 1); }));
      g.beginPath();
      line.forEach(function (p, i) { if (i === 0) g.moveTo(sx(p[0]), sy(p[1])); else g.lineTo(sx(p[0]), sy(p[1])); });
      g.stroke();
    });
    g.setLineDash([]);
  }

  // ---- state ----
  var S = {
    frame: 0,
    simT: t0,
    playing: false,
    rate: 1,
    window: 250,
    drawn: 0,
    dirty: true,
    last: null,
    hover: null,
    alpha: 0,
    lateral: 0,
    selftest: null
  };
  var ZMIN = 50, ZMAX = 1000;
  function zoomToWindow(z) { return ZMIN * Math.pow(ZMAX / ZMIN, z / 100); }
  function windowToZoom(w) { return 100 * Math.log(w / ZMIN) / Math.log(ZMAX / ZMIN); }

  var $ = function (id) { return document.getElementById(id); };
  var el = {
    top: $("top"), overview: $("overview"), speed: $("speed"), accel: $("accel"),
    play: $("play"), scrub: $("scrub"), rate: $("rate"), zoom: $("zoom"), zoomval: $("zoomval"),
    time: $("time"), status: $("status"), lane: $("lane"), readout: $("readout"),
    lateral: $("lateral"), tip: $("tip"), state: $("state"), subtitle: $("subtitle"), nplans: $("nplans")
  };
  el.subtitle.textContent = D.scenario + " · seed " + D.seed + " · " + (tEnd - t0).toFixed(1) + " s · " +
    lanes.length + " lanes · " + roadLen + " m";
  el.nplans.textContent = plans.length + " plans shown (every " + (D.plan_stride_s || 0) + " s and every fallback)";
  el.scrub.max = String(Math.max(N - 1, 0));
  if (params.get("debug") === "1") el.state.hidden = false;

  // ---- canvases (device-pixel sized, redrawn on resize) ----
  var ctx = {};
  var dims = {};
  var chartCache = {};
  function fit(c) {
    var r = c.getBoundingClientRect();
    var dpr = window.devicePixelRatio || 1;
    var w = Math.max(1, Math.round(r.width)), h = Math.max(1, Math.round(r.height));
    c.width = Math.round(w * dpr);
    c.height = Math.round(h * dpr);
    var g = c.getContext("2d");
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx[c.id] = g;
    dims[c.id] = { w: w, h: h };
  }
  function resize() {
    [el.top, el.overview, el.speed, el.accel].forEach(fit);
    chartCache = {};
    S.dirty = true;
  }

  // ---- helpers ----
  function clamp(v, a, b) { return v < a ? a : v > b ? b : v; }
  function niceStep(span, target) {
    var raw = span / Math.max(target, 1);
    var p = Math.pow(10, Math.floor(Math.log10(raw)));
    var m = raw / p;
    return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
  }
  function ego(i) {
    var f = frames[i];
    if (!f) return null;
    for (var k = 0; k < f.cars.length; k++) if (f.cars[k][0] === 0) return f.cars[k];
    return null;
  }
  // The cars between frame i and the next, a fraction alpha of the step on (matched by id).
  function carsAt(i, alpha) {
    var f = frames[i];
    if (!f) return [];
    var g = frames[i + 1];
    if (!g || !(alpha > 0)) return f.cars;
    return f.cars.map(function (c, j) {
      var d = g.cars[j] && g.cars[j][0] === c[0] ? g.cars[j] : null;
      if (!d) {
        for (var m = 0; m < g.cars.length; m++) if (g.cars[m][0] === c[0]) { d = g.cars[m]; break; }
      }
      if (!d) return c;
      return [c[0], c[1] + alpha * (d[1] - c[1]), c[2] + alpha * (d[2] - c[2]),
        c[3] + alpha * (d[3] - c[3]), c[4] + alpha * (d[4] - c[4])];
    });
  }
  function rectPath(g, x, y, heading, len, wid) {
    g.save();
    g.translate(x, y);
    g.rotate(-heading);
    g.beginPath();
    g.rect(-len / 2, -wid / 2, len, wid);
    g.restore();
  }

  // ---- the top view ----
  // World to screen: x to the right, y up, lengths along y stretched by the lateral factor
  // (one affine map for everything drawn in the world, so rectangles that do not overlap on
  // the road do not overlap on screen).
  var view = null; // the map of the last drawing, for hover
  function lateralFactor(scale, H) {
    if (curved) return 1;
    if (S.lateral > 0) return S.lateral;
    var k = 1;
    while (k < 2 && (yMax - yMin) * scale * (k + 1) <= 0.4 * H) k++;
    return k;
  }
  function worldPath(g, x, y, angle, build) {
    // Builds a path in the local frame of a pose (metres); the caller fills or strokes it in
    // pixels once restored.
    g.save();
    g.translate(view.sx(x), view.sy(y));
    g.scale(view.scale, -view.scale * view.k);
    g.rotate(angle);
    g.beginPath();
    build(g);
    g.restore();
  }
  function drawTop() {
    var g = ctx.top, W = dims.top.w, H = dims.top.h;
    g.fillStyle = "#12202a";
    g.fillRect(0, 0, W, H);
    var cars = carsAt(S.frame, S.alpha);
    var e = null;
    cars.forEach(function (c) { if (c[0] === 0) e = c; });
    if (!e) {
      g.fillStyle = "#8596a6";
      g.font = "14px sans-serif";
      g.fillText("no frames in this replay", 20, 60);
      view = null;
      return;
    }
    var scale = W / S.window;
    var k = lateralFactor(scale, H);
    var x0 = e[1] - 0.4 * S.window, x1 = x0 + S.window;
    var yC = 0.5 * (yMin + yMax);
    if (curved) {
      yC = e[2];
    } else if ((yMax - yMin) * scale * k > H - 60) {
      var half = (H / 2 - 30) / (scale * k);
      yC = clamp(e[2], yMin + half, yMax - half);
    }
    var sx = function (x) { return (x - x0) * scale; };
    var sy = function (y) { return H / 2 - (y - yC) * scale * k; };
    view = { x0: x0, yC: yC, scale: scale, k: k, H: H, sx: sx, sy: sy };

    // Verge, asphalt, distance grid.
    var ra = Math.max(0, x0), rb = Math.min(roadLen, x1);
    var top = sy(yMax), bot = sy(yMin);
    var verge = Math.min(3 * scale * k, 40);
    g.fillStyle = "#16281f";
    g.fillRect(0, top - verge, W, bot - top + 2 * verge);
    if (curved) {
      g.fillStyle = "#16281f";
      g.fillRect(0, 0, W, H);
      drawEdges(g, sx, sy, clamp(0.15 * scale, 1, 3));
    } else if (rb > ra) {
      g.fillStyle = "#2f3b45";
      g.fillRect(sx(ra), top, sx(rb) - sx(ra), bot - top);
    }
    var gs = niceStep(S.window, 8);
    g.lineWidth = 1;
    g.font = "11px sans-serif";
    g.textAlign = "center";
    g.textBaseline = "top";
    var labelY = Math.min(H - 16, bot + verge + 6);
    for (var gx = Math.ceil(x0 / gs) * gs; gx <= x1; gx += gs) {
      var px = Math.round(sx(gx)) + 0.5;
      g.strokeStyle = "rgba(255,255,255,0.06)";
      g.beginPath();
      g.moveTo(px, 0);
      g.lineTo(px, H);
      g.stroke();
      g.fillStyle = "#6f8190";
      g.fillText(gx.toFixed(0) + " m", px, labelY);
    }
    // Lane markings: solid edges, dashed separators (3 m dashes every 12 m, fixed to the road).
    if (rb > ra && !curved) {
      g.strokeStyle = "#e8edf1";
      g.lineWidth = clamp(0.15 * scale * k, 1, 3);
      [yMin, yMax].forEach(function (y) {
        g.beginPath();
        g.moveTo(sx(ra), sy(y));
        g.lineTo(sx(rb), sy(y));
        g.stroke();
      });
      var seps = lanes.slice().sort(function (a, b) { return a.center - b.center; });
      g.strokeStyle = "rgba(232,237,241,0.7)";
      for (var li = 0; li + 1 < seps.length; li++) {
        var ys = sy(0.5 * (seps[li].center + seps[li].width / 2 + seps[li + 1].center - seps[li + 1].width / 2));
        g.beginPath();
        for (var dx = Math.floor(ra / 12) * 12; dx < rb; dx += 12) {
          g.moveTo(sx(Math.max(dx, ra)), ys);
          g.lineTo(sx(Math.min(dx + 3, rb)), ys);
        }
        g.stroke();
      }
      g.strokeStyle = "#8596a6";
      g.lineWidth = 2;
      [0, roadLen].forEach(function (x) {
        if (x >= x0 && x <= x1) {
          g.beginPath();
          g.moveTo(sx(x), top);
          g.lineTo(sx(x), bot);
          g.stroke();
        }
      });
    }

    var pi = planAt[S.frame];
    var plan = pi >= 0 ? plans[pi] : null;
    var now = frames[S.frame].t + S.alpha * step;
    if (plan) {
      // The predictions the plan was checked against, from now on, fainter further ahead:
      // the 95 % ellipse of each predicted position, the mean as a dot, the rectangle every
      // other step.
      var n = plan.path.length;
      plan.obstacles.forEach(function (o) {
        for (var j = 0; j < o.poses.length; j++) {
          var tj = plan.t + j * plan.dt;
          if (tj < now - 0.5 * plan.dt) continue;
          var p = o.poses[j];
          var reach = Math.max(p[3], o.length);
          if (p[0] + reach < x0 || p[0] - reach > x1) continue;
          var fade = 1 - 0.7 * j / Math.max(n - 1, 1);
          worldPath(g, p[0], p[1], p[5], function (h) {
            h.ellipse(0, 0, Math.max(p[3], 0.05), Math.max(p[4], 0.05), 0, 0, 2 * Math.PI);
          });
          g.fillStyle = "rgba(" + PRED + "," + (0.08 * fade).toFixed(3) + ")";
          g.fill();
          g.strokeStyle = "rgba(" + PRED + "," + (0.55 * fade).toFixed(3) + ")";
          g.lineWidth = 1;
          g.stroke();
          if (j % 2 === 0) {
            worldPath(g, p[0], p[1], p[2], function (h) {
              h.rect(-o.length / 2, -o.width / 2, o.length, o.width);
            });
            g.strokeStyle = "rgba(" + PRED + "," + (0.3 * fade).toFixed(3) + ")";
            g.stroke();
          }
          g.fillStyle = "rgba(" + PRED + "," + (0.9 * fade).toFixed(3) + ")";
          g.beginPath();
          g.arc(sx(p[0]), sy(p[1]), 1.8, 0, 2 * Math.PI);
          g.fill();
        }
      });
      // The ego's plan: polyline and a dot per step (the steps already passed faint).
      g.strokeStyle = PLAN;
      g.lineWidth = 2;
      g.beginPath();
      plan.path.forEach(function (q, j) {
        if (j === 0) g.moveTo(sx(q[0]), sy(q[1]));
        else g.lineTo(sx(q[0]), sy(q[1]));
      });
      g.stroke();
      g.fillStyle = PLAN;
      plan.path.forEach(function (q, j) {
        g.globalAlpha = plan.t + j * plan.dt < now - 1e-6 ? 0.35 : 1;
        g.beginPath();
        g.arc(sx(q[0]), sy(q[1]), 3, 0, 2 * Math.PI);
        g.fill();
      });
      g.globalAlpha = 1;
    }

    // Vehicles, the ego last (on top).
    var labels = scale >= 2.2;
    g.font = "11px sans-serif";
    g.textAlign = "center";
    g.textBaseline = "bottom";
    for (var pass = 0; pass < 2; pass++) {
      cars.forEach(function (c) {
        var isEgo = c[0] === 0;
        if (isEgo !== (pass === 1)) return;
        var sz = size(c[0]);
        if (c[1] + sz.length < x0 || c[1] - sz.length > x1) return;
        worldPath(g, c[1], c[2], c[3], function (h) {
          h.rect(-sz.length / 2, -sz.width / 2, sz.length, sz.width);
        });
        g.fillStyle = isEgo ? EGO : S.hover === c[0] ? "#ffffff" : "#c7d2dc";
        g.fill();
        g.lineWidth = isEgo ? 1.5 : 1;
        g.strokeStyle = isEgo ? "#fff4e0" : "#52606c";
        g.stroke();
        if (sz.length * scale > 10) {
          // Windscreen: a dark band towards the front.
          worldPath(g, c[1], c[2], c[3], function (h) {
            h.rect(0.06 * sz.length, -0.38 * sz.width, 0.14 * sz.length, 0.76 * sz.width);
          });
          g.fillStyle = isEgo ? "rgba(90,45,0,0.55)" : "rgba(30,40,50,0.45)";
          g.fill();
        }
        if (labels || isEgo) {
          // A halo of the asphalt's colour keeps the label readable over lane markings.
          var text = isEgo ? "ego" : String(c[0]);
          var ly = sy(c[2]) - sz.width * scale * k / 2 - 4;
          g.lineWidth = 3;
          g.lineJoin = "round";
          g.strokeStyle = "#2f3b45";
          g.strokeText(text, sx(c[1]), ly);
          g.fillStyle = isEgo ? EGO : "#d5dee6";
          g.fillText(text, sx(c[1]), ly);
        }
      });
    }

    // What is shown of the plan (bottom left).
    g.font = "12px sans-serif";
    g.textAlign = "left";
    g.textBaseline = "bottom";
    g.fillStyle = "#8596a6";
    g.fillText(plan ? "plan of t = " + plan.t.toFixed(1) + " s · " + (plan.path.length - 1) + " steps × " +
      plan.dt + " s · " + STATUS_CLASS[plan.status] + " · target lane " + plan.target_lane + " · " +
      plan.obstacles.length + " predicted vehicles" : "no plan kept in this replay", 14, H - 10);

    // Scale bar (top right).
    var bar = niceStep(S.window, 5);
    var bw = bar * scale, bx = W - 18 - bw, by = 34;
    g.strokeStyle = "#aebdca";
    g.lineWidth = 2;
    g.beginPath();
    g.moveTo(bx, by - 5);
    g.lineTo(bx, by);
    g.lineTo(bx + bw, by);
    g.lineTo(bx + bw, by - 5);
    g.stroke();
    g.fillStyle = "#aebdca";
    g.textAlign = "center";
    g.textBaseline = "bottom";
    g.fillText(bar + " m", bx + bw / 2, by - 6);
    if (k > 1) {
      g.textAlign = "right";
      g.textBaseline = "top";
      g.fillText("lateral scale ×" + k, W - 18, by + 5);
    }
  }

  // ---- the whole road ----
  function drawOverview() {
    var g = ctx.overview, W = dims.overview.w, H = dims.overview.h;
    g.fillStyle = "#101a23";
    g.fillRect(0, 0, W, H);
    var cars = carsAt(S.frame, S.alpha);
    var e = null;
    cars.forEach(function (c) { if (c[0] === 0) e = c; });
    if (!e || !(roadLen > 0)) return;
    var pad = 16;
    var sx = function (x) { return pad + (x / roadLen) * (W - 2 * pad); };
    var sy = function (y) { return H - 6 - ((y - yMin) / Math.max(yMax - yMin, 1e-9)) * (H - 12); };
    if (curved) {
      // The whole road to scale in both axes.
      var sc = Math.min((W - 2 * pad) / Math.max(bbox.x1 - bbox.x0, 1), (H - 12) / Math.max(bbox.y1 - bbox.y0, 1));
      sx = function (x) { return pad + (x - bbox.x0) * sc; };
      sy = function (y) { return H - 6 - (y - bbox.y0) * sc; };
      drawEdges(g, sx, sy, 1);
    } else {
      g.fillStyle = "#2a3641";
      g.fillRect(sx(0), sy(yMax), sx(roadLen) - sx(0), sy(yMin) - sy(yMax));
    }
    var x0 = e[1] - 0.4 * S.window;
    g.strokeStyle = "rgba(95,211,255,0.8)";
    g.lineWidth = 1;
    g.strokeRect(Math.round(sx(x0)) + 0.5, 2.5, Math.max(2, sx(x0 + S.window) - sx(x0)), H - 5);
    cars.forEach(function (c) {
      if (c[0] === 0) return;
      g.fillStyle = "#aebdca";
      g.fillRect(sx(c[1]) - 1, sy(c[2]) - 1.5, 3, 3);
    });
    g.fillStyle = EGO;
    g.beginPath();
    g.arc(sx(e[1]), sy(e[2]), 3.5, 0, 2 * Math.PI);
    g.fill();
  }
  function seekToX(x) {
    for (var i = 0; i < N; i++) {
      var e = ego(i);
      if (e && e[1] >= x) return seek(i);
    }
    seek(N - 1);
  }

  // ---- charts ----
  var CH = { l: 50, r: 22, t: 24, b: 26 };
  function chartX(c, t) { return CH.l + (t - t0) / Math.max(tEnd - t0, 1e-9) * (dims[c].w - CH.l - CH.r); }
  function seriesRange(v, extra) {
    var lo = Infinity, hi = -Infinity;
    v.concat(extra).forEach(function (x) {
      if (isFinite(x)) { lo = Math.min(lo, x); hi = Math.max(hi, x); }
    });
    if (!isFinite(lo)) { lo = 0; hi = 1; }
    if (hi - lo < 1e-6) { lo -= 1; hi += 1; }
    var m = 0.08 * (hi - lo);
    return [lo - m, hi + m];
  }
  var ego_ = D.ego || { speed: [], accel: [], status: [], target_lane: [] };
  var ranges = {
    speed: seriesRange(ego_.speed, D.desired_speed ? [D.desired_speed] : []),
    accel: seriesRange(ego_.accel, [0])
  };
  function chartY(c, v) {
    var r = ranges[c];
    return CH.t + (1 - (v - r[0]) / (r[1] - r[0])) * (dims[c].h - CH.t - CH.b);
  }
  function buildChart(c, title, unit, values, color) {
    var W = dims[c].w, H = dims[c].h;
    var off = document.createElement("canvas");
    var dpr = window.devicePixelRatio || 1;
    off.width = Math.round(W * dpr);
    off.height = Math.round(H * dpr);
    var g = off.getContext("2d");
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.fillStyle = "#0f1720";
    g.fillRect(0, 0, W, H);
    var r = ranges[c];
    g.font = "11px sans-serif";
    g.lineWidth = 1;
    // Grid and labels.
    var ys = niceStep(r[1] - r[0], 5);
    g.textAlign = "right";
    g.textBaseline = "middle";
    for (var v = Math.ceil(r[0] / ys) * ys; v <= r[1]; v += ys) {
      var py = Math.round(chartY(c, v)) + 0.5;
      g.strokeStyle = Math.abs(v) < 1e-9 ? "rgba(255,255,255,0.25)" : "rgba(255,255,255,0.07)";
      g.beginPath();
      g.moveTo(CH.l, py);
      g.lineTo(W - CH.r, py);
      g.stroke();
      g.fillStyle = "#8596a6";
      g.fillText(+v.toFixed(6) + "", CH.l - 6, py);
    }
    var ts = niceStep(Math.max(tEnd - t0, 1e-3), 8);
    g.textAlign = "center";
    g.textBaseline = "top";
    for (var t = Math.ceil(t0 / ts) * ts; t <= tEnd + 1e-9; t += ts) {
      var px = Math.round(chartX(c, t)) + 0.5;
      g.strokeStyle = "rgba(255,255,255,0.07)";
      g.beginPath();
      g.moveTo(px, CH.t);
      g.lineTo(px, H - CH.b);
      g.stroke();
      g.fillStyle = "#8596a6";
      g.fillText(+t.toFixed(3) + " s", px, H - CH.b + 6);
    }
    // Status strip under the plot area.
    var st = ego_.status || [];
    for (var i = 0; i < st.length && i < N; i++) {
      var xa = chartX(c, frames[i].t), xb = i + 1 < N ? chartX(c, frames[i + 1].t) : xa + 1;
      g.fillStyle = STATUS_COLOR[st[i]] || "#555";
      g.fillRect(xa, H - CH.b + 1, Math.max(xb - xa, 1), 3);
    }
    if (c === "speed" && D.desired_speed) {
      g.setLineDash([6, 4]);
      g.strokeStyle = "rgba(43,182,115,0.7)";
      var pd = chartY(c, D.desired_speed);
      g.beginPath();
      g.moveTo(CH.l, pd);
      g.lineTo(W - CH.r, pd);
      g.stroke();
      g.setLineDash([]);
      g.fillStyle = "rgba(43,182,115,0.9)";
      g.textAlign = "right";
      g.textBaseline = "bottom";
      g.fillText("desired", W - CH.r - 2, pd - 2);
    }
    // The series.
    g.strokeStyle = color;
    g.lineWidth = 1.6;
    g.beginPath();
    for (var j = 0; j < values.length && j < N; j++) {
      var qx = chartX(c, frames[j].t), qy = chartY(c, values[j]);
      if (j === 0) g.moveTo(qx, qy);
      else g.lineTo(qx, qy);
    }
    g.stroke();
    g.fillStyle = "#dbe4ec";
    g.font = "600 12px sans-serif";
    g.textAlign = "left";
    g.textBaseline = "top";
    g.fillText(title + " [" + unit + "]", CH.l, 5);
    return off;
  }
  function drawChart(c, title, unit, values, color, fmt) {
    if (!chartCache[c]) chartCache[c] = buildChart(c, title, unit, values, color);
    var g = ctx[c], W = dims[c].w, H = dims[c].h;
    g.drawImage(chartCache[c], 0, 0, W, H);
    if (!N) return;
    // The current plan's speed profile, dashed.
    var pi = planAt[S.frame];
    if (c === "speed" && pi >= 0) {
      var p = plans[pi];
      g.save();
      g.beginPath();
      g.rect(CH.l, CH.t, W - CH.l - CH.r, H - CH.t - CH.b);
      g.clip();
      g.setLineDash([4, 3]);
      g.strokeStyle = PLAN;
      g.lineWidth = 1.4;
      g.beginPath();
      p.path.forEach(function (q, k) {
        var px = chartX(c, p.t + k * p.dt), py = chartY(c, q[2]);
        if (k === 0) g.moveTo(px, py);
        else g.lineTo(px, py);
      });
      g.stroke();
      g.restore();
    }
    var x = chartX(c, frames[S.frame].t + S.alpha * step);
    g.strokeStyle = "rgba(255,255,255,0.6)";
    g.lineWidth = 1;
    g.beginPath();
    g.moveTo(Math.round(x) + 0.5, CH.t);
    g.lineTo(Math.round(x) + 0.5, H - CH.b);
    g.stroke();
    var v = values[S.frame];
    if (v !== undefined) {
      var y = chartY(c, v);
      g.fillStyle = color;
      g.beginPath();
      g.arc(x, y, 3.5, 0, 2 * Math.PI);
      g.fill();
      g.fillStyle = "#dbe4ec";
      g.font = "12px sans-serif";
      g.textAlign = "right";
      g.textBaseline = "top";
      g.fillText(fmt(v), W - CH.r, 5);
    }
  }

  // ---- header and state ----
  var shown = { status: null, lane: null };
  function drawHeader() {
    var i = S.frame;
    var st = (ego_.status || [])[i];
    var name = STATUS_CLASS[st] || "–";
    if (shown.status !== name) {
      el.status.textContent = name;
      el.status.className = "badge " + name;
      shown.status = name;
    }
    var lane = (ego_.target_lane || [])[i];
    var laneText = lane === undefined ? "–" : "target lane " + lane + (lane === 0 ? " (right)" : "");
    if (shown.lane !== laneText) {
      el.lane.textContent = laneText;
      shown.lane = laneText;
    }
    var t = N ? frames[i].t : 0;
    var v = (ego_.speed || [])[i], a = (ego_.accel || [])[i];
    el.readout.textContent = v === undefined ? "" :
      v.toFixed(1) + " m/s (" + (3.6 * v).toFixed(0) + " km/h) · " + (a >= 0 ? "+" : "") + a.toFixed(2) + " m/s²";
    el.time.textContent = t.toFixed(1) + " s";
    if (String(i) !== el.scrub.value) el.scrub.value = String(i);
    el.play.textContent = S.playing ? "❚❚" : "▶";
  }
  function writeState() {
    var errs = window.__replayErrors || { count: 0, messages: [] };
    el.state.textContent = JSON.stringify({
      frame: S.frame,
      frames: N,
      t: N ? frames[S.frame].t : 0,
      playing: S.playing,
      rate: S.rate,
      window_m: Math.round(S.window),
      plan: planAt[S.frame] === undefined ? -1 : planAt[S.frame],
      frames_drawn: S.drawn,
      errors: errs.count,
      error_messages: errs.messages,
      selftest: S.selftest
    });
  }
  function draw() {
    drawTop();
    drawOverview();
    drawChart("speed", "speed", "m/s", ego_.speed || [], EGO, function (v) { return v.toFixed(2) + " m/s"; });
    drawChart("accel", "acceleration", "m/s²", ego_.accel || [], "#5fd3ff", function (v) { return v.toFixed(2) + " m/s²"; });
    drawHeader();
    S.drawn += 1;
    writeState();
  }

  // ---- playback ----
  function seek(i) {
    if (!N) return;
    S.frame = clamp(Math.round(i), 0, N - 1);
    S.simT = frames[S.frame].t;
    S.alpha = 0;
    S.dirty = true;
  }
  function setPlaying(p) {
    if (p && N && S.frame >= N - 1) seek(0);
    S.playing = p && N > 1;
    S.last = null;
    S.dirty = true;
  }
  function advance(now) {
    if (S.playing) {
      if (S.last !== null) {
        var dt = Math.min(0.25, Math.max(0, (now - S.last) / 1000));
        S.simT += dt * S.rate;
        var i = Math.min(N - 1, Math.floor((S.simT - t0) / step + 1e-6));
        S.frame = i;
        S.alpha = clamp((S.simT - frames[i].t) / step, 0, 1);
        S.dirty = true;
        if (S.simT >= tEnd) { S.simT = tEnd; S.frame = N - 1; S.alpha = 0; S.playing = false; }
      }
      S.last = now;
    }
    if (S.dirty) {
      S.dirty = false;
      draw();
    }
  }
  var rafSeen = 0;
  function loop(now) {
    rafSeen = performance.now();
    advance(now);
    window.requestAnimationFrame(loop);
  }
  // Without animation frames (a hidden tab, some headless modes) a slow timer goes on.
  window.setInterval(function () {
    var now = performance.now();
    if (now - rafSeen > 250) advance(now);
  }, 100);

  // ---- controls ----
  el.play.addEventListener("click", function () { setPlaying(!S.playing); });
  el.scrub.addEventListener("input", function () { seek(+el.scrub.value); S.last = null; });
  el.rate.addEventListener("change", function () { S.rate = +el.rate.value || 1; S.dirty = true; });
  el.lateral.addEventListener("change", function () { S.lateral = +el.lateral.value || 0; S.dirty = true; });
  el.zoom.addEventListener("input", function () {
    S.window = zoomToWindow(+el.zoom.value);
    el.zoomval.textContent = Math.round(S.window) + " m";
    S.dirty = true;
  });
  function zoomBy(f) {
    S.window = clamp(S.window * f, ZMIN, ZMAX);
    el.zoom.value = String(windowToZoom(S.window));
    el.zoomval.textContent = Math.round(S.window) + " m";
    S.dirty = true;
  }
  el.top.addEventListener("wheel", function (e) {
    e.preventDefault();
    zoomBy(e.deltaY > 0 ? 1.15 : 1 / 1.15);
  }, { passive: false });
  document.addEventListener("keydown", function (e) {
    var tag = e.target && e.target.tagName;
    if (e.key === " " || e.code === "Space") {
      e.preventDefault();
      if (!e.repeat) setPlaying(!S.playing);
    } else if (e.key === "ArrowRight" && tag !== "INPUT" && tag !== "SELECT") {
      e.preventDefault();
      seek(S.frame + (e.shiftKey ? 10 : 1));
    } else if (e.key === "ArrowLeft" && tag !== "INPUT" && tag !== "SELECT") {
      e.preventDefault();
      seek(S.frame - (e.shiftKey ? 10 : 1));
    } else if (e.key === "+" || e.key === "=") {
      zoomBy(1 / 1.25);
    } else if (e.key === "-" || e.key === "_") {
      zoomBy(1.25);
    }
  });
  // A focused button or select would also act on the space bar's keyup.
  document.addEventListener("keyup", function (e) {
    if (e.key === " " || e.code === "Space") e.preventDefault();
  });
  function chartSeek(e) {
    var c = e.currentTarget.id;
    var r = e.currentTarget.getBoundingClientRect();
    var t = t0 + (e.clientX - r.left - CH.l) / Math.max(dims[c].w - CH.l - CH.r, 1) * (tEnd - t0);
    seek((t - t0) / step);
    S.last = null;
  }
  el.speed.addEventListener("click", chartSeek);
  el.accel.addEventListener("click", chartSeek);
  el.overview.addEventListener("click", function (e) {
    var r = el.overview.getBoundingClientRect();
    seekToX((e.clientX - r.left - 16) / Math.max(r.width - 32, 1) * roadLen);
  });
  el.top.addEventListener("mousemove", function (e) {
    if (!view || !N) return;
    var r = el.top.getBoundingClientRect();
    var wx = view.x0 + (e.clientX - r.left) / view.scale;
    var wy = view.yC - (e.clientY - r.top - view.H / 2) / (view.scale * view.k);
    var hit = null;
    carsAt(S.frame, S.alpha).forEach(function (c) {
      var sz = size(c[0]);
      var dx = wx - c[1], dy = wy - c[2];
      var cs = Math.cos(c[3]), sn = Math.sin(c[3]);
      var lx = dx * cs + dy * sn, ly = -dx * sn + dy * cs;
      var tol = 4 / view.scale;
      if (Math.abs(lx) <= sz.length / 2 + tol && Math.abs(ly) <= sz.width / 2 + tol) hit = c;
    });
    var id = hit ? hit[0] : null;
    if (hit) {
      el.tip.hidden = false;
      el.tip.textContent = (id === 0 ? "ego" : "vehicle " + id) + " · " + hit[4].toFixed(1) + " m/s (" +
        (3.6 * hit[4]).toFixed(0) + " km/h) · x " + hit[1].toFixed(1) + " m, y " + hit[2].toFixed(2) + " m";
      el.tip.style.left = Math.min(e.clientX - r.left + 14, r.width - 260) + "px";
      el.tip.style.top = (e.clientY - r.top + 14) + "px";
    } else {
      el.tip.hidden = true;
    }
    if (id !== S.hover) { S.hover = id; S.dirty = true; }
  });
  el.top.addEventListener("mouseleave", function () {
    el.tip.hidden = true;
    if (S.hover !== null) { S.hover = null; S.dirty = true; }
  });
  window.addEventListener("resize", resize);

  // ---- start ----
  S.rate = clamp(num("rate", 1), 0.25, 8);
  for (var o = 0; o < el.rate.options.length; o++) {
    if (Math.abs(+el.rate.options[o].value - S.rate) < 1e-9) el.rate.selectedIndex = o;
  }
  S.lateral = clamp(Math.round(num("lateral", 0)), 0, 4);
  el.lateral.value = String(S.lateral);
  S.window = clamp(num("window", 250), ZMIN, ZMAX);
  el.zoom.value = String(windowToZoom(S.window));
  el.zoomval.textContent = Math.round(S.window) + " m";
  resize();
  seek((num("t", t0) - t0) / step);
  setPlaying(params.get("autoplay") !== "0");
  advance(performance.now());
  window.requestAnimationFrame(loop);

  // ?selftest=1 (for the headless test): the space bar toggles playback twice, a resize
  // redraws at the new size; the outcome goes into #state.
  if (params.get("selftest") === "1") {
    window.setTimeout(function () {
      var fails = [];
      var space = function () {
        document.body.dispatchEvent(new KeyboardEvent("keydown", { key: " ", code: "Space", bubbles: true, cancelable: true }));
      };
      var before = S.playing;
      space();
      if (S.playing === before) fails.push("space did not toggle playback");
      space();
      if (S.playing !== before) fails.push("space did not toggle back");
      var drawn = S.drawn;
      el.top.parentNode.style.flex = "0 0 200px";
      window.dispatchEvent(new Event("resize"));
      advance(performance.now());
      if (S.drawn === drawn) fails.push("no redraw after resize");
      if (dims.top.h !== 200) fails.push("top view is " + dims.top.h + " px high after resize, not 200");
      el.top.parentNode.style.flex = "";
      resize();
      S.selftest = fails.length ? fails.join("; ") : "ok";
      S.dirty = true;
    }, 300);
  }
})();
