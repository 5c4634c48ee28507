// The scancell console: one more client of the daemon's JSON-RPC API (api/PROTOCOL.md), over the
// WebSocket at /api of the server that served this page. Everything it shows comes from API methods and
// the job.changed / device.state notifications; everything it changes goes through the same methods, with
// the token the operator typed once (kept in sessionStorage: this tab only, gone when it closes).
'use strict';

const TOKEN_KEY = 'scancell.token';
// The shipped examples (config/examples/*.json): every field left out takes the daemon's default.
const JOB_TEMPLATES = {
  calibrate_scanner: { kind: 'calibrate_scanner', activate: true },
  calibrate_tcp: { kind: 'calibrate_tcp', activate: true },
  calibrate_time_offset: { kind: 'calibrate_time_offset', activate: true, pairs: 3 },
  calibrate_turntable: { kind: 'calibrate_turntable', activate: true },
  validate: { kind: 'validate' },
  scan: {
    kind: 'scan', mode: 'continuous', frame: 'base',
    box: { min_table_mm: [-250, -300, 100], max_table_mm: [100, 0, 137] },
    table_angles_deg: [0, 120, 240], speed_mm_s: 40, profile_spacing_mm: 2.0,
  },
  reprocess: { kind: 'reprocess', scan_job_id: 1 },
};
const JOB_HINTS = {
  calibrate_scanner: 'stage_positions_mm (2 … 50 positions), camera_model (dlt, opencv)',
  calibrate_tcp: 'poses (30 … 120), profiles_per_pose (1 … 20), speed_mm_s',
  calibrate_time_offset: 'pairs (1 … 20), speed_mm_s',
  calibrate_turntable: 'angles_deg (3 … 36 angles), estimate_angle_offsets, speed_mm_s',
  validate: 'angles_deg (1 … 36), ball_bar, speed_mm_s',
  scan: 'passes or box + table_angles_deg, mode (continuous, stop_and_go), profile_spacing_mm, frame, label …',
  reprocess: 'scan_job_id (a scan job with a recording), frame',
};
const ACTIVE_STATES = new Set(['queued', 'running', 'waiting_for_operator']);

const $ = (selector) => document.querySelector(selector);

function element(tag, attributes = {}, ...children) {
  const node = document.createElement(tag);
  for (const [key, value] of Object.entries(attributes)) {
    if (key === 'className') node.className = value;
    else if (key.startsWith('on')) node.addEventListener(key.slice(2), value);
    else node.setAttribute(key, value);
  }
  for (const child of children) node.append(child instanceof Node ? child : document.createTextNode(String(child)));
  return node;
}

function showMessage(text, kind = 'ok') {
  const box = $('#message');
  box.textContent = text;
  box.className = kind;
}

function formatSeconds(seconds) {
  if (seconds === undefined || seconds === null || !isFinite(seconds)) return '';
  seconds = Math.max(0, Math.round(seconds));
  const minutes = Math.floor(seconds / 60);
  return minutes > 0 ? `${minutes} min ${seconds % 60} s` : `${seconds} s`;
}

function formatBytes(bytes) {
  if (bytes >= 1 << 20) return `${(bytes / (1 << 20)).toFixed(1)} MiB`;
  if (bytes >= 1024) return `${(bytes / 1024).toFixed(0)} KiB`;
  return `${bytes} B`;
}

