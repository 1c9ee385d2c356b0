/* hyperpatrol flight report (`hyperpatrol report DIR --html`): plain ES2017, no dependencies,
 * no network. Draws the embedded DATA (defined before this script) into the template's
 * elements; never throws on missing or null values. Exposes window.hpHoverAt(seconds). */
(function () {
  'use strict';

  var HP = window.HPDraw; // draw.js, inlined before this script
  if (!HP) { // a page without it shows nothing, but still says it is done
    window.hpHoverAt = function () { return ''; };
    try { console.error('hyperpatrol report: draw.js (window.HPDraw) is missing'); } catch (e) { /* ignore */ }
    var done = function () { if (document.body) document.body.setAttribute('data-ready', '1'); };
    if (document.readyState === 'loading') document.addEventListener('DOMContentLoaded', done); else done();
    return;
  }
  var DASH = HP.DASH;
  var PATROL = 'Patrol';

  var $ = function (id) { return document.getElementById(id); };
  var D = (typeof DATA !== 'undefined' && DATA && typeof DATA === 'object') ? DATA : null;

  /* ---------- helpers (shared with the live view: draw.js) ---------- */
  var isNum = HP.isNum, arr = HP.arr, str = HP.str, mk = HP.mk, pt2 = HP.pt2, colour = HP.colour;
  var niceStep = HP.niceStep, fmtTick = HP.fmtTick;
  function vname(id) { return 'V' + (id === null || id === undefined ? '?' : str(id)); }
  function fixed(v, d, unit) { return isNum(v) ? v.toFixed(d) + (unit || '') : DASH; }
  function log(e) { try { if (window.console) console.error(e); } catch (x) { /* ignore */ } }
  // An offscreen copy of a drawn canvas, so hover overlays need not redraw thousands of points.
  function snapshot(c) {
    try {
      var b = document.createElement('canvas');
      b.width = c.width; b.height = c.height;
      var g = b.getContext('2d');
      if (!g) return null;
      g.drawImage(c, 0, 0);
      return b;
    } catch (e) { return null; }
  }
  function restore(c, base, dpr) {
    var g = c.getContext('2d');
    g.setTransform(1, 0, 0, 1, 0, 0);
    g.clearRect(0, 0, c.width, c.height);
    if (base) g.drawImage(base, 0, 0);
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    return g;
  }

  /* ---------- page-specific style (the shared sheet is the live view's) ---------- */
  function addStyle() {
    var css = [
      'body.report header { padding: 8px 14px; border-bottom: 2px solid var(--fg); }',
      'body.report #summary { margin: 4px 0 0; color: var(--muted); }',
      'body.report main > section { margin-bottom: 12px; }',
      'body.report figure { margin: 0; border: 1px solid var(--line); border-radius: 4px; overflow: hidden; min-width: 0; }',
      'body.report figcaption { font-weight: 600; padding: 3px 8px; background: var(--panel); border-bottom: 1px solid var(--line); }',
      'body.report figure canvas { display: block; width: 100%; height: clamp(260px, 44vh, 480px); }',
      'body.report figure.wide canvas, body.report #error-chart { height: clamp(200px, 30vh, 320px); touch-action: pan-y; cursor: crosshair; }',
      'body.report #error-chart:focus-visible { outline: 2px solid var(--info); outline-offset: -2px; }',
      'body.report #hover { white-space: pre; overflow-x: auto; font: 13px/1.5 ui-monospace, Menlo, Consolas, monospace;',
      '  padding: 4px 8px; margin-top: 4px; min-height: 2.5em; background: var(--panel); border: 1px solid var(--line); border-radius: 4px; }',
      'body.report #hover .swatch { vertical-align: -1px; }',
      'body.report #hover.idle { color: var(--muted); font-family: inherit; white-space: normal; }',
      'body.report .legend .lg-start { width: 10px; border-radius: 50%; border: 2px solid #1f5fbf; background: #fff; }',
      'body.report .legend .lg-end { width: 9px; height: 9px; background: #1f5fbf; }',
      'body.report .legend .lg-band { background: rgba(31,95,191,.12); border-bottom: 3px solid rgba(31,95,191,.5); }',
      'body.report #vehicles td.num, body.report #vehicles th.num { text-align: right; }'
    ].join('\n');
    try {
      var s = document.createElement('style');
      s.textContent = css;
      (document.head || document.documentElement).appendChild(s);
    } catch (e) { log(e); }
  }

  /* ---------- data, normalised ---------- */
  var states = arr(D && D.states).map(str);
  var NST = arr(D && D.stations).length;
  var patrolIdx = states.indexOf(PATROL);

  function prepare(v, i) {
    v = v && typeof v === 'object' ? v : {};
    var time = arr(v.time), n = time.length;
    var r = {
      id: v.id, name: vname(v.id), col: colour(v.id, i), n: n,
      time: time, t: arr(v.t), state: arr(v.state), pos: arr(v.pos), sp: arr(v.sp),
      err: arr(v.err), station: arr(v.station), idx: []
    };
    for (var k = 0; k < n; k++) if (isNum(time[k])) r.idx.push(k);
    return r;
  }
  var V = arr(D && D.vehicles).map(prepare);

  function isPatrol(v, k) { return patrolIdx >= 0 && v.state[k] === patrolIdx; }
  function stateName(v, k) {
    var s = v.state[k];
    if (isNum(s) && s >= 0 && s < states.length && states[s]) return states[s];
    return typeof s === 'string' && s ? s : '?';
  }

  function stats(v) {
    var s = { rows: v.n, logged: null, patrol: 0, rms: null, max: null, visited: 0, se: 0, ne: 0 };
    if (v.idx.length) s.logged = v.time[v.idx[v.idx.length - 1]] - v.time[v.idx[0]];
    var seen = new Set();
    for (var k = 0; k < v.n; k++) {
      if (!isPatrol(v, k)) continue;
      var a = v.time[k], b = v.time[k + 1];
      if (isNum(a) && isNum(b) && b > a) s.patrol += b - a;
      var e = v.err[k];
      if (isNum(e)) {
        s.se += e * e; s.ne++;
        if (s.max === null || e > s.max) s.max = e;
      }
      var st = v.station[k];
      if (isNum(st)) seen.add(st);
    }
    if (s.ne) s.rms = Math.sqrt(s.se / s.ne);
    s.visited = seen.size;
    return s;
  }
  var S = V.map(function (v) { try { return stats(v); } catch (e) { log(e); return { rows: v.n, patrol: 0, se: 0, ne: 0, visited: 0 }; } });

  /* ---------- header, summary, table ---------- */
  function renderHeader() {
    var m = $('mission');
    if (m) m.textContent = D && D.mission ? str(D.mission) : DASH;
    var sm = $('summary');
    if (!sm) return;
    if (!D) { sm.textContent = 'no flight data in this page'; return; }
    var patrol = 0, se = 0, ne = 0;
    S.forEach(function (s) { patrol += s.patrol || 0; se += s.se || 0; ne += s.ne || 0; });
    sm.textContent = V.length + (V.length === 1 ? ' vehicle, ' : ' vehicles, ') + patrol.toFixed(1) +
      ' s of patrol, fleet error RMS ' + (ne ? Math.sqrt(se / ne).toFixed(2) + ' m' : DASH) + ' (patrol rows)';
    sm.title = 'patrol time summed over the vehicles; RMS over every vehicle\u2019s Patrol rows with a known error' +
      (isNum(D.min_separation) ? '; min separation ' + D.min_separation.toFixed(1) + ' m' : '');
  }

  function renderTable() {
    var tb = document.querySelector('#vehicles tbody');
    if (!tb) return;
    while (tb.firstChild) tb.removeChild(tb.firstChild);
    var head = document.querySelectorAll('#vehicles thead th');
    for (var h = 1; h < head.length && h < 6; h++) head[h].classList.add('num');
    if (!V.length) {
      var tr0 = mk('tr'), td0 = mk('td', 'muted', 'no vehicle logs');
      td0.colSpan = 7; tr0.appendChild(td0); tb.appendChild(tr0);
      return;
    }
    V.forEach(function (v, i) {
      var s = S[i] || {};
      var tr = mk('tr');
      tr.setAttribute('data-vehicle', str(v.id));
      var id = mk('td', 'id');
      var sw = mk('span', 'swatch');
      sw.style.background = v.col;
      id.appendChild(sw);
      id.appendChild(document.createTextNode(v.name));
      tr.appendChild(id);
      [String(v.n), fixed(s.logged, 1, ' s'), fixed(s.patrol, 1, ' s'), fixed(s.rms, 2, ' m'), fixed(s.max, 2, ' m')]
        .forEach(function (t) { tr.appendChild(mk('td', 'num', t)); });
      var st = mk('td', 'stations', s.visited + '/' + NST);
      st.title = 'distinct stations visited while patrolling, of ' + NST;
      tr.appendChild(st);
      tb.appendChild(tr);
    });
  }

  /* ---------- top and side views ---------- */
  var views = [
    { canvas: $('top-view'), j: 1 },   // x–y
    { canvas: $('side-view'), j: 2 }   // x–z
  ];

  function bounds(j) {
    var e = HP.extent(j);
    arr(D && D.contour).forEach(e.add);
    arr(D && D.stations).forEach(e.add);
    e.keepouts(D && D.keepouts, true);
    V.forEach(function (v) { v.pos.forEach(e.add); v.sp.forEach(e.add); });
    return e.box({ x0: -10, x1: 10, y0: j === 2 ? 0 : -10, y1: 10 });
  }

  function drawView(view) {
    var c = view.canvas;
    if (!c || !c.getContext) return;
    var sz = HP.blank(c), g = sz.g, j = view.j;
    view.dpr = sz.dpr;
    var f = HP.fit(sz.w, sz.h, bounds(j), { l: 48, r: 14, t: 20, b: 34 }, 1);
    var tx = f.tx;
    view.tx = tx;
    view.clip = [f.padL, f.padT, Math.max(0, f.W - f.padL - f.padR), Math.max(0, f.H - f.padT - f.padB)];
    HP.drawAxes(g, f, j, { eps: 0, border: true });
    HP.clipPlot(g, f);
    HP.drawKeepouts(g, D && D.keepouts, j, f, true);
    HP.drawContour(g, D && D.contour, D && D.stations, j, f, { colour: '#8a8a8a', width: 1.5, flat: 2.5 });

    // vehicles: flown track (solid), setpoints (dashed)
    V.forEach(function (veh) {
      HP.drawTracks(g, f, j, veh.col, veh.pos, veh.sp, { flown: 1.25, alpha: 0.85, planned: 1.5 });
    });
    // start (hollow circle) and end (filled square, labelled) of each flown track
    V.forEach(function (veh) {
      var first = null, last = null, q;
      for (q = 0; q < veh.pos.length; q++) if (pt2(veh.pos[q], j)) { first = veh.pos[q]; break; }
      for (q = veh.pos.length - 1; q >= 0; q--) if (pt2(veh.pos[q], j)) { last = veh.pos[q]; break; }
      if (!first) { // no position: the setpoints stand in
        for (q = 0; q < veh.sp.length; q++) if (pt2(veh.sp[q], j)) { first = veh.sp[q]; break; }
        for (q = veh.sp.length - 1; q >= 0; q--) if (pt2(veh.sp[q], j)) { last = veh.sp[q]; break; }
      }
      if (first) {
        g.fillStyle = '#fff'; g.strokeStyle = veh.col; g.lineWidth = 2;
        g.beginPath(); g.arc(tx.x(first[0]), tx.y(first[j]), 4.5, 0, 2 * Math.PI); g.fill(); g.stroke();
      }
      if (last) {
        var X = tx.x(last[0]), Y = tx.y(last[j]);
        g.fillStyle = veh.col; g.strokeStyle = '#fff'; g.lineWidth = 1.5;
        g.fillRect(X - 4, Y - 4, 8, 8); g.strokeRect(X - 4, Y - 4, 8, 8);
        HP.label(g, veh.name, X + 6, Y - 4, veh.col);
      }
    });
    g.restore();
    view.base = snapshot(c);
  }

  function overlayView(view, rowsAt) {
    var c = view.canvas;
    if (!c || !c.getContext || !view.tx) return;
    if (!view.base && !rowsAt) return;
    var g;
    if (view.base) g = restore(c, view.base, view.dpr || 1);
    else { drawView(view); g = c.getContext('2d'); }
    var tx = view.tx, j = view.j;
    if (!rowsAt) return;
    g.save();
    g.beginPath(); g.rect(view.clip[0], view.clip[1], view.clip[2], view.clip[3]); g.clip();
    V.forEach(function (veh, i) {
      var k = rowsAt[i];
      if (k === null || k === undefined) return;
      var p = pt2(veh.pos[k], j), s = pt2(veh.sp[k], j);
      if (s) HP.ring(g, tx.x(s[0]), tx.y(s[j]), 7, veh.col, 1.5);
      if (p) HP.dot(g, tx.x(p[0]), tx.y(p[j]), 5.5, veh.col);
    });
    g.restore();
  }

  /* ---------- error chart ---------- */
  var chart = { canvas: $('error-chart') };

  function chartRange() {
    var t0 = Infinity, t1 = -Infinity, e1 = 0;
    V.forEach(function (v) {
      if (v.idx.length) {
        var a = v.time[v.idx[0]], b = v.time[v.idx[v.idx.length - 1]];
        if (a < t0) t0 = a; if (b > t1) t1 = b;
        if (b < t0) t0 = b; if (a > t1) t1 = a;
      }
      for (var k = 0; k < v.err.length; k++) { var e = v.err[k]; if (isNum(e) && e > e1) e1 = e; }
    });
    if (!isFinite(t0)) { t0 = 0; t1 = 1; }
    if (t1 - t0 < 1e-6) { t0 -= 0.5; t1 += 0.5; }
    if (!(e1 > 0)) e1 = 0.1;
    var ys = niceStep(e1, 5);
    return { t0: t0, t1: t1, e1: Math.ceil(e1 / ys * 1.0001) * ys, ys: ys };
  }

  // Runs of rows not in Patrol, as [t from, t to] in vehicle time.
  function nonPatrolRuns(v) {
    var runs = [], start = null, prevT = null;
    for (var q = 0; q < v.idx.length; q++) {
      var k = v.idx[q], t = v.time[k];
      var np = !isPatrol(v, k);
      if (np && start === null) start = t;
      if (!np && start !== null) { runs.push([start, t]); start = null; }
      prevT = t;
    }
    if (start !== null && prevT !== null) runs.push([start, prevT]);
    return runs;
  }

  function drawChart() {
    var c = chart.canvas;
    if (!c || !c.getContext) return;
    var sz = HP.blank(c), g = sz.g, W = sz.w, H = sz.h;
    chart.dpr = sz.dpr;
    var r = chartRange();
    var lanes = V.length;
    var padL = 52, padR = 14, padT = 10, padB = 34 + Math.min(lanes, 8) * 4;
    var pw = Math.max(1, W - padL - padR), ph = Math.max(1, H - padT - padB);
    var X = function (t) { return padL + (t - r.t0) / (r.t1 - r.t0) * pw; };
    var Y = function (e) { return padT + ph - e / r.e1 * ph; };
    chart.X = X; chart.Y = Y; chart.r = r;
    chart.plot = [padL, padT, pw, ph];

    // bands where a vehicle is not patrolling: tint over the plot, and a strip per vehicle
    V.forEach(function (v, i) {
      var runs = nonPatrolRuns(v);
      if (!runs.length) return;
      g.fillStyle = v.col;
      runs.forEach(function (ru) {
        var a = X(ru[0]), b = Math.max(X(ru[1]), a + 1);
        g.globalAlpha = 0.07; g.fillRect(a, padT, b - a, ph);
        if (i < 8) { g.globalAlpha = 0.55; g.fillRect(a, padT + ph + 1 + i * 4, b - a, 3); }
      });
      g.globalAlpha = 1;
    });

    // grid, ticks
    g.font = '11px system-ui, sans-serif';
    g.lineWidth = 1;
    g.strokeStyle = '#ececec';
    g.fillStyle = '#555';
    g.beginPath();
    var xs = niceStep(r.t1 - r.t0, Math.max(2, Math.floor(pw / 80))), v, n;
    var tickY = padT + ph + 2 + Math.min(lanes, 8) * 4;
    g.textAlign = 'center'; g.textBaseline = 'top';
    for (n = 0, v = Math.ceil(r.t0 / xs) * xs; v <= r.t1 + 1e-9 && n < 400; v += xs, n++) {
      var px = Math.round(X(v)) + 0.5;
      g.moveTo(px, padT); g.lineTo(px, padT + ph);
      g.fillText(fmtTick(v, xs), px, tickY);
    }
    g.textAlign = 'right'; g.textBaseline = 'middle';
    for (n = 0, v = 0; v <= r.e1 + 1e-9 && n < 100; v += r.ys, n++) {
      var py = Math.round(Y(v)) + 0.5;
      g.moveTo(padL, py); g.lineTo(padL + pw, py);
      g.fillText(fmtTick(v, r.ys), padL - 4, py);
    }
    g.stroke();
    g.strokeStyle = '#888';
    g.beginPath();
    g.moveTo(padL + 0.5, padT); g.lineTo(padL + 0.5, padT + ph + 0.5); g.lineTo(padL + pw, padT + ph + 0.5);
    g.stroke();
    g.fillStyle = '#333';
    g.textAlign = 'right'; g.textBaseline = 'bottom';
    g.fillText('vehicle time (s) \u2192', padL + pw, H - 2);
    g.save();
    g.translate(12, padT);
    g.rotate(-Math.PI / 2);
    g.textAlign = 'right'; g.textBaseline = 'middle';
    g.fillText('tracking error (m) \u2192', 0, 0);
    g.restore();
    if (lanes) {
      g.textAlign = 'left'; g.textBaseline = 'bottom'; g.fillStyle = '#555';
      g.fillText('shaded: not in ' + PATROL, padL, H - 2);
    }

    // one line per vehicle; gaps (unknown error, long pauses in the log) break it
    g.save();
    g.beginPath(); g.rect(padL, padT - 2, pw, ph + 2); g.clip();
    V.forEach(function (v) {
      var span = v.idx.length > 1 ? (v.time[v.idx[v.idx.length - 1]] - v.time[v.idx[0]]) / (v.idx.length - 1) : 0;
      var gap = Math.max(1, 20 * span);
      g.strokeStyle = v.col; g.lineWidth = 1.25; g.lineJoin = 'round';
      g.beginPath();
      var started = false, lastT = null;
      for (var q = 0; q < v.idx.length; q++) {
        var k = v.idx[q], e = v.err[k], t = v.time[k];
        if (!isNum(e)) { started = false; continue; }
        if (started && lastT !== null && t - lastT > gap) started = false;
        if (started) g.lineTo(X(t), Y(e)); else { g.moveTo(X(t), Y(e)); started = true; }
        lastT = t;
      }
      g.stroke();
    });
    g.restore();
    chart.base = snapshot(c);
  }

  function overlayChart(t, rowsAt) {
    var c = chart.canvas;
    if (!c || !c.getContext || !chart.X) return;
    if (!chart.base && !rowsAt) return;
    var g;
    if (chart.base) g = restore(c, chart.base, chart.dpr || 1);
    else { drawChart(); g = c.getContext('2d'); }
    if (!rowsAt || !isNum(t)) return;
    var p = chart.plot, X = chart.X, Y = chart.Y, r = chart.r;
    var tc = Math.max(r.t0, Math.min(r.t1, t));
    var px = Math.round(X(tc)) + 0.5;
    g.strokeStyle = '#111'; g.lineWidth = 1;
    g.setLineDash([3, 3]);
    g.beginPath(); g.moveTo(px, p[1]); g.lineTo(px, p[1] + p[3]); g.stroke();
    g.setLineDash([]);
    g.font = '11px system-ui, sans-serif';
    g.fillStyle = '#111'; g.textBaseline = 'top';
    var lab = tc.toFixed(1) + ' s';
    g.textAlign = px > p[0] + p[2] - 50 ? 'right' : 'left';
    g.fillText(lab, px + (g.textAlign === 'right' ? -4 : 4), p[1] + 2);
    V.forEach(function (v, i) {
      var k = rowsAt[i];
      if (k === null || k === undefined) return;
      var e = v.err[k], tt = v.time[k];
      if (!isNum(e) || !isNum(tt)) return;
      var ey = Math.max(p[1], Math.min(p[1] + p[3], Y(e)));
      HP.dot(g, X(tt), ey, 4, v.col);
    });
  }

  /* ---------- hover ---------- */
  var hoverT = null;

  function nearest(v, t) {
    var ix = v.idx, lo = 0, hi = ix.length - 1;
    if (hi < 0 || !isNum(t)) return null;
    while (hi - lo > 1) {
      var mid = (lo + hi) >> 1;
      if (v.time[ix[mid]] < t) lo = mid; else hi = mid;
    }
    var a = ix[lo], b = ix[hi];
    return Math.abs(v.time[b] - t) < Math.abs(v.time[a] - t) ? b : a;
  }

  function hoverLine(v, k) {
    if (k === null || k === undefined) return v.name + '  no rows';
    var st = v.station[k];
    return v.name +
      '  t ' + fixed(v.time[k], 1, ' s') +
      ' (plan ' + fixed(v.t[k], 1, ' s') + ')' +
      '  ' + stateName(v, k) +
      '  station ' + (isNum(st) ? String(st + 1) : DASH) + '/' + (NST > 0 ? String(NST) : DASH) +
      '  error ' + fixed(v.err[k], 2, ' m');
  }

  function hoverAt(t) {
    var box = $('hover');
    if (!isNum(t)) {
      hoverT = null;
      for (var i = 0; i < views.length; i++) { try { overlayView(views[i], null); } catch (e) { log(e); } }
      try { overlayChart(null, null); } catch (e) { log(e); }
      if (box) { box.textContent = idleText(); box.className = 'idle'; }
      return box ? box.textContent : '';
    }
    hoverT = t;
    var rowsAt = V.map(function (v) { try { return nearest(v, t); } catch (e) { return null; } });
    var lines = V.map(function (v, i) { try { return hoverLine(v, rowsAt[i]); } catch (e) { log(e); return v.name; } });
    if (box) {
      while (box.firstChild) box.removeChild(box.firstChild);
      box.className = '';
      lines.forEach(function (line, i) {
        if (i) box.appendChild(document.createTextNode('\n'));
        var sw = mk('span', 'swatch');
        sw.style.background = V[i].col;
        box.appendChild(sw);
        box.appendChild(document.createTextNode(line));
      });
      if (!lines.length) box.textContent = 'no vehicles';
    }
    for (var j = 0; j < views.length; j++) { try { overlayView(views[j], rowsAt); } catch (e) { log(e); } }
    try { overlayChart(t, rowsAt); } catch (e) { log(e); }
    return box ? box.textContent : lines.join('\n');
  }

  function idleText() {
    return V.length ? 'Hover over (or touch) the error chart to see each vehicle\u2019s time, state, station and error; arrow keys step.' : 'no vehicles';
  }

  function timeAtClientX(clientX) {
    var c = chart.canvas;
    if (!c || !chart.plot || !chart.r) return null;
    var rect = c.getBoundingClientRect();
    var x = clientX - rect.left, p = chart.plot, r = chart.r;
    var f = Math.max(0, Math.min(1, (x - p[0]) / p[2]));
    return r.t0 + f * (r.t1 - r.t0);
  }

  var pendingT = null, rafQueued = false;
  function queueHover(t) {
    if (!isNum(t)) return;
    pendingT = t;
    if (rafQueued) return;
    rafQueued = true;
    var run = function () { rafQueued = false; try { hoverAt(pendingT); } catch (e) { log(e); } };
    if (typeof requestAnimationFrame === 'function') requestAnimationFrame(run); else setTimeout(run, 16);
  }

  function bindHover() {
    var c = chart.canvas;
    if (!c || !c.addEventListener) return;
    c.addEventListener('mousemove', function (ev) { queueHover(timeAtClientX(ev.clientX)); });
    var touch = function (ev) {
      var tt = ev.touches && ev.touches[0];
      if (tt) queueHover(timeAtClientX(tt.clientX));
    };
    c.addEventListener('touchstart', touch, { passive: true });
    c.addEventListener('touchmove', touch, { passive: true });
    c.tabIndex = 0;
    c.setAttribute('role', 'img');
    c.setAttribute('aria-label', 'tracking error in metres over vehicle time in seconds; arrow keys move the cursor');
    c.addEventListener('keydown', function (ev) {
      if (!chart.r) return;
      var r = chart.r, step = (r.t1 - r.t0) / 200 * (ev.shiftKey ? 10 : 1);
      var t = isNum(hoverT) ? hoverT : r.t0;
      if (ev.key === 'ArrowRight') t += step;
      else if (ev.key === 'ArrowLeft') t -= step;
      else if (ev.key === 'Home') t = r.t0;
      else if (ev.key === 'End') t = r.t1;
      else if (ev.key === 'Escape') { hoverAt(null); return; }
      else return;
      ev.preventDefault();
      hoverAt(Math.max(r.t0, Math.min(r.t1, t)));
    });
  }

  /* ---------- layout ---------- */
  function ensureLayout() {
    // The shared sheet styles `.view` figures; give the report's figures that look as well.
    [views[0].canvas, views[1].canvas, chart.canvas].forEach(function (c) {
      var f = c && c.parentNode;
      if (f && f.tagName === 'FIGURE' && f.classList) f.classList.add('view');
    });
    var sec = document.querySelector('section.views');
    if (sec && !document.querySelector('.legend') && sec.parentNode) {
      var p = mk('p', 'legend');
      var items = [['lg-contour', 'contour (ticks: stations)'], ['lg-planned', 'setpoints'],
        ['lg-track', 'flown'], ['lg-start', 'start'], ['lg-end', 'end'], ['lg-pos', 'position at cursor'],
        ['lg-sp', 'setpoint at cursor'], ['lg-ko', 'keep-out (dashed: margin)']];
      items.forEach(function (it) {
        p.appendChild(mk('span', 'lg ' + it[0]));
        p.appendChild(document.createTextNode(it[1] + ' '));
      });
      sec.parentNode.insertBefore(p, sec.nextSibling);
    }
  }

  function drawAll() {
    for (var i = 0; i < views.length; i++) { try { drawView(views[i]); } catch (e) { log(e); } }
    try { drawChart(); } catch (e) { log(e); }
    if (isNum(hoverT)) { try { hoverAt(hoverT); } catch (e) { log(e); } }
  }

  var resizeQueued = false;
  function queueRedraw() {
    if (resizeQueued) return;
    resizeQueued = true;
    var run = function () { resizeQueued = false; drawAll(); };
    if (typeof requestAnimationFrame === 'function') requestAnimationFrame(run); else setTimeout(run, 16);
  }

  function init() {
    try { addStyle(); } catch (e) { log(e); }
    try { ensureLayout(); } catch (e) { log(e); }
    try { renderHeader(); } catch (e) { log(e); }
    try { renderTable(); } catch (e) { log(e); }
    drawAll();
    try { hoverAt(null); } catch (e) { log(e); }
    try { bindHover(); } catch (e) { log(e); }
    try {
      var last = '';
      var onResize = function () {
        var key = [views[0].canvas, views[1].canvas, chart.canvas].map(function (c) {
          return c ? c.clientWidth + 'x' + c.clientHeight : '';
        }).join(',') + '@' + (window.devicePixelRatio || 1);
        if (key !== last) { last = key; queueRedraw(); }
      };
      if (typeof ResizeObserver === 'function') {
        var ro = new ResizeObserver(onResize);
        [views[0].canvas, views[1].canvas, chart.canvas].forEach(function (c) { if (c) ro.observe(c); });
      }
      window.addEventListener('resize', onResize);
    } catch (e) { log(e); }
    window.hpHoverAt = function (t) {
      try { return hoverAt(typeof t === 'string' ? parseFloat(t) : t); } catch (e) { log(e); return ''; }
    };
    if (document.body) document.body.setAttribute('data-ready', '1');
  }

  window.hpHoverAt = function () { return ''; }; // replaced once drawn
  try {
    if (document.readyState === 'loading') document.addEventListener('DOMContentLoaded', init);
    else init();
  } catch (e) {
    log(e);
    if (document.body) document.body.setAttribute('data-ready', '1');
  }
})();
