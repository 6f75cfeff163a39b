// goniod's dashboard: the scans, the running scan's progress, where its views were taken, the
// planner's uncertainty on the object and the rank over the views, the last frame, the rig; all
// from the API of the goniod that serves this page, kept current by its event stream.
'use strict';

const TOKEN_KEY = 'goniod-token';
// The object seen from these directions (azimuth, elevation in degrees), side by side.
const SURFACE_VIEWS = [[-60, 25], [60, 25], [180, 25]];
const SPHERE_VIEW = [-35, 22];

const $ = (id) => document.getElementById(id);

const state = {
  scans: new Map(),  // id -> ScanInfo as the API gives it
  selected: null,    // the scan the panels show
  views: [],         // its committed views: {index, camera, light, rank_fraction, joints_deg}
  total: 0,
  stage: null,       // its view on the way: {index, stage, camera, light}
  eta: null,
  surface: null,     // GET /v1/scans/{id}/surface
  surfaceLoading: false,
  surfaceStale: false,
};

// --- API ------------------------------------------------------------------------------------

function token() { return sessionStorage.getItem(TOKEN_KEY) || ''; }

function say(text) { $('message').textContent = text; }

// `signed`: a GET that needs a token too (the audit).
async function api(method, path, signed = false) {
  const init = { method, headers: {} };
  if (method !== 'GET' || signed) init.headers.Authorization = 'Bearer ' + token();
  const res = await fetch(path, init);
  const body = res.headers.get('Content-Type')?.startsWith('application/json') ? await res.json() : null;
  if (!res.ok) {
    const e = body?.error;
    throw new Error(e ? `${e.code}: ${e.message}` : `${method} ${path}: HTTP ${res.status}`);
  }
  return body;
}

// A mutating call from a button: its refusal is shown, not thrown.
async function act(what, fn) {
  if (!token()) { say(`${what}: paste the API token first (goniod's state dir, file api-token)`); return; }
  try {
    await fn();
    say('');
  } catch (e) {
    say(`${what}: ${e.message}`);
  }
}

async function startScan(id) {
  const s = state.scans.get(id);
  if (s && s.state === 'created') {
    const v = await api('POST', `/v1/scans/${id}/validate`);
    if (!v.ok) throw new Error(v.problems.join('; '));
  }
  await api('POST', `/v1/scans/${id}/start`);
  select(id);
}

// --- scans ----------------------------------------------------------------------------------

const ACTIONS = {
  start: ['created', 'validated'],
  pause: ['queued', 'running'],
  resume: ['paused'],
  abort: ['queued', 'running', 'paused'],
};

function renderScans() {
  const body = $('scans').tBodies[0];
  body.replaceChildren();
  for (const s of [...state.scans.values()].reverse()) {
    const tr = document.createElement('tr');
    tr.dataset.scan = s.id;
    if (s.id === state.selected) tr.className = 'selected';
    const cells = [s.id, s.name, s.state, `${s.views_done} / ${s.views_total}`];
    cells.forEach((text, k) => {
      const td = document.createElement('td');
      td.textContent = text;
      if (k === 2) { td.className = 'state-' + s.state; td.title = s.message || ''; }
      tr.append(td);
    });
    const td = document.createElement('td');
    for (const [action, allowed] of Object.entries(ACTIONS)) {
      const b = document.createElement('button');
      b.textContent = action;
      b.dataset.action = action;
      b.disabled = !allowed.includes(s.state);
      b.addEventListener('click', (ev) => {
        ev.stopPropagation();
        act(`${action} ${s.id}`, () => action === 'start' ? startScan(s.id) : api('POST', `/v1/scans/${s.id}/${action}`));
      });
      td.append(b);
    }
    tr.append(td);
    tr.addEventListener('click', () => select(s.id));
    body.append(tr);
  }
}