// --- the connection: JSON-RPC 2.0 over the WebSocket ---------------------------------------------------
const rpc = {
  socket: null,
  nextId: 1,
  pending: new Map(),
  pingTimer: null,
  handlers: {},

  connect() {
    const socket = new WebSocket(`ws://${location.host}/api`);
    this.socket = socket;
    socket.onmessage = (event) => this.receive(JSON.parse(event.data));
    socket.onclose = () => {
      setConnection('not_connected', 'disconnected: reconnecting…');
      clearInterval(this.pingTimer);
      for (const { reject } of this.pending.values()) reject(new Error('the connection closed'));
      this.pending.clear();
      setTimeout(() => this.connect(), 2000);
    };
  },

  receive(message) {
    if (Array.isArray(message)) {
      message.forEach((item) => this.receive(item));
      return;
    }
    if (message.id !== undefined && this.pending.has(message.id)) {
      const { resolve, reject } = this.pending.get(message.id);
      this.pending.delete(message.id);
      if (message.error) {
        const error = new Error(`${message.error.message} (code ${message.error.code})`);
        error.code = message.error.code;
        reject(error);
      } else {
        resolve(message.result);
      }
      return;
    }
    const handler = this.handlers[message.method];
    if (handler) handler(message.params || {});
  },

  call(method, params = {}, needsToken = false) {
    if (needsToken) {
      const token = sessionStorage.getItem(TOKEN_KEY);
      if (!token) return Promise.reject(new Error(`${method} needs the daemon's token: type it above first`));
      params = { ...params, token };
    }
    if (!this.socket || this.socket.readyState !== WebSocket.OPEN) {
      return Promise.reject(new Error('not connected to scancelld'));
    }
    const id = this.nextId++;
    return new Promise((resolve, reject) => {
      this.pending.set(id, { resolve, reject });
      this.socket.send(JSON.stringify({ jsonrpc: '2.0', id, method, params }));
    });
  },
};

function setConnection(state, text) {
  const box = $('#connection');
  box.className = `state state-${state}`;
  box.textContent = text;
}

// --- the cell and its devices ---------------------------------------------------------------------------
function deviceRow(name) {
  let row = document.querySelector(`#devices tr[data-device="${name}"]`);
  if (!row) {
    row = element('tr', { 'data-device': name }, element('td', {}, name), element('td', { className: 'driver' }),
      element('td', { className: 'state' }), element('td', { className: 'detail' }));
    $('#devices tbody').append(row);
  }
  return row;
}

function showDevice(name, status) {
  const row = deviceRow(name);
  if (status.driver !== undefined) row.querySelector('.driver').textContent = status.driver;
  const state = row.querySelector('.state');
  state.textContent = status.state || '';
  state.className = `state state-${status.state}`;
  row.querySelector('.detail').textContent = status.detail || status.error || '';
}

async function refreshStatus() {
  const status = await rpc.call('cell.status');
  $('#cell-name').textContent = status.cell;
  $('#cell-version').textContent = `scancelld ${status.version}`;
  document.title = `${status.cell} — scancell console`;
  for (const [name, device] of Object.entries(status.devices || {})) showDevice(name, device);
  const active = Object.entries(status.active_calibrations || {}).map(([kind, c]) => `${kind} ${c.id}`).join(', ');
  $('#cell-state').textContent = `cell ${status.state}; active calibrations: ${active || 'none'}`;
  const select = $('#submit-kind');
  if (select.options.length === 0) {
    const kinds = Object.keys(JOB_TEMPLATES);
    for (const kind of kinds) select.append(element('option', { value: kind }, kind));
    selectKind(kinds[0]);
  }
}

// --- jobs -------------------------------------------------------------------------------------------------
const jobs = new Map();
let shownJob = null;

function jobRow(record) {
  let row = document.querySelector(`#jobs tr[data-job="${record.id}"]`);
  if (!row) {
    row = element('tr', { 'data-job': record.id },
      element('td', {}, record.id), element('td', { className: 'kind' }), element('td', { className: 'state' }),
      element('td', { className: 'progress' }, element('progress', { max: 1, value: 0 }), ' ', element('span', { className: 'stage' })),
      element('td', { className: 'eta' }), element('td', { className: 'actions' }));
    const body = $('#jobs tbody');
    const newer = [...body.children].find((other) => Number(other.dataset.job) < record.id);
    body.insertBefore(row, newer || null);
  }
  return row;
}

