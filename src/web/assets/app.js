/* hyperpatrol live view: plain ES2017, no dependencies beyond draw.js (window.HPDraw, the
 * drawing shared with the flight report), loaded before this script. */
(function () {
  'use strict';

  var HP = window.HPDraw;
  var ACTIONS = [
    ['start', 'Start'], ['pause', 'Pause'], ['continue', 'Continue'],
    ['land', 'Land'], ['rtl', 'RTL'], ['hold', 'Hold']
  ];
  var COLS = ['id', 'state', 'mode', 'station', 'progress', 'error', 'spark', 'link', 'guard', 'waits', 'controls'];
  var TOKEN_KEY = 'hyperpatrol.token';
  var MINUS = HP.MINUS;
  var DASH = HP.DASH;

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
  var isNum = HP.isNum, arr = HP.arr, str = HP.str, mk = HP.mk, pt2 = HP.pt2;
  function secs(v) { return isNum(v) ? v.toFixed(1) + ' s' : DASH; }
  function mss(v) {
    if (!isNum(v)) return '';
    var s = Math.round(Math.abs(v)), m = Math.floor(s / 60);
    s -= m * 60;
    return (v < 0 ? MINUS : '') + m + ':' + (s < 10 ? '0' : '') + s;
  }
  // A null id takes the colour of id 0 here (the table never shows such a vehicle).
  function colour(id, i) { return HP.colour(id === null ? 0 : id, i); }
  function vname(id) { return 'V' + str(id); }
  function setText(node, text) { if (node.textContent !== text) node.textContent = text; }
  function setCls(node, cls) { if (node.className !== cls) node.className = cls; }
  function setAttr(node, name, v) { if (node.getAttribute(name) !== v) node.setAttribute(name, v); }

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
    li.appendChild(document.createTextNode(' ' + text));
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
    r.holding = mk('span', 'holding');
    r.holding.hidden = true;
    r.gsep = document.createTextNode('');
    r.c.guard.appendChild(r.guardText);
    r.c.guard.appendChild(r.gsep);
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
      setText(r.c.link, v.last_heard.toFixed(1) + ' s ago' +
        (isNum(v.loss) ? ' · loss ' + v.loss.toFixed(1) + ' %' : ''));
      setCls(r.c.link, v.last_heard > 3 ? 'link late' : 'link');
    } else { setText(r.c.link, DASH); setCls(r.c.link, 'link'); }
    var g = v.guard && typeof v.guard === 'object' ? v.guard : null;
    if (g) {
      setText(r.guardText, 'pace ' + (isNum(g.pace) ? g.pace.toFixed(2) : DASH) + ', ' +
        (isNum(g.behind) ? g.behind.toFixed(1) : DASH) + ' s behind');
      setHolding(r, g.holding === true);
      setCls(r.c.guard, 'guard' + (isNum(g.pace) && g.pace < 0.999 ? ' slowed' : ''));
    } else { setText(r.guardText, DASH); setHolding(r, false); setCls(r.c.guard, 'guard'); }
    var wf = v.waits_for ? str(v.waits_for) : '';
    var tx = v.text ? str(v.text) : '';
    setText(r.wf, wf ? 'waits for ' + wf : '');
    r.wf.hidden = !wf;
    setText(r.tx, tx);
    r.tx.hidden = !tx;
  }

  function setHolding(r, on) {
    r.holding.hidden = !on;
    setText(r.holding, on ? 'HOLDING' : '');
    if (r.gsep.data !== (on ? ' ' : '')) r.gsep.data = on ? ' ' : '';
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

  function bounds(s, j) {
    var e = HP.extent(j);
    arr(s.contour).forEach(e.add);
    arr(s.stations).forEach(e.add);
    e.keepouts(s.keepouts, false);
    arr(s.vehicles).forEach(function (v) {
      if (!v) return;
      e.add(v.position); e.add(v.setpoint);
      arr(v.planned).forEach(e.add);
      arr(v.track).forEach(e.add);
    });
    arr(s.neighbours).forEach(function (n) { if (n) e.add(n.position); });
    return e.box({ x0: -10, x1: 10, y0: -10, y1: 10 });
  }

  function drawView(view, s) {
    var c = view.canvas;
    if (!c) return;
    var sz = HP.blank(c), g = sz.g, j = view.j;
    if (!s) return;
    var f = HP.fit(sz.w, sz.h, bounds(s, j), { l: 48, r: 14, t: 14, b: 34 }, 1.04);
    var tx = f.tx;
    HP.drawAxes(g, f, j, { eps: 1e-6 });
    HP.clipPlot(g, f);
    HP.drawKeepouts(g, s.keepouts, j, f, false);
    HP.drawContour(g, s.contour, s.stations, j, f, { colour: '#9a9a9a', width: 1.25, flat: 2 });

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

    // vehicles: flown (last ~60 s) solid, planned (next ~30 s) dashed, setpoint ring, position
    var vs = arr(s.vehicles);
    vs.forEach(function (veh, idx) {
      if (!veh) return;
      HP.drawTracks(g, f, j, colour(veh.id, idx), arr(veh.track), arr(veh.planned),
        { flown: 1, alpha: 0.8, planned: 2.5 });
    });
    vs.forEach(function (veh, idx) {
      if (!veh) return;
      var col = colour(veh.id, idx);
      var sp = pt2(veh.setpoint, j), ps = pt2(veh.position, j);
      if (sp) HP.ring(g, tx.x(sp[0]), tx.y(sp[j]), 6.5, col, 2);
      if (ps) {
        var X = tx.x(ps[0]), Y = tx.y(ps[j]);
        HP.dot(g, X, Y, 5.5, col);
        HP.label(g, vname(veh.id), X + 7, Y - 4, col);
      }
    });
    g.restore();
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
