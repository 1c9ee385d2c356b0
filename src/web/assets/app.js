/* hyperpatrol live view: plain ES2017, no dependencies. */
(function () {
  'use strict';

  var PALETTE = ['#1f5fbf', '#c45500', '#17803a', '#7b2cbf', '#00798a', '#b0006d', '#7a5c00', '#3b3b9e'];
  var ACTIONS = [
    ['start', 'Start'], ['pause', 'Pause'], ['continue', 'Continue'],
    ['land', 'Land'], ['rtl', 'RTL'], ['hold', 'Hold']
  ];
  var COLS = ['id', 'state', 'mode', 'station', 'progress', 'error', 'spark', 'link', 'guard', 'waits', 'controls'];
  var TOKEN_KEY = 'hyperpatrol.token';
  var MINUS = '\u2212';
  var DASH = '\u2014';

  var $ = function (id) { return document.getElementById(id); };
  var el = {
    mission: $('mission'), conn: $('connection'), clock: $('plan-clock'), startIn: $('start-in'),
    waiting: $('waiting'), closest: $('closest'), finished: $('finished'), daemonT: $('daemon-t'),
    top: $('top-view'), side: $('side-view'), tbody: document.querySelector('#vehicles tbody'),
    noVehicles: $('no-vehicles'), fleet: $('fleet-controls'), result: $('command-result'),
    notice: $('token-notice'), tokenForm: $('token-form'), tokenInput: $('token'),
    tokenForget: $('token-forget'), neighbours: $('neighbours'), links: document.querySelector('#links tbody')
  };

  var snap = null;          // last snapshot
  var lastFrameAt = 0;      // performance.now() of the last frame
  var connected = false;
  var es = null;
  var token = null;
  var controlsAllowed = true;
  var rows = new Map();     // id string -> row record
  var wrongToken = false;

  /* ---------- helpers ---------- */
  function isNum(v) { return typeof v === 'number' && isFinite(v); }
  function fix(v, d) { return isNum(v) ? v.toFixed(d) : null; }
  function arr(v) { return Array.isArray(v) ? v : []; }
  function str(v) {
    if (v === null || v === undefined) return '';
    if (typeof v === 'string') return v;
    try { return JSON.stringify(v); } catch (e) { return String(v); }
  }
  function secs(v) { return isNum(v) ? v.toFixed(1) + ' s' : DASH; }
  function mss(v) {
    if (!isNum(v)) return '';
    var s = Math.round(Math.abs(v)), m = Math.floor(s / 60);
    s -= m * 60;
    return (v < 0 ? MINUS : '') + m + ':' + (s < 10 ? '0' : '') + s;
  }
  function colour(id, i) {
    var n = Number(id);
    var k = isFinite(n) && Math.floor(n) === n ? n - 1 : i;
    return PALETTE[((k % PALETTE.length) + PALETTE.length) % PALETTE.length];
  }
  function vname(id) { return 'V' + str(id); }
  function setText(node, text) { if (node.textContent !== text) node.textContent = text; }
  function setCls(node, cls) { if (node.className !== cls) node.className = cls; }
  function setAttr(node, name, v) { if (node.getAttribute(name) !== v) node.setAttribute(name, v); }
  function mk(tag, cls, text) {
    var n = document.createElement(tag);
    if (cls) n.className = cls;
    if (text !== undefined) n.textContent = text;
    return n;
  }
  function pt2(p, j) { // [p[0], p[j]] when both finite, else null
    return Array.isArray(p) && isNum(p[0]) && isNum(p[j]) ? p : null;
  }

  /* ---------- token ---------- */
  function loadToken() {
    var h = location.hash || '';
    var m = /(?:^#|[&#])token=([^&]*)/.exec(h);
    if (m) {
      var t = '';
      try { t = decodeURIComponent(m[1]); } catch (e) { t = m[1]; }
      if (t) storeToken(t);
      try { history.replaceState(null, '', location.pathname + location.search); } catch (e) { /* ignore */ }
    }
    if (!token) {
      try { token = sessionStorage.getItem(TOKEN_KEY) || null; } catch (e) { token = null; }
    }
  }
  function storeToken(t) {
    token = t || null;
    try {
      if (token) sessionStorage.setItem(TOKEN_KEY, token); else sessionStorage.removeItem(TOKEN_KEY);
    } catch (e) { /* storage may be unavailable */ }
  }
  function updateControlsState() {
    document.body.classList.toggle('no-controls', !controlsAllowed);
    var enabled = controlsAllowed && !!token;
    var btns = document.querySelectorAll('button[data-action]');
    for (var i = 0; i < btns.length; i++) {
      var b = btns[i];
      var dis = !enabled || b.classList.contains('busy');
      if (b.disabled !== dis) b.disabled = dis;
    }
    el.tokenForget.hidden = !token;
    if (!controlsAllowed) {
      el.notice.textContent = 'read-only: this server does not accept commands';
      el.notice.className = 'notice';
    } else if (token) {
      el.notice.textContent = 'controls enabled';
      el.notice.className = 'notice ok';
    } else if (wrongToken) {
      el.notice.textContent = 'wrong token ' + DASH + ' paste the token again';
      el.notice.className = 'notice bad';
    } else {
      el.notice.textContent = 'read-only: open the URL printed at start (it carries the token) or paste the token';
      el.notice.className = 'notice';
    }
  }

  /* ---------- commands ---------- */
  function makeButtons(container, vehicle) {
    ACTIONS.forEach(function (a) {
      var b = mk('button', '', a[1]);
      b.type = 'button';
      b.setAttribute('data-action', a[0]);
      b.setAttribute('data-vehicle', String(vehicle));
      b.title = a[1] + ' ' + (String(vehicle) === '0' ? 'all vehicles' : vname(vehicle));
      b.disabled = !(controlsAllowed && token);
      container.appendChild(b);
    });
  }
  function logResult(text, kind) {
    var li = mk('li', 'r-' + kind);
    var d = new Date();
    var tm = mk('time', '', [d.getHours(), d.getMinutes(), d.getSeconds()].map(function (x) {
      return (x < 10 ? '0' : '') + x;
    }).join(':'));
    li.appendChild(tm);
    li.appendChild(document.createTextNode(text));
    el.result.insertBefore(li, el.result.firstChild);
    while (el.result.children.length > 6) el.result.removeChild(el.result.lastChild);
  }
  function sendCommand(btn) {
    var action = btn.getAttribute('data-action');
    var raw = btn.getAttribute('data-vehicle');
    var vehicle = /^\d+$/.test(raw) ? Number(raw) : raw;
    var label = action + ' ' + (vehicle === 0 ? 'all' : vname(vehicle));
    if (!token) { logResult(label + ': no token (read-only)', 'bad'); return; }
    btn.classList.add('busy');
    btn.disabled = true;
    var ctl = typeof AbortController === 'function' ? new AbortController() : null;
    var timer = ctl ? setTimeout(function () { ctl.abort(); }, 10000) : 0;
    var status = 0;
    fetch('/api/command', {
      method: 'POST',
      headers: { 'Content-Type': 'application/json', 'Authorization': 'Bearer ' + token },
      body: JSON.stringify({ action: action, vehicle: vehicle }),
      signal: ctl ? ctl.signal : undefined,
      cache: 'no-store'
    }).then(function (r) {
      status = r.status;
      return r.text().then(function (t) {
        var j = null;
        try { j = t ? JSON.parse(t) : null; } catch (e) { j = null; }
        return { r: r, j: j, t: t };
      });
    }).then(function (x) {
      var j = x.j && typeof x.j === 'object' ? x.j : {};
      if (status === 401) {
        storeToken(null);
        wrongToken = true;
        logResult(label + ': wrong token (401)' + (j.error ? ' ' + DASH + ' ' + str(j.error) : ''), 'bad');
        return;
      }
      if (typeof j.result === 'string' || typeof j.accepted === 'boolean') {
        var res = j.result !== undefined && j.result !== null ? str(j.result) : (j.accepted ? 'accepted' : 'refused');
        var reasons = arr(j.reasons).map(str).filter(Boolean);
        var ok = j.accepted === true || (j.accepted === undefined && res === 'accepted');
        var kind = ok ? 'ok' : (/temporar/i.test(res) ? 'warn' : 'bad');
        logResult(label + ': ' + res + (reasons.length ? ' ' + DASH + ' ' + reasons.join('; ') : ''), kind);
      } else if (j.error !== undefined) {
        logResult(label + ': error ' + status + ' ' + DASH + ' ' + str(j.error), 'bad');
      } else if (x.r.ok) {
        logResult(label + ': ' + (x.t ? x.t.slice(0, 120) : 'sent (HTTP ' + status + ')'), 'info');
      } else {
        logResult(label + ': HTTP ' + status + ' ' + (x.r.statusText || '') + (x.t ? ' ' + DASH + ' ' + x.t.slice(0, 120) : ''), 'bad');
      }
    }).catch(function (e) {
      logResult(label + ': failed ' + DASH + ' ' + (e && e.name === 'AbortError' ? 'no reply (timeout)' : 'network error'), 'bad');
    }).then(function () {
      if (timer) clearTimeout(timer);
      btn.classList.remove('busy');
      updateControlsState();
    });
  }
  document.addEventListener('click', function (ev) {
    var t = ev.target;
    var btn = t && t.closest ? t.closest('button[data-action]') : null;
    if (btn && !btn.disabled) sendCommand(btn);
  });
  el.tokenForm.addEventListener('submit', function (ev) {
    ev.preventDefault();
    var t = (el.tokenInput.value || '').trim();
    if (!t) return;
    wrongToken = false;
    storeToken(t);
    el.tokenInput.value = '';
    updateControlsState();
  });
  el.tokenForget.addEventListener('click', function () {
    storeToken(null);
    wrongToken = false;
    updateControlsState();
  });

  /* ---------- header ---------- */
  function renderHeader(s) {
    var f = s.fleet && typeof s.fleet === 'object' ? s.fleet : {};
    setText(el.mission, s.mission ? str(s.mission) : DASH);
    setText(el.clock, secs(f.plan_clock));
    if (isNum(f.start_in)) setText(el.startIn, f.start_in > 0 ? 'T' + MINUS + f.start_in.toFixed(1) + ' s' : 'started');
    else setText(el.startIn, DASH);
    el.startIn.title = isNum(f.start_in) && Math.abs(f.start_in) > 60 ? mss(-f.start_in) : '';
    var w = f.waiting ? str(f.waiting) : '';
    setText(el.waiting, w || DASH);
    setCls(el.waiting, w ? 'hl' : '');
    var c = f.closest && typeof f.closest === 'object' ? f.closest : null;
    var ms = isNum(s.min_separation) ? s.min_separation : null;
    if (c && isNum(c.distance)) {
      setText(el.closest, vname(c.a) + '\u2013' + vname(c.b) + ' ' + c.distance.toFixed(1) + ' m' +
        (ms !== null ? ' (min ' + ms.toFixed(1) + ' m)' : ''));
      setCls(el.closest, ms !== null && c.distance < ms ? 'danger' : '');
    } else {
      setText(el.closest, DASH + (ms !== null ? ' (min ' + ms.toFixed(1) + ' m)' : ''));
      setCls(el.closest, '');
    }
    var fin = f.finished ? str(f.finished) : '';
    setText(el.finished, fin || DASH);
    setCls(el.finished, fin ? 'fin-' + fin.toLowerCase().replace(/[^a-z]/g, '') : '');
    setText(el.daemonT, secs(s.t));
  }

  function renderConnection() {
    var text, cls;
    if (connected && snap) {
      var age = (performance.now() - lastFrameAt) / 1000;
      text = 'live \u00b7 ' + age.toFixed(1) + ' s ago';
      cls = age > 3 ? 'conn conn-stale' : 'conn conn-live';
    } else if (connected) {
      text = 'live \u00b7 waiting for data'; cls = 'conn conn-wait';
    } else if (errored) {
      text = 'disconnected ' + DASH + ' retrying'; cls = 'conn conn-down';
    } else {
      text = 'connecting\u2026'; cls = 'conn conn-wait';
    }
    setText(el.conn, text);
    setCls(el.conn, cls);
  }
  var everConnected = false, errored = false;

  /* ---------- vehicle table ---------- */
  function stateKind(st) {
    if (/^(Patrol)/.test(st)) return 'b-ok';
    if (/^(Paused|PilotOverride|Ending|Interrupted)/.test(st)) return 'b-warn';
    if (/^(LinkLost|Failed)/.test(st)) return 'b-bad';
    if (/^(Done)/.test(st)) return 'b-done';
    return 'b-info';
  }
  function newRow(id) {
    var tr = mk('tr');
    tr.setAttribute('data-vehicle', id);
    var r = { tr: tr, c: {} };
    COLS.forEach(function (k) {
      var td = mk('td', k);
      var th = document.querySelector('#vehicles thead th.' + k);
      if (th) td.setAttribute('data-label', th.textContent);
      r.c[k] = td;
      tr.appendChild(td);
    });
    r.swatch = mk('span', 'swatch');
    r.idText = document.createTextNode('');
    r.c.id.appendChild(r.swatch);
    r.c.id.appendChild(r.idText);
    r.badge = mk('span', 'badge');
    r.c.state.appendChild(r.badge);
    r.modeText = mk('span');
    r.armed = mk('span', 'sub');
    r.c.mode.appendChild(r.modeText);
    r.c.mode.appendChild(document.createTextNode(' '));
    r.c.mode.appendChild(r.armed);
    r.progText = mk('span');
    r.bar = mk('span', 'bar');
    r.barFill = mk('i');
    r.bar.appendChild(r.barFill);
    r.c.progress.appendChild(r.progText);
    r.c.progress.appendChild(r.bar);
    r.spark = mk('canvas');
    r.spark.width = 120; r.spark.height = 24;
    r.sparkMax = mk('span', 'spark-max');
    r.c.spark.appendChild(r.spark);
    r.c.spark.appendChild(r.sparkMax);
    r.guardText = mk('span');
    r.holding = mk('span', 'holding', 'HOLDING');
    r.holding.hidden = true;
    r.c.guard.appendChild(r.guardText);
    r.c.guard.appendChild(r.holding);
    r.wf = mk('span', 'wf');
    r.tx = mk('span', 'tx');
    r.c.waits.appendChild(r.wf);
    r.c.waits.appendChild(r.tx);
    var g = mk('div', 'btns');
    makeButtons(g, id);
    r.c.controls.appendChild(g);
    return r;
  }

  function renderVehicles(vs) {
    var seen = new Set();
    var prev = null;
    vs.forEach(function (v, i) {
      if (!v || typeof v !== 'object' || v.id === null || v.id === undefined) return;
      var id = str(v.id);
      if (seen.has(id)) return;
      seen.add(id);
      var r = rows.get(id);
      if (!r) { r = newRow(id); rows.set(id, r); }
      // keep DOM order equal to the snapshot's order, moving rows only when needed
      var want = prev ? prev.nextSibling : el.tbody.firstChild;
      if (want !== r.tr) el.tbody.insertBefore(r.tr, want);
      prev = r.tr;
      updateRow(r, v, colour(v.id, i));
    });
    rows.forEach(function (r, id) {
      if (!seen.has(id)) { if (r.tr.parentNode) r.tr.parentNode.removeChild(r.tr); rows.delete(id); }
    });
    el.noVehicles.hidden = rows.size > 0;
  }

  function updateRow(r, v, col) {
    var st = str(v.state) || '?';
    setAttr(r.tr, 'data-state', st);
    setAttr(r.tr, 'data-station', isNum(v.station) ? String(v.station) : '');
    setAttr(r.tr, 'data-error', isNum(v.error) ? String(v.error) : '');
    r.swatch.style.background = col;
    if (r.idText.data !== vname(v.id)) r.idText.data = vname(v.id);
    r.c.id.title = v.flavour ? str(v.flavour) : '';
    setText(r.badge, st);
    setCls(r.badge, 'badge ' + stateKind(st));
    setText(r.modeText, v.mode ? str(v.mode) : DASH);
    if (v.armed === true) { setText(r.armed, 'armed'); setCls(r.armed, 'sub armed'); }
    else if (v.armed === false) { setText(r.armed, 'disarmed'); setCls(r.armed, 'sub'); }
    else { setText(r.armed, ''); setCls(r.armed, 'sub'); }
    if (isNum(v.station)) {
      setText(r.c.station, (v.station + 1) + '/' + (isNum(v.stations) ? v.stations : '?'));
    } else setText(r.c.station, DASH);
    var pt = isNum(v.plan_time), du = isNum(v.duration);
    if (pt || du) {
      setText(r.progText, (pt ? v.plan_time.toFixed(1) : DASH) + ' / ' + (du ? v.duration.toFixed(1) : DASH) + ' s');
      var t = (pt && v.plan_time > 60) || (du && v.duration > 60) ? (pt ? mss(v.plan_time) : DASH) + ' / ' + (du ? mss(v.duration) : DASH) : '';
      if (r.c.progress.title !== t) r.c.progress.title = t;
      var frac = pt && du && v.duration > 0 ? Math.max(0, Math.min(1, v.plan_time / v.duration)) : 0;
      r.barFill.style.width = (frac * 100).toFixed(1) + '%';
      r.barFill.style.background = col;
      r.bar.hidden = !(pt && du);
    } else {
      setText(r.progText, DASH);
      r.bar.hidden = true;
    }
    setText(r.c.error, isNum(v.error) ? v.error.toFixed(2) + ' m' : DASH);
    drawSpark(r, arr(v.error_history), col);
    if (isNum(v.last_heard)) {
      setText(r.c.link, v.last_heard.toFixed(1) + ' s ago');
      setCls(r.c.link, v.last_heard > 3 ? 'link late' : 'link');
    } else { setText(r.c.link, DASH); setCls(r.c.link, 'link'); }
    var g = v.guard && typeof v.guard === 'object' ? v.guard : null;
    if (g) {
      setText(r.guardText, 'pace ' + (isNum(g.pace) ? g.pace.toFixed(2) : DASH) + ', ' +
        (isNum(g.behind) ? g.behind.toFixed(1) : DASH) + ' s behind');
      r.holding.hidden = g.holding !== true;
      setCls(r.c.guard, 'guard' + (isNum(g.pace) && g.pace < 0.999 ? ' slowed' : ''));
    } else { setText(r.guardText, DASH); r.holding.hidden = true; setCls(r.c.guard, 'guard'); }
    var wf = v.waits_for ? str(v.waits_for) : '';
    var tx = v.text ? str(v.text) : '';
    setText(r.wf, wf ? 'waits for ' + wf : '');
    r.wf.hidden = !wf;
    setText(r.tx, tx);
    r.tx.hidden = !tx;
  }

  function drawSpark(r, hist, col) {
    var vals = hist.filter(isNum);
    var key = col + '|' + vals.length + '|' + vals.join(',');
    if (r.sparkKey === key) return;
    r.sparkKey = key;
    var c = r.spark, dpr = window.devicePixelRatio || 1;
    var W = 120, H = 24;
    if (c.width !== Math.round(W * dpr)) { c.width = Math.round(W * dpr); c.height = Math.round(H * dpr); }
    var g = c.getContext('2d');
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.clearRect(0, 0, W, H);
    g.fillStyle = '#f4f5f7';
    g.fillRect(0, 0, W, H);
    if (!vals.length) { setText(r.sparkMax, ''); return; }
    var max = Math.max.apply(null, vals);
    var top = Math.max(max, 0.01);
    var n = 60, dx = (W - 2) / (n - 1), x0 = W - 1 - (vals.length - 1) * dx;
    g.beginPath();
    for (var i = 0; i < vals.length; i++) {
      var x = x0 + i * dx, y = H - 2 - Math.max(0, vals[i]) / top * (H - 4);
      if (i) g.lineTo(x, y); else g.moveTo(x, y);
    }
    g.strokeStyle = col;
    g.lineWidth = 1.5;
    g.lineJoin = 'round';
    g.stroke();
    g.lineTo(x0 + (vals.length - 1) * dx, H - 1);
    g.lineTo(x0, H - 1);
    g.closePath();
    g.globalAlpha = 0.15;
    g.fillStyle = col;
    g.fill();
    g.globalAlpha = 1;
    setText(r.sparkMax, 'max ' + max.toFixed(2) + ' m');
  }

  /* ---------- aux: neighbours + links ---------- */
  function renderAux(s) {
    var nb = arr(s.neighbours).filter(function (n) { return n && typeof n === 'object'; });
    var t = nb.map(function (n) {
      var p = Array.isArray(n.position) ? n.position : [];
      return 'N' + str(n.id) + (pt2(p, 1) ? ' at ' + p[0].toFixed(1) + ', ' + p[1].toFixed(1) +
        (isNum(p[2]) ? ', ' + p[2].toFixed(1) : '') + ' m' : '') +
        (isNum(n.age) ? ' (' + n.age.toFixed(1) + ' s ago)' : '');
    }).join('; ');
    setText(el.neighbours, t || 'none heard');
    var links = arr(s.links).filter(function (l) { return l && typeof l === 'object'; });
    var tb = el.links;
    while (tb.children.length > links.length) tb.removeChild(tb.lastChild);
    links.forEach(function (l, i) {
      var tr = tb.children[i];
      if (!tr) { tr = mk('tr'); for (var k = 0; k < 7; k++) tr.appendChild(mk('td')); tb.appendChild(tr); }
      var vals = [str(l.name), l.peers, l.packets_in, l.packets_out, l.parse_errors, l.signature_rejects, l.drops];
      vals.forEach(function (v, k) {
        var td = tr.children[k];
        setText(td, k === 0 ? (v || DASH) : (isNum(v) ? String(v) : DASH));
        setCls(td, k >= 4 && isNum(v) && v > 0 ? 'nz' : '');
      });
    });
  }

  /* ---------- map views ---------- */
  var views = [
    { canvas: el.top, j: 1, name: 'y' },   // x–y
    { canvas: el.side, j: 2, name: 'z' }   // x–z
  ];

  function niceStep(span, target) {
    var raw = span / Math.max(1, target);
    var p = Math.pow(10, Math.floor(Math.log10(raw)));
    var m = raw / p;
    return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
  }

  function bounds(s, j) {
    var b = { x0: Infinity, x1: -Infinity, y0: Infinity, y1: -Infinity };
    function add(p) {
      if (!pt2(p, j)) return;
      var x = p[0], y = p[j];
      if (x < b.x0) b.x0 = x; if (x > b.x1) b.x1 = x;
      if (y < b.y0) b.y0 = y; if (y > b.y1) b.y1 = y;
    }
    function addXY(x, y) { add(j === 1 ? [x, y] : [x, 0, y]); }
    arr(s.contour).forEach(add);
    arr(s.stations).forEach(add);
    arr(s.keepouts).forEach(function (k) {
      if (!k) return;
      var m = isNum(k.margin) ? k.margin : 0;
      arr(k.outline).forEach(function (p) {
        if (!pt2(p, 1)) return;
        if (j === 1) { addXY(p[0] - m, p[1] - m); addXY(p[0] + m, p[1] + m); }
        else {
          if (isNum(k.z_lo)) addXY(p[0] - m, k.z_lo);
          if (isNum(k.z_hi)) addXY(p[0] + m, k.z_hi);
        }
      });
    });
    arr(s.vehicles).forEach(function (v) {
      if (!v) return;
      add(v.position); add(v.setpoint);
      arr(v.planned).forEach(add);
      arr(v.track).forEach(add);
    });
    arr(s.neighbours).forEach(function (n) { if (n) add(n.position); });
    if (!isFinite(b.x0)) b = { x0: -10, x1: 10, y0: -10, y1: 10 };
    if (j === 2) { if (b.y0 > 0) b.y0 = 0; }  // show the ground
    return b;
  }

  function sizeCanvas(c) {
    var dpr = window.devicePixelRatio || 1;
    var w = c.clientWidth || 300, h = c.clientHeight || 200;
    var bw = Math.round(w * dpr), bh = Math.round(h * dpr);
    if (c.width !== bw || c.height !== bh) { c.width = bw; c.height = bh; }
    var g = c.getContext('2d');
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    return { g: g, w: w, h: h };
  }

  function polyline(g, pts, j, tx) {
    var started = false;
    for (var i = 0; i < pts.length; i++) {
      var p = pts[i];
      if (!pt2(p, j)) { started = false; continue; }
      var x = tx.x(p[0]), y = tx.y(p[j]);
      if (started) g.lineTo(x, y); else { g.moveTo(x, y); started = true; }
    }
  }

  function offsetPolygon(pts, m) {
    // outward offset by m (miter, clamped): fine for the convex-ish outlines of keep-outs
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
      var cosh = bx * n1x + by * n1y;
      var d = m / Math.max(cosh, 0.33);
      out.push([p1[0] + bx * d, p1[1] + by * d]);
    }
    return out;
  }

  function drawView(view, s) {
    var c = view.canvas;
    if (!c) return;
    var sz = sizeCanvas(c), g = sz.g, W = sz.w, H = sz.h, j = view.j;
    g.clearRect(0, 0, W, H);
    g.fillStyle = '#fff';
    g.fillRect(0, 0, W, H);
    if (!s) return;
    var b = bounds(s, j);
    var padL = 48, padR = 14, padT = 14, padB = 34;
    var dx = Math.max(b.x1 - b.x0, 1), dy = Math.max(b.y1 - b.y0, 1);
    var k = Math.max(1e-6, Math.min((W - padL - padR) / dx, (H - padT - padB) / dy));
    var cx = (b.x0 + b.x1) / 2, cy = (b.y0 + b.y1) / 2;
    var ox = padL + (W - padL - padR) / 2, oy = padT + (H - padT - padB) / 2;
    var tx = {
      x: function (x) { return ox + (x - cx) * k; },
      y: function (y) { return oy - (y - cy) * k; }
    };
    var wx0 = cx - (ox - padL) / k, wx1 = cx + (W - padR - ox) / k;
    var wy0 = cy - (H - padB - oy) / k, wy1 = cy + (oy - padT) / k;

    // grid + axis labels
    var step = niceStep(Math.max(wx1 - wx0, wy1 - wy0), 8);
    g.font = '11px system-ui, sans-serif';
    g.lineWidth = 1;
    g.strokeStyle = '#ececec';
    g.fillStyle = '#555';
    g.textAlign = 'center'; g.textBaseline = 'top';
    g.beginPath();
    var v;
    for (v = Math.ceil(wx0 / step) * step; v <= wx1; v += step) {
      var X = Math.round(tx.x(v)) + 0.5;
      g.moveTo(X, padT); g.lineTo(X, H - padB);
      g.fillText(fmtTick(v, step), X, H - padB + 3);
    }
    g.textAlign = 'right'; g.textBaseline = 'middle';
    for (v = Math.ceil(wy0 / step) * step; v <= wy1; v += step) {
      var Y = Math.round(tx.y(v)) + 0.5;
      g.moveTo(padL, Y); g.lineTo(W - padR, Y);
      g.fillText(fmtTick(v, step), padL - 4, Y);
    }
    g.stroke();
    g.fillStyle = '#333';
    g.textAlign = 'left'; g.textBaseline = 'bottom';
    g.fillText(j === 1 ? 'x east (m) \u2192' : 'x east (m) \u2192', padL, H - 2);
    g.save();
    g.translate(11, padT + 2);
    g.rotate(-Math.PI / 2);
    g.textAlign = 'right'; g.textBaseline = 'middle';
    g.fillText(j === 1 ? 'y north (m) \u2192' : 'z up (m) \u2192', 0, 0);
    g.restore();
    // scale bar
    var sb = niceStep((wx1 - wx0), 5), sbPx = sb * k;
    var sx = W - padR - sbPx - 4, sy = H - 10;
    g.strokeStyle = '#111'; g.lineWidth = 2;
    g.beginPath();
    g.moveTo(sx, sy - 4); g.lineTo(sx, sy); g.lineTo(sx + sbPx, sy); g.lineTo(sx + sbPx, sy - 4);
    g.stroke();
    g.textAlign = 'right'; g.textBaseline = 'bottom'; g.fillStyle = '#111';
    g.fillText(fmtTick(sb, sb) + ' m', sx - 4, H - 3);
    if (j === 2 && wy0 <= 0 && wy1 >= 0) { // ground
      g.strokeStyle = '#7a6a55'; g.lineWidth = 1.5;
      g.beginPath(); g.moveTo(padL, tx.y(0)); g.lineTo(W - padR, tx.y(0)); g.stroke();
    }

    // clip to plot area
    g.save();
    g.beginPath(); g.rect(padL, padT, W - padL - padR, H - padT - padB); g.clip();

    // keep-outs
    arr(s.keepouts).forEach(function (ko) {
      if (!ko) return;
      var ol = arr(ko.outline).filter(function (p) { return pt2(p, 1); });
      if (ol.length < 2) return;
      var m = isNum(ko.margin) ? ko.margin : 0;
      g.fillStyle = 'rgba(200,30,30,0.22)';
      g.strokeStyle = '#b00020';
      g.lineWidth = 1.5;
      var lx = Infinity, hx = -Infinity;
      ol.forEach(function (p) { if (p[0] < lx) lx = p[0]; if (p[0] > hx) hx = p[0]; });
      var labelX, labelY;
      if (j === 1) {
        g.beginPath(); polyline(g, ol, 1, tx); g.closePath(); g.fill(); g.stroke();
        if (m > 0 && ol.length >= 3) {
          g.setLineDash([5, 4]); g.lineWidth = 1;
          g.beginPath(); polyline(g, offsetPolygon(ol, m), 1, tx); g.closePath(); g.stroke();
          g.setLineDash([]);
        }
        var hy = -Infinity;
        ol.forEach(function (p) { if (p[1] > hy) hy = p[1]; });
        labelX = tx.x((lx + hx) / 2); labelY = tx.y(hy + m) - 3;
      } else {
        var zl = isNum(ko.z_lo) ? ko.z_lo : wy0, zh = isNum(ko.z_hi) ? ko.z_hi : wy1;
        var rx = tx.x(lx), ry = tx.y(zh);
        g.fillRect(rx, ry, (hx - lx) * k, (zh - zl) * k);
        g.strokeRect(rx, ry, (hx - lx) * k, (zh - zl) * k);
        if (m > 0) {
          g.setLineDash([5, 4]); g.lineWidth = 1;
          g.strokeRect(tx.x(lx - m), tx.y(zh + m), (hx - lx + 2 * m) * k, (zh - zl + 2 * m) * k);
          g.setLineDash([]);
        }
        labelX = tx.x((lx + hx) / 2); labelY = tx.y(zh + m) - 3;
      }
      if (ko.name) {
        g.fillStyle = '#b00020'; g.font = '11px system-ui, sans-serif';
        g.textAlign = 'center'; g.textBaseline = 'bottom';
        g.fillText(str(ko.name), labelX, labelY);
      }
    });

    // contour
    var contour = arr(s.contour);
    g.strokeStyle = '#8a8a8a'; g.lineWidth = 1.5; g.lineJoin = 'round';
    g.beginPath(); polyline(g, contour, j, tx); g.stroke();
    // stations: short ticks across the local direction
    var st = arr(s.stations);
    g.strokeStyle = '#555'; g.lineWidth = 1;
    g.beginPath();
    for (var i = 0; i < st.length; i++) {
      var p = pt2(st[i], j);
      if (!p) continue;
      var a = pt2(st[i - 1], j) || p, bb = pt2(st[i + 1], j) || p;
      var ddx = (bb[0] - a[0]) * k, ddy = -(bb[j] - a[j]) * k, l = Math.hypot(ddx, ddy);
      var X0 = tx.x(p[0]), Y0 = tx.y(p[j]);
      if (l < 1e-6) { g.moveTo(X0 - 2, Y0); g.lineTo(X0 + 2, Y0); continue; }
      var nx = -ddy / l * 3.5, ny = ddx / l * 3.5;
      g.moveTo(X0 - nx, Y0 - ny); g.lineTo(X0 + nx, Y0 + ny);
    }
    g.stroke();

    // neighbours
    g.font = 'bold 11px system-ui, sans-serif';
    arr(s.neighbours).forEach(function (n) {
      if (!n) return;
      var q = pt2(n.position, j);
      if (!q) return;
      var X = tx.x(q[0]), Y = tx.y(q[j]);
      g.globalAlpha = isNum(n.age) && n.age > 5 ? 0.4 : 1;
      g.fillStyle = '#6e6e6e';
      g.beginPath(); g.arc(X, Y, 5, 0, 2 * Math.PI); g.fill();
      g.fillStyle = '#333'; g.textAlign = 'left'; g.textBaseline = 'bottom';
      g.fillText('N' + str(n.id), X + 6, Y - 3);
      g.globalAlpha = 1;
    });

    // vehicles
    var vs = arr(s.vehicles);
    vs.forEach(function (veh, idx) {
      if (!veh) return;
      var col = colour(veh.id, idx);
      g.strokeStyle = col; g.lineJoin = 'round';
      g.lineWidth = 1; g.globalAlpha = 0.8;
      g.beginPath(); polyline(g, arr(veh.track), j, tx); g.stroke();
      g.globalAlpha = 1;
      g.lineWidth = 2; g.setLineDash([6, 4]);
      g.beginPath(); polyline(g, arr(veh.planned), j, tx); g.stroke();
      g.setLineDash([]);
    });
    vs.forEach(function (veh, idx) {
      if (!veh) return;
      var col = colour(veh.id, idx);
      var sp = pt2(veh.setpoint, j), ps = pt2(veh.position, j);
      if (sp) {
        g.strokeStyle = col; g.lineWidth = 2;
        g.beginPath(); g.arc(tx.x(sp[0]), tx.y(sp[j]), 6.5, 0, 2 * Math.PI); g.stroke();
      }
      if (ps) {
        var X = tx.x(ps[0]), Y = tx.y(ps[j]);
        g.fillStyle = col; g.strokeStyle = '#fff'; g.lineWidth = 1.5;
        g.beginPath(); g.arc(X, Y, 5.5, 0, 2 * Math.PI); g.fill(); g.stroke();
        var lab = vname(veh.id);
        g.font = 'bold 12px system-ui, sans-serif';
        g.textAlign = 'left'; g.textBaseline = 'bottom';
        g.lineWidth = 3; g.strokeStyle = 'rgba(255,255,255,0.9)';
        g.strokeText(lab, X + 7, Y - 4);
        g.fillStyle = col;
        g.fillText(lab, X + 7, Y - 4);
      }
    });
    g.restore();
  }

  function fmtTick(v, step) {
    var d = step >= 1 ? 0 : Math.min(3, Math.ceil(-Math.log10(step)));
    var t = v.toFixed(d);
    if (/^-0(\.0*)?$/.test(t)) t = t.slice(1);
    return t.replace('-', MINUS);
  }

  function drawViews() {
    for (var i = 0; i < views.length; i++) {
      try { drawView(views[i], snap); } catch (e) { if (window.console) console.error(e); }
    }
  }

  /* ---------- frame handling ---------- */
  function apply(s) {
    if (!s || typeof s !== 'object') return;
    snap = s;
    lastFrameAt = performance.now();
    var ca = s.controls !== false;
    if (ca !== controlsAllowed) { controlsAllowed = ca; updateControlsState(); }
    try { renderHeader(s); } catch (e) { if (window.console) console.error(e); }
    try { renderVehicles(arr(s.vehicles)); } catch (e) { if (window.console) console.error(e); }
    try { renderAux(s); } catch (e) { if (window.console) console.error(e); }
    drawViews();
    renderConnection();
  }

  function connect() {
    if (typeof EventSource !== 'function') { errored = true; renderConnection(); return; }
    try { es = new EventSource('/api/events'); } catch (e) { errored = true; setTimeout(connect, 3000); return; }
    es.onopen = function () { connected = true; everConnected = true; renderConnection(); };
    es.onmessage = function (ev) {
      connected = true; everConnected = true;
      var s;
      try { s = JSON.parse(ev.data); } catch (e) { return; }
      apply(s);
    };
    es.onerror = function () {
      connected = false; errored = true;
      renderConnection();
      if (es && es.readyState === 2) { // CLOSED: the browser gave up; retry ourselves
        var old = es; es = null;
        try { old.close(); } catch (e) { /* ignore */ }
        setTimeout(connect, 3000);
      }
    };
  }

  function init() {
    loadToken();
    makeButtons(el.fleet, 0);
    updateControlsState();
    renderVehicles([]);
    drawViews();
    fetch('/api/status', { cache: 'no-store' }).then(function (r) {
      return r.ok ? r.json() : null;
    }).then(function (s) {
      if (s && (!snap || !isNum(snap.t) || !isNum(s.t) || s.t >= snap.t)) apply(s);
    }).catch(function () { /* the event stream will fill in */ });
    connect();
    setInterval(renderConnection, 250);
    var redraw = function () { drawViews(); };
    if (typeof ResizeObserver === 'function') {
      var ro = new ResizeObserver(redraw);
      views.forEach(function (v) { if (v.canvas) ro.observe(v.canvas); });
    }
    window.addEventListener('resize', redraw);
  }

  init();
})();
