/* hyperpatrol drawing shared by the live view (app.js) and the flight report (report.js):
 * plain ES2017, no dependencies, no modules. Defines one global, window.HPDraw; loaded before
 * either page's script (served as /draw.js, inlined into the report). Never throws on missing
 * or null values.
 *
 * The map views (top: j = 1, x–y; side: j = 2, x–z) are drawn in CSS pixels through a frame
 * from fit(): f.tx.x / f.tx.y map metres to pixels with one scale k for both axes. */
(function () {
  'use strict';

  var PALETTE = ['#1f5fbf', '#c45500', '#17803a', '#7b2cbf', '#00798a', '#b0006d', '#7a5c00', '#3b3b9e'];
  var MINUS = '\u2212';
  var DASH = '\u2014';
  var FONT = '11px system-ui, sans-serif';
  var KO_FILL = 'rgba(200,30,30,0.22)', KO_LINE = '#b00020';

  /* ---------- values ---------- */
  function isNum(v) { return typeof v === 'number' && isFinite(v); }
  function arr(v) { return Array.isArray(v) ? v : []; }
  function str(v) {
    if (v === null || v === undefined) return '';
    if (typeof v === 'string') return v;
    try { return JSON.stringify(v); } catch (e) { return String(v); }
  }
  function pt2(p, j) { // p when p[0] and p[j] are finite, else null
    return Array.isArray(p) && isNum(p[0]) && isNum(p[j]) ? p : null;
  }
  function mk(tag, cls, text) {
    var n = document.createElement(tag);
    if (cls) n.className = cls;
    if (text !== undefined) n.textContent = text;
    return n;
  }
  // A vehicle's colour: by its numeric id (1 is the first), else by its place i in the list.
  function colour(id, i) {
    var n = Number(id);
    var k = id !== null && id !== undefined && isFinite(n) && Math.floor(n) === n ? n - 1 : i;
    return PALETTE[((k % PALETTE.length) + PALETTE.length) % PALETTE.length];
  }

  /* ---------- numbers on axes ---------- */
  // A round step (1, 2 or 5 times a power of ten) giving about `target` steps over `span`.
  function niceStep(span, target) {
    if (!isNum(span) || span <= 0) span = 1;
    var raw = span / Math.max(1, target);
    var p = Math.pow(10, Math.floor(Math.log10(raw)));
    var m = raw / p;
    return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
  }
  // A tick label: as many decimals as the step needs, a real minus sign, no "-0".
  function fmtTick(v, step) {
    var d = step >= 1 ? 0 : Math.min(3, Math.ceil(-Math.log10(step) - 1e-9));
    var t = v.toFixed(d);
    if (/^-0(\.0*)?$/.test(t)) t = t.slice(1);
    return t.replace('-', MINUS);
  }

  /* ---------- canvas ---------- */
  // Sizes the canvas' backing store to its CSS size times devicePixelRatio; the context then
  // draws in CSS pixels.
  function sizeCanvas(c) {
    var dpr = window.devicePixelRatio || 1;
    var w = c.clientWidth || 300, h = c.clientHeight || 200;
    var bw = Math.max(1, Math.round(w * dpr)), bh = Math.max(1, Math.round(h * dpr));
    if (c.width !== bw || c.height !== bh) { c.width = bw; c.height = bh; }
    var g = c.getContext('2d');
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    return { g: g, w: w, h: h, dpr: dpr };
  }
  // sizeCanvas, then a white page.
  function blank(c) {
    var sz = sizeCanvas(c), g = sz.g;
    g.clearRect(0, 0, sz.w, sz.h);
    g.fillStyle = '#fff';
    g.fillRect(0, 0, sz.w, sz.h);
    return sz;
  }

  /* ---------- paths ---------- */
  // Adds the points' (p[0], p[j]) to the current path; a point without both breaks the line.
  function polyline(g, pts, j, tx) {
    var started = false;
    for (var i = 0; i < pts.length; i++) {
      var p = pts[i];
      if (!pt2(p, j)) { started = false; continue; }
      var x = tx.x(p[0]), y = tx.y(p[j]);
      if (started) g.lineTo(x, y); else { g.moveTo(x, y); started = true; }
    }
  }
  // Strokes a polyline as a path of its own, dashed when `dash` is given.
  function strokeLine(g, pts, j, tx, dash) {
    if (dash) g.setLineDash(dash);
    g.beginPath(); polyline(g, pts, j, tx); g.stroke();
    if (dash) g.setLineDash([]);
  }
  // Outward offset by m (miter, clamped): fine for the convex-ish outlines of keep-outs.
  function offsetPolygon(pts, m) {
    var n = pts.length, area = 0, out = [];
    for (var i = 0; i < n; i++) {
      var a = pts[i], b = pts[(i + 1) % n];
      area += a[0] * b[1] - b[0] * a[1];
    }
    var sgn = area >= 0 ? 1 : -1;
    for (i = 0; i < n; i++) {
      var p0 = pts[(i - 1 + n) % n], p1 = pts[i], p2 = pts[(i + 1) % n];
      var e1x = p1[0] - p0[0], e1y = p1[1] - p0[1], e2x = p2[0] - p1[0], e2y = p2[1] - p1[1];
      var l1 = Math.hypot(e1x, e1y) || 1, l2 = Math.hypot(e2x, e2y) || 1;
      // outward normals (for CCW polygon: (dy, -dx))
      var n1x = sgn * e1y / l1, n1y = -sgn * e1x / l1, n2x = sgn * e2y / l2, n2y = -sgn * e2x / l2;
      var bx = n1x + n2x, by = n1y + n2y, bl = Math.hypot(bx, by);
      if (bl < 1e-9) { bx = n1x; by = n1y; bl = 1; }
      bx /= bl; by /= bl;
      var d = m / Math.max(bx * n1x + by * n1y, 0.33);
      out.push([p1[0] + bx * d, p1[1] + by * d]);
    }
    return out;
  }

  /* ---------- view fitting ---------- */
  // The extent, in the view's (x, p[j]) plane, of what is added to it.
  function extent(j) {
    var b = { x0: Infinity, x1: -Infinity, y0: Infinity, y1: -Infinity };
    function addXY(x, y) {
      if (!isNum(x) || !isNum(y)) return;
      if (x < b.x0) b.x0 = x; if (x > b.x1) b.x1 = x;
      if (y < b.y0) b.y0 = y; if (y > b.y1) b.y1 = y;
    }
    function add(p) { if (pt2(p, j)) addXY(p[0], p[j]); }
    // Keep-outs with their margin (below z_lo too when lowMargin).
    function keepouts(list, lowMargin) {
      arr(list).forEach(function (k) {
        if (!k || typeof k !== 'object') return;
        var m = isNum(k.margin) ? k.margin : 0;
        arr(k.outline).forEach(function (p) {
          if (!pt2(p, 1)) return;
          if (j === 1) { addXY(p[0] - m, p[1] - m); addXY(p[0] + m, p[1] + m); }
          else {
            if (isNum(k.z_lo)) addXY(p[0] - m, k.z_lo - (lowMargin ? m : 0));
            if (isNum(k.z_hi)) addXY(p[0] + m, k.z_hi + m);
          }
        });
      });
    }
    // The extent ({x0, x1, y0, y1}; `fallback` when nothing was added); the side view always
    // shows the ground.
    function box(fallback) {
      var r = isFinite(b.x0) ? b : fallback;
      if (j === 2 && r.y0 > 0) r.y0 = 0;
      return r;
    }
    return { add: add, addXY: addXY, keepouts: keepouts, box: box };
  }

  // The frame showing extent b in a W x H view with equal scales on both axes, inside padding
  // pad = {l, r, t, b} (px), the extent grown by the factor `grow` (1: none). f.tx maps metres
  // to pixels; f.wx0..f.wx1, f.wy0..f.wy1 are the metres the plot area shows.
  function fit(W, H, b, pad, grow) {
    var padL = pad.l, padR = pad.r, padT = pad.t, padB = pad.b;
    var dx = Math.max(b.x1 - b.x0, 1), dy = Math.max(b.y1 - b.y0, 1);
    dx *= grow; dy *= grow;
    var k = Math.max(1e-6, Math.min((W - padL - padR) / dx, (H - padT - padB) / dy));
    var cx = (b.x0 + b.x1) / 2, cy = (b.y0 + b.y1) / 2;
    var ox = padL + (W - padL - padR) / 2, oy = padT + (H - padT - padB) / 2;
    return {
      W: W, H: H, padL: padL, padR: padR, padT: padT, padB: padB, k: k,
      tx: {
        x: function (x) { return ox + (x - cx) * k; },
        y: function (y) { return oy - (y - cy) * k; }
      },
      wx0: cx - (ox - padL) / k, wx1: cx + (W - padR - ox) / k,
      wy0: cy - (H - padB - oy) / k, wy1: cy + (oy - padT) / k
    };
  }

  /* ---------- view furniture ---------- */
  // Grid with tick labels, axis names, scale bar and (side view) the ground line.
  // opts.eps: tolerance (in steps, and in metres for the ground) for ticks and the ground at
  // the plot's edges; opts.border: a frame around the plot area.
  function drawAxes(g, f, j, opts) {
    var W = f.W, H = f.H, padL = f.padL, padR = f.padR, padT = f.padT, padB = f.padB, tx = f.tx;
    var eps = opts && opts.eps ? opts.eps : 0;
    var step = niceStep(Math.max(f.wx1 - f.wx0, f.wy1 - f.wy0), 8);
    g.font = FONT;
    g.lineWidth = 1;
    g.strokeStyle = '#ececec';
    g.fillStyle = '#555';
    g.textAlign = 'center'; g.textBaseline = 'top';
    g.beginPath();
    var v, n;
    for (n = 0, v = Math.ceil(f.wx0 / step - eps) * step; v <= f.wx1 + eps * step && n < 200; v += step, n++) {
      var X = Math.round(tx.x(v)) + 0.5;
      g.moveTo(X, padT); g.lineTo(X, H - padB);
      g.fillText(fmtTick(v, step), X, H - padB + 3);
    }
    g.textAlign = 'right'; g.textBaseline = 'middle';
    for (n = 0, v = Math.ceil(f.wy0 / step - eps) * step; v <= f.wy1 + eps * step && n < 200; v += step, n++) {
      var Y = Math.round(tx.y(v)) + 0.5;
      g.moveTo(padL, Y); g.lineTo(W - padR, Y);
      g.fillText(fmtTick(v, step), padL - 4, Y);
    }
    g.stroke();
    if (opts && opts.border) {
      g.strokeStyle = '#bbb';
      g.strokeRect(padL + 0.5, padT + 0.5, Math.max(0, W - padL - padR - 1), Math.max(0, H - padT - padB - 1));
    }
    g.fillStyle = '#333';
    g.textAlign = 'left'; g.textBaseline = 'bottom';
    g.fillText('x east (m) \u2192', padL, H - 2);
    g.save();
    g.translate(11, padT + 2);
    g.rotate(-Math.PI / 2);
    g.textAlign = 'right'; g.textBaseline = 'middle';
    g.fillText(j === 1 ? 'y north (m) \u2192' : 'z up (m) \u2192', 0, 0);
    g.restore();
    // scale bar
    var sb = niceStep(f.wx1 - f.wx0, 5), sbPx = sb * f.k;
    var sx = W - padR - sbPx - 4, sy = H - 10;
    g.strokeStyle = '#111'; g.lineWidth = 2;
    g.beginPath();
    g.moveTo(sx, sy - 4); g.lineTo(sx, sy); g.lineTo(sx + sbPx, sy); g.lineTo(sx + sbPx, sy - 4);
    g.stroke();
    g.textAlign = 'right'; g.textBaseline = 'bottom'; g.fillStyle = '#111';
    g.fillText(fmtTick(sb, sb) + ' m', sx - 4, H - 3);
    if (j === 2 && f.wy0 <= eps && f.wy1 >= 0) { // ground
      g.strokeStyle = '#7a6a55'; g.lineWidth = 1.5;
      g.beginPath(); g.moveTo(padL, tx.y(0)); g.lineTo(W - padR, tx.y(0)); g.stroke();
    }
  }

  // g.save() and clip to the plot area (the caller restores).
  function clipPlot(g, f) {
    g.save();
    g.beginPath(); g.rect(f.padL, f.padT, f.W - f.padL - f.padR, f.H - f.padT - f.padB); g.clip();
  }

  /* ---------- scene ---------- */
  // Keep-outs: the outline filled (side view: its x extent from z_lo to z_hi), the margin
  // dashed, the name in the middle, or with edgeLabels above the outline (top view) or under
  // its top (side view).
  function drawKeepouts(g, list, j, f, edgeLabels) {
    var tx = f.tx, k = f.k;
    arr(list).forEach(function (ko) {
      if (!ko || typeof ko !== 'object') return;
      var ol = arr(ko.outline).filter(function (p) { return pt2(p, 1); });
      if (ol.length < 2) return;
      var m = isNum(ko.margin) ? ko.margin : 0;
      g.fillStyle = KO_FILL;
      g.strokeStyle = KO_LINE;
      g.lineWidth = 1.5;
      var lx = Infinity, hx = -Infinity;
      ol.forEach(function (p) { if (p[0] < lx) lx = p[0]; if (p[0] > hx) hx = p[0]; });
      var labelX = tx.x((lx + hx) / 2), labelY;
      if (j === 1) {
        g.beginPath(); polyline(g, ol, 1, tx); g.closePath(); g.fill(); g.stroke();
        if (m > 0 && ol.length >= 3) {
          g.setLineDash([5, 4]); g.lineWidth = 1;
          g.beginPath(); polyline(g, offsetPolygon(ol, m), 1, tx); g.closePath(); g.stroke();
          g.setLineDash([]);
        }
        var ly = Infinity, hy = -Infinity;
        ol.forEach(function (p) { if (p[1] > hy) hy = p[1]; if (p[1] < ly) ly = p[1]; });
        labelY = edgeLabels ? tx.y(hy + m) - 3 : tx.y((ly + hy) / 2);
      } else {
        var zl = isNum(ko.z_lo) ? ko.z_lo : f.wy0, zh = isNum(ko.z_hi) ? ko.z_hi : f.wy1;
        var rx = tx.x(lx), ry = tx.y(zh);
        g.fillRect(rx, ry, (hx - lx) * k, (zh - zl) * k);
        g.strokeRect(rx, ry, (hx - lx) * k, (zh - zl) * k);
        if (m > 0) {
          g.setLineDash([5, 4]); g.lineWidth = 1;
          g.strokeRect(tx.x(lx - m), tx.y(zh + m), (hx - lx + 2 * m) * k, (zh - zl + 2 * m) * k);
          g.setLineDash([]);
        }
        labelY = edgeLabels ? Math.max(ry + 3, f.padT + 2) : Math.max(ry, f.padT) + 10;
      }
      if (ko.name) {
        g.fillStyle = KO_LINE; g.font = FONT;
        g.textAlign = 'center'; g.textBaseline = !edgeLabels ? 'middle' : j === 1 ? 'bottom' : 'top';
        g.fillText(str(ko.name), labelX, labelY);
      }
    });
  }

  // The contour (style.colour, style.width) and a short tick across it at every station
  // (style.flat: half width of the tick where the direction is unknown).
  function drawContour(g, contour, stations, j, f, style) {
    var tx = f.tx, k = f.k;
    g.strokeStyle = style.colour; g.lineWidth = style.width; g.lineJoin = 'round';
    g.beginPath(); polyline(g, arr(contour), j, tx); g.stroke();
    var st = arr(stations), h = style.flat;
    g.strokeStyle = '#555'; g.lineWidth = 1;
    g.beginPath();
    for (var i = 0; i < st.length; i++) {
      var p = pt2(st[i], j);
      if (!p) continue;
      var a = pt2(st[i - 1], j) || p, bb = pt2(st[i + 1], j) || p;
      var ddx = (bb[0] - a[0]) * k, ddy = -(bb[j] - a[j]) * k, l = Math.hypot(ddx, ddy);
      var X0 = tx.x(p[0]), Y0 = tx.y(p[j]);
      if (l < 1e-6) { g.moveTo(X0 - h, Y0); g.lineTo(X0 + h, Y0); continue; }
      var nx = -ddy / l * 3.5, ny = ddx / l * 3.5;
      g.moveTo(X0 - nx, Y0 - ny); g.lineTo(X0 + nx, Y0 + ny);
    }
    g.stroke();
  }

  /* ---------- vehicles ---------- */
  // A vehicle's flown line (solid, w.flown wide at opacity w.alpha) and its planned line or
  // setpoints (dashed, w.planned wide).
  function drawTracks(g, f, j, col, flown, planned, w) {
    g.strokeStyle = col; g.lineJoin = 'round';
    g.lineWidth = w.flown; g.globalAlpha = w.alpha;
    strokeLine(g, flown, j, f.tx);
    g.globalAlpha = 1;
    g.lineWidth = w.planned;
    strokeLine(g, planned, j, f.tx, [6, 4]);
  }
  // A filled disc with a white rim (a position).
  function dot(g, x, y, r, col) {
    g.fillStyle = col; g.strokeStyle = '#fff'; g.lineWidth = 1.5;
    g.beginPath(); g.arc(x, y, r, 0, 2 * Math.PI); g.fill(); g.stroke();
  }
  // A circle (a setpoint).
  function ring(g, x, y, r, col, width) {
    g.strokeStyle = col; g.lineWidth = width;
    g.beginPath(); g.arc(x, y, r, 0, 2 * Math.PI); g.stroke();
  }
  // A bold name with a white halo, its bottom left corner at (x, y).
  function label(g, text, x, y, col) {
    g.font = 'bold 12px system-ui, sans-serif';
    g.textAlign = 'left'; g.textBaseline = 'bottom';
    g.lineWidth = 3; g.strokeStyle = 'rgba(255,255,255,0.9)';
    g.strokeText(text, x, y);
    g.fillStyle = col;
    g.fillText(text, x, y);
  }

  window.HPDraw = Object.freeze({
    PALETTE: PALETTE, MINUS: MINUS, DASH: DASH, FONT: FONT,
    isNum: isNum, arr: arr, str: str, pt2: pt2, mk: mk, colour: colour,
    niceStep: niceStep, fmtTick: fmtTick,
    sizeCanvas: sizeCanvas, blank: blank,
    polyline: polyline, strokeLine: strokeLine, offsetPolygon: offsetPolygon,
    extent: extent, fit: fit, drawAxes: drawAxes, clipPlot: clipPlot,
    drawKeepouts: drawKeepouts, drawContour: drawContour,
    drawTracks: drawTracks, dot: dot, ring: ring, label: label
  });
})();