function showJobRow(record) {
  jobs.set(record.id, { ...(jobs.get(record.id) || {}), ...record });
  const row = jobRow(record);
  row.querySelector('.kind').textContent = record.kind;
  const state = row.querySelector('.state');
  state.textContent = record.state;
  state.className = `state state-${record.state}`;
  const progress = record.progress || {};
  const fraction = record.state === 'succeeded' ? 1 : (progress.fraction || 0);
  row.querySelector('progress').value = fraction;
  row.querySelector('.stage').textContent = record.state === 'waiting_for_operator' && record.message
    ? `waiting: ${record.message}`
    : `${Math.round(fraction * 100)} % ${progress.stage || ''}${record.error ? `: ${record.error}` : ''}`;
  row.querySelector('.eta').textContent = record.state === 'running' ? formatSeconds(progress.eta_s) : '';
  const actions = row.querySelector('.actions');
  actions.replaceChildren(element('button', { type: 'button', className: 'open', onclick: () => showJob(record.id) }, 'open'));
  if (ACTIVE_STATES.has(record.state)) {
    actions.append(' ', element('button', { type: 'button', className: 'cancel', onclick: () => act('job.cancel', record.id) }, 'cancel'));
  }
  if (record.state === 'waiting_for_operator') {
    actions.append(' ', element('button', { type: 'button', className: 'resume', onclick: () => act('job.resume', record.id) }, 'resume'));
    row.title = record.message || '';
  }
}

async function act(method, id) {
  try {
    await rpc.call(method, { id }, true);
    showMessage(`${method} ${id}: done`);
  } catch (error) {
    showMessage(`${method} ${id}: ${error.message}`, 'error');
  }
}

async function refreshJobs() {
  const { jobs: records } = await rpc.call('job.list', { limit: 50 });
  for (const record of records.reverse()) showJobRow(record);
}

async function showJob(id) {
  shownJob = id;
  const record = await rpc.call('job.get', { id });
  $('#job-section').hidden = false;
  $('#job-id').textContent = `${id} (${record.kind}, ${record.state})`;
  $('#job-result').textContent = JSON.stringify(record.result || {}, null, 2);
  $('#job-record').textContent = JSON.stringify(record, null, 2);
  const box = $('#job-pictures');
  box.replaceChildren();
  const { pictures } = await rpc.call('picture.list', { job_id: id });
  for (const picture of pictures) {
    if (!picture.path) {
      box.append(element('p', { className: 'hint' }, `${picture.name}: not made (${picture.error || 'no file'})`));
      continue;
    }
    // Over HTTP: the browser caches it under its ETag (the picture's CRC-32).
    box.append(element('figure', {},
      element('img', { className: 'picture', 'data-name': picture.name, alt: picture.name,
                       src: `/jobs/${id}/pictures/${encodeURIComponent(picture.name)}.png?crc32=${picture.crc32}` }),
      element('figcaption', {}, `${picture.name}, ${picture.width_px}×${picture.height_px}`)));
  }
  if (record.result && record.result.cloud_id) {
    box.append(element('button', { type: 'button', onclick: () => viewCloud(record.result.cloud_id) }, `view cloud ${record.result.cloud_id}`));
  }
}

function onJobChanged(record) {
  showJobRow(record);
  if (!ACTIVE_STATES.has(record.state)) {
    refreshCalibrations().catch(() => {});
    refreshClouds().catch(() => {});
    refreshStatus().catch(() => {});
    if (shownJob === record.id) showJob(record.id).catch(() => {});
  }
}

// --- submitting ------------------------------------------------------------------------------------------
function selectKind(kind) {
  $('#submit-kind').value = kind;
  $('#submit-job').value = JSON.stringify(JOB_TEMPLATES[kind], null, 2);
  $('#submit-hint').textContent = `fields (every one optional): ${JOB_HINTS[kind] || ''}; api/PROTOCOL.md lists their ranges`;
}

async function submitJob(event) {
  event.preventDefault();
  let job;
  try {
    job = JSON.parse($('#submit-job').value);
  } catch (error) {
    showMessage(`the job is not JSON: ${error.message}`, 'error');
    return;
  }
  try {
    const { id } = await rpc.call('job.submit', { job }, true);
    showMessage(`job ${id} (${job.kind}) submitted`);
    showJobRow({ id, kind: job.kind, state: 'queued', progress: {} });
  } catch (error) {
    showMessage(`job.submit: ${error.message}`, 'error');
  }
}