function scanChanged(info) {
  state.scans.set(info.id, info);
  if (!state.selected || (info.state === 'running' && info.id !== state.selected)) select(info.id);
  renderScans();
  renderProgress();
  if (['paused', 'completed', 'aborted', 'failed', 'created', 'validated'].includes(info.state)) loadStatus();
}

// Shows scan `id`; its views are fetched once, the events add the rest.
async function select(id) {
  if (state.selected === id) return;
  state.selected = id;
  state.views = [];
  state.stage = null;
  state.eta = null;
  state.surface = null;
  renderScans();
  renderAll();
  try {
    const body = await api('GET', `/v1/scans/${id}/views`);
    if (state.selected !== id) return;
    const known = new Set(state.views.map((v) => v.index));
    for (const v of body.views)
      if (!known.has(v.index)) state.views.push(viewOf(v.record));
    state.views.sort((a, b) => a.index - b.index);
    renderAll();
    if (state.views.length) {
      showFrame(id, state.views[state.views.length - 1].index);
      loadSurface();
      loadFit();
    } else {
      renderFit(id, null);
    }
  } catch (e) {
    say(e.message);
  }
}

function viewOf(r) {
  return { index: r.index, camera: r.camera, light: r.light, rank_fraction: r.metrics.rank_fraction, joints_deg: r.joints_deg };
}

// --- events ---------------------------------------------------------------------------------

function logEvent(type, text) {
  const li = document.createElement('li');
  li.textContent = `${new Date().toLocaleTimeString()} ${type} ${text}`;
  const list = $('events');
  list.prepend(li);
  while (list.children.length > 40) list.lastChild.remove();
}

function connect() {
  const es = new EventSource('/v1/events');  // reconnects by itself, sending Last-Event-ID
  const badge = $('connection');
  es.onopen = () => { badge.textContent = 'live'; badge.className = 'badge open'; };
  es.onerror = () => { badge.textContent = 'reconnecting'; badge.className = 'badge closed'; };
  const on = (type, fn) => es.addEventListener(type, (ev) => {
    try {
      fn(JSON.parse(ev.data));
    } catch (e) {
      say(`event ${type}: ${e.message}`);
    }
  });
  on('snapshot', (d) => {
    state.scans = new Map(d.scans.map((s) => [s.id, s]));
    if (d.gap && state.selected) {  // events were missed: the selected scan's views afresh
      const id = state.selected;
      state.selected = null;
      select(id);
    }
    const running = d.scans.find((s) => s.state === 'running');
    if (running) select(running.id);
    else if (!state.selected && d.scans.length) select(d.scans[d.scans.length - 1].id);
    renderScans();
    renderProgress();
    document.body.dataset.ready = 'true';
  });
  on('scan', (d) => { logEvent('scan', `${d.id} ${d.state} ${d.message}`); scanChanged(d); loadAudit(); });
  for (const stage of ['planned', 'moving', 'captured'])
    on('view_' + stage, (d) => {
      if (d.scan !== state.selected) return;
      state.stage = { index: d.index, stage, camera: d.camera, light: d.light };
      renderProgress();
      if (stage === 'planned') renderSphere();
    });
  on('view', (d) => {
    logEvent('view', `${d.scan} ${d.index + 1}/${d.total}`);
    loadAudit();
    const s = state.scans.get(d.scan);
    if (s) { s.views_done = Math.max(s.views_done, d.index + 1); renderScans(); }
    if (d.scan !== state.selected) return;
    if (!state.views.some((v) => v.index === d.index)) {
      state.views.push({ index: d.index, camera: d.camera, light: d.light, rank_fraction: d.metrics.rank_fraction, joints_deg: d.joints_deg });
      state.views.sort((a, b) => a.index - b.index);
    }
    state.total = d.total;
    state.eta = d.eta_s;
    if (state.stage && state.stage.index <= d.index) state.stage = null;
    renderAll();
    showFrame(d.scan, d.index);
    loadSurface();
    loadFit();  // the view's event comes once its fit is written
    showJoints(d.joints_deg);
  });
  on('fault', (d) => { logEvent('fault', d.message); say('fault: ' + d.message); });
  on('estop', (d) => { logEvent('estop', d.source || ''); say('e-stop'); loadStatus(); loadAudit(); });
  on('rig', (d) => { logEvent('rig', d.action); loadStatus(); loadAudit(); });
}