// --- calibrations ------------------------------------------------------------------------------------------
// The 1σ of a calibration (its data's uncertainty_1sigma), as "name value" pairs of its numbers.
function sigmaSummary(uncertainty) {
  const parts = [];
  const walk = (value, name) => {
    if (parts.length >= 6) return;
    if (typeof value === 'number') parts.push(`${name} ${value.toPrecision(2)}`);
    else if (value && typeof value === 'object' && !Array.isArray(value)) {
      for (const [key, inner] of Object.entries(value)) walk(inner, name ? `${name}.${key}` : key);
    }
  };
  walk(uncertainty || {}, '');
  return parts.join(', ');
}

// Where a calibration keeps its 1σ: the scanner's in uncertainty_1sigma, the turntable's in its report's,
// the TCP's as the report's *_sigma_* numbers.
function uncertaintyOf(data) {
  if (data.uncertainty_1sigma) return data.uncertainty_1sigma;
  const report = data.report || {};
  if (report.uncertainty_1sigma) return report.uncertainty_1sigma;
  return Object.fromEntries(Object.entries(report).filter(([key, value]) => /sigma/.test(key) && typeof value === 'number'));
}

async function refreshCalibrations() {
  const { calibrations } = await rpc.call('calibration.list');
  const body = $('#calibrations tbody');
  const rows = [];
  for (const calibration of calibrations) {
    const full = await rpc.call('calibration.get', { id: calibration.id });
    const sigma = sigmaSummary(uncertaintyOf(full.data || {}));
    const actions = calibration.active
      ? element('span', { className: 'state state-ready' }, 'active')
      : element('button', { type: 'button', className: 'activate', onclick: () => activate(calibration.id) }, 'activate');
    rows.push(element('tr', { 'data-calibration': calibration.id }, element('td', {}, calibration.id),
      element('td', {}, calibration.kind), element('td', {}, calibration.version),
      element('td', {}, calibration.job_id ?? ''), element('td', { className: 'detail' }, sigma), element('td', {}, actions)));
  }
  body.replaceChildren(...rows);
}

async function activate(id) {
  try {
    await rpc.call('calibration.activate', { id }, true);
    showMessage(`calibration ${id} is active`);
    await refreshCalibrations();
    await refreshStatus();
  } catch (error) {
    showMessage(`calibration.activate ${id}: ${error.message}`, 'error');
  }
}

// --- clouds --------------------------------------------------------------------------------------------------
async function refreshClouds() {
  const { clouds } = await rpc.call('cloud.list');
  const rows = clouds.map((cloud) => element('tr', { 'data-cloud': cloud.id },
    element('td', {}, cloud.id), element('td', {}, cloud.job_id ?? ''), element('td', {}, cloud.point_count),
    element('td', {}, cloud.frame), element('td', {}, formatBytes(cloud.size_bytes)),
    element('td', {}, element('button', { type: 'button', className: 'view', onclick: () => viewCloud(cloud.id) }, 'view'))));
  $('#clouds tbody').replaceChildren(...rows);
}

async function viewCloud(id) {
  const box = $('#cloud-view-box');
  box.hidden = false;
  $('#cloud-view-caption').textContent = `cloud ${id}: loading…`;
  try {
    const info = await rpc.call('cloud.info', { id });
    const shown = await CloudView.show($('#cloud-view'), `/clouds/${id}.${info.format}`);
    $('#cloud-view-caption').textContent =
      `cloud ${id}: ${info.point_count} points (${shown.shown} shown${shown.shown < shown.total ? ', decimated' : ''}), ` +
      `frame ${info.frame}, coloured by ${shown.colouredBy}, z ${shown.zMin.toFixed(1)} … ${shown.zMax.toFixed(1)} mm`;
    box.dataset.loaded = String(id);
  } catch (error) {
    $('#cloud-view-caption').textContent = `cloud ${id}: ${error.message}`;
  }
}