// --- the fit --------------------------------------------------------------------------------

// The selected scan's fit: its report, its diffuse map and how each texel was fitted.
function loadFit() {
  const id = state.selected;
  if (!id) return;
  const asked = (state.fitAsked = (state.fitAsked || 0) + 1);  // an older reply arriving late is dropped
  api('GET', `/v1/scans/${id}/fit/report.json`).then(
    (r) => { if (state.selected === id && asked === state.fitAsked) renderFit(id, r); },
    () => { if (state.selected === id && asked === state.fitAsked) renderFit(id, null); });  // none yet (or no fit)
}

function renderFit(id, r) {
  const summary = $('fit-summary'), body = $('fit-clusters').tBodies[0];
  body.textContent = '';
  if (!r) {
    summary.textContent = 'no fit yet';
    Object.assign(summary.dataset, { texels: '0', own: '0', through: '0', none: '0' });
    for (const img of ['fit-diffuse', 'fit-mask']) $(img).removeAttribute('src');
    return;
  }
  const n = r.texels, own = r.fitted_texels, through = r.fitted_through_clusters, none = n - own - through;
  const share = (k) => `${((100 * k) / Math.max(1, n)).toFixed(1)} %`;
  summary.textContent = `${n} texels at ${r.atlas}²: ${share(own)} fitted on their own, ${share(through)} through ` +
    `their cluster, ${share(none)} not at all · ${r.views.length} views · residual ${r.rms_normalised_residual.toFixed(3)} σ`;
  Object.assign(summary.dataset, { texels: String(n), own: String(own), through: String(through), none: String(none) });
  const fresh = `?views=${r.views.length}`;  // a new fit, a new picture
  $('fit-diffuse').src = `/v1/scans/${id}/fit/diffuse.png${fresh}`;
  $('fit-mask').src = `/v1/scans/${id}/fit/fitted.png${fresh}`;
  const display = (v) => Math.round(255 * Math.pow(Math.min(1, Math.max(0, v)), 1 / 2.2));
  r.clusters.forEach((c, k) => {
    const tr = document.createElement('tr');
    const rgb = c.diffuse.length === 3 ? c.diffuse : [c.diffuse[0], c.diffuse[0], c.diffuse[0]];
    const swatch = document.createElement('span');
    swatch.className = 'swatch';
    swatch.style.background = `rgb(${rgb.map(display).join(',')})`;
    const cells = [String(k + 1), String(c.texels), c.diffuse.map((v) => v.toFixed(3)).join(' '),
      c.lobes.map((l) => `(${l.c_xy.toFixed(3)}, ${l.c_z.toFixed(3)}, ${l.N.toFixed(1)})`).join(' + ') +
        (c.lost ? ' lost its highlight' : '')];
    cells.forEach((text, j) => {
      const td = document.createElement('td');
      td.textContent = text;
      if (j === 2) td.prepend(swatch);
      tr.append(td);
    });
    body.append(tr);
  });
}

// --- progress, rig, frame -------------------------------------------------------------------

function duration(s) {
  if (s == null || !isFinite(s)) return '–';
  s = Math.round(s);
  return s >= 60 ? `${Math.floor(s / 60)} min ${s % 60} s` : `${s} s`;
}

function renderProgress() {
  const s = state.scans.get(state.selected);
  const done = state.views.length;
  const total = s ? s.views_total : state.total;
  $('selected-scan').textContent = s ? `${s.id} ${s.name}` : '';
  const count = $('view-count');
  count.textContent = `${done} / ${total}`;
  count.dataset.views = String(done);
  $('scan-state').textContent = s ? s.state + (s.message ? ` (${s.message})` : '') : '–';
  $('eta').textContent = s && s.state === 'running' ? duration(state.eta) : '–';
  $('progress-bar').style.width = total ? `${(100 * done) / total}%` : '0';
  $('stage').textContent = state.stage ? `view ${state.stage.index + 1}: ${state.stage.stage}` : '–';
}