// --- camera: the live view (camera.preview), refreshed while the panel is open ------------------------------
const CAMERA_PERIOD_MS = 330;  // about 3 frames a second; one request at a time
let cameraTimer = null;
let cameraAsking = false;  // a camera.preview in flight: opening the panel again starts no second loop

function cameraParams() {
  const params = {};
  const exposure = $('#camera-exposure').value.trim(), gain = $('#camera-gain').value.trim();
  if (exposure !== '') params.exposure_us = Number(exposure);
  if (gain !== '') params.gain = Number(gain);
  return params;
}

async function refreshCamera() {
  cameraTimer = null;
  const panel = $('#camera-panel');
  if (!panel.open || document.hidden) return;
  const params = cameraParams();
  const started = performance.now();
  cameraAsking = true;
  try {
    const preview = await rpc.call('camera.preview', params, Object.keys(params).length > 0);
    const image = $('#camera-image');
    image.src = `data:image/png;base64,${preview.png_base64}`;
    image.dataset.stripePoints = String(preview.stripe_points);
    $('#camera-caption').textContent =
      `${preview.stripe_points} stripe points of ${preview.stripe_lines} lines; exposure ${preview.exposure_us.toFixed(0)} µs, ` +
      `gain ${preview.gain.toFixed(1)}; frame ${preview.frame_width_px} × ${preview.frame_height_px} px` +
      (preview.warnings.length ? `; ${preview.warnings.join('; ')}` : '');
    $('#camera-caption').className = '';
  } catch (error) {
    $('#camera-caption').textContent = `camera.preview: ${error.message}`;
    $('#camera-caption').className = 'error';
  }
  cameraAsking = false;
  // Busy (a job runs) or failing: ask again, less often.
  const wait = $('#camera-caption').className === 'error' ? 2000 : CAMERA_PERIOD_MS;
  if (panel.open && !document.hidden) {
    cameraTimer = setTimeout(refreshCamera, Math.max(0, wait - (performance.now() - started)));
  }
}

function startCamera() {
  if ($('#camera-panel').open && !document.hidden && cameraTimer === null && !cameraAsking) cameraTimer = setTimeout(refreshCamera, 0);
}

// --- start -------------------------------------------------------------------------------------------------
function start() {
  $('#token-form').addEventListener('submit', (event) => {
    event.preventDefault();
    const token = $('#token').value.trim();
    if (token) sessionStorage.setItem(TOKEN_KEY, token);
    else sessionStorage.removeItem(TOKEN_KEY);
    $('#token').value = '';
    $('#token-state').textContent = token ? 'token set (this tab only)' : 'no token';
  });
  $('#token-state').textContent = sessionStorage.getItem(TOKEN_KEY) ? 'token set (this tab only)' : 'no token';
  $('#submit-kind').addEventListener('change', (event) => selectKind(event.target.value));
  $('#submit-form').addEventListener('submit', submitJob);
  $('#camera-panel').addEventListener('toggle', startCamera);
  document.addEventListener('visibilitychange', startCamera);
  $('#job-close').addEventListener('click', () => { $('#job-section').hidden = true; shownJob = null; });

  rpc.handlers['server.hello'] = (hello) => {
    setConnection('ready', `connected (protocol ${hello.protocol_version})`);
    // The API closes a connection that sends nothing for its idle timeout: a page that only listens pings.
    const idle_s = hello.idle_timeout_s || 60;
    clearInterval(rpc.pingTimer);
    rpc.pingTimer = setInterval(() => rpc.call('server.ping').catch(() => {}), Math.max(500, (idle_s * 1000) / 3));
    Promise.all([refreshStatus(), refreshJobs(), refreshCalibrations(), refreshClouds()])
      .catch((error) => showMessage(error.message, 'error'));
  };
  rpc.handlers['job.changed'] = onJobChanged;
  rpc.handlers['device.state'] = (params) => showDevice(params.device, params);
  rpc.connect();
}

start();