function showFrame(id, index) {
  const img = $('frame');
  img.src = `/v1/scans/${id}/views/${index}/frame.png`;
  img.alt = `view ${index + 1}`;
  $('frame-caption').textContent = `view ${index + 1} (levels stretched for display)`;
}

// A frame is linear and mostly dark (16-bit, exposed for the highlights): drawn stretched so that
// its 99.5th percentile is white, with a display gamma.
function drawFrame() {
  const img = $('frame'), cv = $('frame-view');
  cv.width = img.naturalWidth;
  cv.height = img.naturalHeight;
  const g = cv.getContext('2d');
  g.drawImage(img, 0, 0);
  const im = g.getImageData(0, 0, cv.width, cv.height), px = im.data;
  const histogram = new Uint32Array(256);
  for (let i = 0; i < px.length; i += 4) ++histogram[Math.max(px[i], px[i + 1], px[i + 2])];
  let top = 255;
  for (let seen = 0, n = px.length / 4; top > 1 && seen + histogram[top] < n * 0.005; --top) seen += histogram[top];
  const lut = new Uint8ClampedArray(256);
  for (let v = 0; v < 256; ++v) lut[v] = 255 * Math.pow(Math.min(1, v / top), 1 / 2.2);
  for (let i = 0; i < px.length; i += 4) {
    px[i] = lut[px[i]];
    px[i + 1] = lut[px[i + 1]];
    px[i + 2] = lut[px[i + 2]];
  }
  g.putImageData(im, 0, 0);
  cv.dataset.src = img.getAttribute('src');
}

function showJoints(deg) {
  if (!deg) return;
  const names = ['turntable', 'camera elevation', 'light azimuth', 'light elevation'];
  $('rig-axes').textContent = 'at the last view (a scan holds the rig):\n' +
    deg.map((d, k) => `${names[k].padEnd(17)} ${d.toFixed(2).padStart(8)}°`).join('\n');
}

async function loadStatus() {
  try {
    const st = await api('GET', '/v1/status');
    if (st.rig.available) $('rig-axes').textContent = st.rig.axes.join('\n') || '(no axes)';
    else if (!state.views.length) $('rig-axes').textContent = st.rig.message;
  } catch (e) {
    $('rig-axes').textContent = e.message;
  }
}

// The audit trail's last entries, where the token is an admin's; one request at a time, and
// one more after it where it was asked for meanwhile (an outcome is written after its events).
let auditLoading = false, auditAgain = false;
async function loadAudit() {
  if (auditLoading) { auditAgain = true; return; }
  const list = $('audit');
  if (!token()) { list.textContent = "an admin's token shows the last calls here"; return; }
  auditLoading = true;
  try {
    const { entries } = await api('GET', '/v1/audit?limit=8', true);
    list.replaceChildren(...entries.map((e) => {
      const li = document.createElement('li');
      const when = new Date(e.time * 1000).toLocaleTimeString();
      const who = e.who || '(no token)';
      li.textContent = `${when} ${who} ${e.method} ${e.route}${e.params.id ? ' ' + e.params.id : ''} → ${e.outcome ?? '(running)'}`;
      return li;
    }));
  } catch (e) {
    list.textContent = e.message.startsWith('forbidden') ? "an admin's token shows the last calls here" : e.message;
  } finally {
    auditLoading = false;
    if (auditAgain) { auditAgain = false; setTimeout(loadAudit, 200); }
  }
}

// --- pictures -------------------------------------------------------------------------------

// Matlab's jet, as goniod's uncertainty.png: t in [0, 1] to [r, g, b] in [0, 1].
function jet(t) {
  const ch = (x) => Math.min(1, Math.max(0, 1.5 - Math.abs(x)));
  return [ch(4 * t - 3), ch(4 * t - 2), ch(4 * t - 1)];
}

const rgb = (c, shade = 1) => `rgb(${c.map((x) => Math.round(255 * x * shade)).join(',')})`;

// An orthographic camera looking at the origin from (azimuth, elevation), z up.
function camera(azDeg, elDeg) {
  const az = (azDeg * Math.PI) / 180, el = (elDeg * Math.PI) / 180;
  const d = [Math.cos(el) * Math.cos(az), Math.cos(el) * Math.sin(az), Math.sin(el)];  // towards the viewer
  const right = [-Math.sin(az), Math.cos(az), 0];
  const up = [-Math.sin(el) * Math.cos(az), -Math.sin(el) * Math.sin(az), Math.cos(el)];
  return { d, right, up };
}
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];

function loadSurface() {
  if (state.surfaceLoading) { state.surfaceStale = true; return; }
  const id = state.selected;
  state.surfaceLoading = true;
  api('GET', `/v1/scans/${id}/surface`)
    .then((s) => { if (state.selected === id) { state.surface = s; renderSurface(); } })
    .catch(() => {})  // none yet: the picture stays as it is
    .finally(() => {
      state.surfaceLoading = false;
      if (state.surfaceStale) { state.surfaceStale = false; loadSurface(); }
    });
}

// The rank of a point's H: unseen (0) dark grey, then purple, blue, yellow; full rank green.
function rankColour(r, L) {
  if (r >= L) return [0.18, 0.63, 0.26];
  const low = [[0.23, 0.23, 0.23], [0.43, 0.25, 0.79], [0.12, 0.44, 0.92], [0.89, 0.70, 0.25]];
  return low[Math.min(r, low.length - 1)];
}

// The mesh from each of SURFACE_VIEWS by the painter's algorithm (far triangles first, back
// faces dropped), shaded by the angle to the viewer so that the shape reads; two rows: each
// triangle's log10 ||CoV|| in jet, black below full rank (the paper's figure 6), and its rank
// (how evenly the views cover the object, as figure 8 shows with the smallest singular value).
function renderSurface() {
  const cv = $('surface'), g = cv.getContext('2d');
  g.fillStyle = '#ffffff';
  g.fillRect(0, 0, cv.width, cv.height);
  const s = state.surface;
  if (!s) { cv.dataset.index = '-1'; return; }
  const P = s.positions, T = s.triangles, n = T.length / 3, L = s.parameters;
  const [lo, hi] = s.log10_cov_range || [0, 1];
  const rows = [
    (t) => {
      const v = s.log10_cov[t];
      return v == null || s.rank[t] < L ? [0, 0, 0] : jet(hi > lo ? (v - lo) / (hi - lo) : 0);
    },
    (t) => rankColour(s.rank[t], L),
  ];
  const cell = cv.width / SURFACE_VIEWS.length, rowHeight = cv.height / rows.length;
  const scale = (Math.min(cell, rowHeight) / 2) * 0.92;
  SURFACE_VIEWS.forEach(([az, el], k) => {
    const c = camera(az, el), cx = cell * k + cell / 2;
    const order = [];
    for (let t = 0; t < n; ++t) {
      const a = 3 * T[3 * t], b = 3 * T[3 * t + 1], q = 3 * T[3 * t + 2];
      const e1 = [P[b] - P[a], P[b + 1] - P[a + 1], P[b + 2] - P[a + 2]];
      const e2 = [P[q] - P[a], P[q + 1] - P[a + 1], P[q + 2] - P[a + 2]];
      const nrm = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]];
      const len = Math.hypot(...nrm);
      const facing = len > 0 ? dot(nrm, c.d) / len : 0;
      if (facing <= 0) continue;
      const depth = (P[a] + P[b] + P[q]) * c.d[0] + (P[a + 1] + P[b + 1] + P[q + 1]) * c.d[1] + (P[a + 2] + P[b + 2] + P[q + 2]) * c.d[2];
      order.push([depth, t, facing]);
    }
    order.sort((x, y) => x[0] - y[0]);
    g.lineWidth = 0.6;
    g.lineJoin = 'round';
    rows.forEach((colour, row) => {
      const cy = rowHeight * row + rowHeight / 2;
      for (const [, t, facing] of order) {
        g.beginPath();
        for (let j = 0; j < 3; ++j) {
          const p = 3 * T[3 * t + j], v = [P[p], P[p + 1], P[p + 2]];
          const x = cx + scale * dot(v, c.right), y = cy - scale * dot(v, c.up);
          if (j) g.lineTo(x, y); else g.moveTo(x, y);
        }
        g.closePath();
        const style = rgb(colour(t), 0.45 + 0.55 * facing);
        g.fillStyle = style;
        g.strokeStyle = style;  // closes the hairline seams between neighbours
        g.fill();
        g.stroke();
      }
    });
  });
  g.fillStyle = '#444';
  g.font = '13px system-ui, sans-serif';
  g.fillText(`log10 ||CoV|| after view ${s.index + 1}`, 8, 18);
  g.fillText(`rank after view ${s.index + 1}`, 8, rowHeight + 18);
  let full = 0;
  for (let t = 0; t < n; ++t) if (s.rank[t] >= L) ++full;
  cv.dataset.index = String(s.index);
  cv.dataset.fullRank = (n ? full / n : 0).toFixed(4);
  $('legend-lo').textContent = s.log10_cov_range ? lo.toFixed(2) : '–';
  $('legend-hi').textContent = s.log10_cov_range ? hi.toFixed(2) : '– (no point at full rank yet)';
  renderRankLegend(L);
}

function renderRankLegend(L) {
  const box = $('rank-legend');
  box.replaceChildren();
  for (let r = 0; r <= L; ++r) {
    const span = document.createElement('span');
    const swatch = document.createElement('i');
    swatch.style.background = rgb(rankColour(r, L));
    span.append(swatch, r === 0 ? ' 0 (unseen)' : r === L ? ` ${r} (full)` : ` ${r}`);
    box.append(span);
  }
}

function renderLegend() {
  const cv = $('legend'), g = cv.getContext('2d');
  for (let x = 0; x < cv.width; ++x) {
    g.fillStyle = rgb(jet(x / (cv.width - 1)));
    g.fillRect(x, 0, 1, cv.height);
  }
}

// Every view's camera and light direction on a sphere around the object; the far side faded,
// the newest (or the one on its way) joined by a line.
function renderSphere() {
  const cv = $('sphere'), g = cv.getContext('2d');
  const c = camera(...SPHERE_VIEW), cx = cv.width / 2, cy = cv.height / 2, R = cv.width * 0.42;
  const at = (v) => {
    const l = Math.hypot(...v) || 1, u = v.map((x) => x / l);
    return [cx + R * dot(u, c.right), cy - R * dot(u, c.up), dot(u, c.d)];
  };
  g.clearRect(0, 0, cv.width, cv.height);
  g.strokeStyle = '#3a424c';
  g.lineWidth = 1;
  const circle = (f) => {
    g.beginPath();
    for (let k = 0; k <= 72; ++k) {
      const [x, y] = at(f((2 * Math.PI * k) / 72));
      if (k) g.lineTo(x, y); else g.moveTo(x, y);
    }
    g.stroke();
  };
  for (const el of [-60, -30, 0, 30, 60]) {
    const e = (el * Math.PI) / 180;
    circle((a) => [Math.cos(e) * Math.cos(a), Math.cos(e) * Math.sin(a), Math.sin(e)]);
  }
  for (let az = 0; az < 180; az += 30) {
    const a0 = (az * Math.PI) / 180;
    circle((t) => [Math.cos(t) * Math.cos(a0), Math.cos(t) * Math.sin(a0), Math.sin(t)]);
  }
  g.fillStyle = '#8b949e';
  g.beginPath();
  g.arc(cx, cy, R * 0.18, 0, 2 * Math.PI);
  g.fill();
  const dotAt = (v, colour, r) => {
    const [x, y, z] = at(v);
    g.globalAlpha = z >= 0 ? 1 : 0.3;
    g.fillStyle = colour;
    g.beginPath();
    g.arc(x, y, r, 0, 2 * Math.PI);
    g.fill();
    g.globalAlpha = 1;
  };
  const marks = state.views.map((v) => ({ camera: v.camera, light: v.light }));
  if (state.stage && !state.views.some((v) => v.index === state.stage.index)) marks.push(state.stage);
  marks.forEach((m, k) => {
    const newest = k === marks.length - 1;
    if (newest) {
      const [x0, y0] = at(m.camera), [x1, y1] = at(m.light);
      g.strokeStyle = '#e4e7ea';
      g.setLineDash([4, 4]);
      g.beginPath();
      g.moveTo(x0, y0);
      g.lineTo(cx, cy);
      g.lineTo(x1, y1);
      g.stroke();
      g.setLineDash([]);
    }
    dotAt(m.camera, '#4aa3ff', newest ? 7 : 4.5);
    dotAt(m.light, '#ffb020', newest ? 7 : 4.5);
  });
}

// The fraction of points at each rank after every view; full rank drawn boldest.
function renderRanks() {
  const cv = $('ranks'), g = cv.getContext('2d');
  const W = cv.width, H = cv.height, left = 36, bottom = 24, top = 8, right = 70;
  g.clearRect(0, 0, W, H);
  const s = state.scans.get(state.selected);
  const total = Math.max(1, s ? s.views_total : state.views.length);
  const x = (k) => left + ((W - left - right) * k) / total;
  const y = (f) => top + (H - top - bottom) * (1 - f);
  g.strokeStyle = '#3a424c';
  g.fillStyle = '#8b949e';
  g.font = '11px system-ui, sans-serif';
  for (const f of [0, 0.25, 0.5, 0.75, 1]) {
    g.beginPath(); g.moveTo(left, y(f)); g.lineTo(W - right, y(f)); g.stroke();
    g.fillText(f.toFixed(2), 2, y(f) + 4);
  }
  g.fillText('views', (W - right) / 2, H - 6);
  g.fillText('0', x(0) - 3, H - bottom + 14);
  g.fillText(String(total), x(total) - 6, H - bottom + 14);
  if (!state.views.length) return;
  const L = state.views[0].rank_fraction.length - 1;
  for (let r = 0; r <= L; ++r) {
    g.strokeStyle = rgb(rankColour(r, L), r === 0 ? 2.2 : 1);  // unseen: lighter than the grey grid
    g.lineWidth = r === L ? 3 : 1.5;
    g.beginPath();
    g.moveTo(x(0), y(r === 0 ? 1 : 0));  // before any view every point has rank 0
    for (const v of state.views) g.lineTo(x(v.index + 1), y(v.rank_fraction[r]));
    g.stroke();
    const last = state.views[state.views.length - 1].rank_fraction[r];
    g.fillStyle = g.strokeStyle;
    g.fillText(`rank ${r}${r === L ? ' (full)' : ''}`, W - right + 4, y(last) + 4);
  }
}

function renderAll() {
  renderProgress();
  renderSphere();
  renderRanks();
  renderSurface();
}

// --- start ----------------------------------------------------------------------------------

function init() {
  const field = $('token');
  field.value = token();
  field.addEventListener('input', () => sessionStorage.setItem(TOKEN_KEY, field.value.trim()));
  field.addEventListener('change', loadAudit);  // once pasted or typed, not at each key
  $('frame').addEventListener('load', drawFrame);
  $('estop').addEventListener('click', () => act('e-stop', () => api('POST', '/v1/rig/estop')));
  renderLegend();
  renderAll();
  loadStatus();
  loadAudit();
  connect();
}

document.addEventListener('DOMContentLoaded', init);
