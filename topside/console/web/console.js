// fls-topside's operator console. The map is in metres of the mosaic's UTM grid around the
// server's map origin (Leaflet's CRS.Simple, [y, x]); the server converts to and from lat/lon.
// State arrives over the WebSocket /ws; commands go back over it (docs/console.md).
'use strict';

(function () {
  const $ = (id) => document.getElementById(id);
  const map = L.map('map', {
    crs: L.CRS.Simple,
    minZoom: -6,
    maxZoom: 6,
    zoomSnap: 1,  // Whole zooms only: Leaflet 1.9's redraw() asks fractional tile zooms otherwise.
    attributionControl: false,
    center: [0, 0],
    zoom: -1,
  });
  L.control.scale({ imperial: false, position: 'bottomleft' }).addTo(map);
  map.on('movestart zoomstart', () => { if (!programmatic) follow = false; });

  // A station with several vehicles shows one at a time: ?vehicle=NAME in the page's address
  // picks the first, the selector in the bar switches (docs/console.md "Several vehicles").
  let selected = new URLSearchParams(location.search).get('vehicle') || '';
  const tiles = L.tileLayer('/tiles/{z}/{x}/{y}.png?vehicle={vehicle}&v={v}', {
    tileSize: 256,
    minZoom: -6,
    maxZoom: 6,
    minNativeZoom: -6,
    maxNativeZoom: 4,
    noWrap: true,
    keepBuffer: 4,
    v: 0,
    vehicle: selected,
  }).addTo(map);
  const track = L.polyline([], { color: '#4fc3f7', weight: 2, opacity: 0.8 }).addTo(map);
  const detectionLayer = L.layerGroup().addTo(map);
  const commandLayer = L.layerGroup().addTo(map);
  const vehicleIcon = L.divIcon({
    className: 'vehicle-icon',
    html: '<svg viewBox="-14 -14 28 28" width="28" height="28"><path d="M0,-12 L8,10 L0,5 L-8,10 Z" ' +
      'fill="#ffca28" stroke="#000" stroke-width="1.5"/></svg>',
    iconSize: [28, 28],
    iconAnchor: [14, 14],
  });
  let vehicle = null;
  let state = null;
  let follow = true;  // Keep the mission in view until the operator pans or zooms.
  let programmatic = false;
  let mosaicVersion = -1;
  let lastTileRefresh = 0;
  let mode = 'pan';
  let pending = null;  // The command the operator is about to send.
  let pendingShape = null;
  let boxStart = null;
  let socket = null;
  let nextRequest = 1;
  const waiting = new Map();  // request_id -> description.

  const fmt = (v, digits) => (v === null || v === undefined ? '—' : Number(v).toFixed(digits));
  const ll = (lat, lon) => fmt(lat, 6) + ', ' + fmt(lon, 6);
  function dl(el, rows) {
    el.innerHTML = '';
    for (const [k, v] of rows) {
      const dt = document.createElement('dt');
      dt.textContent = k;
      const dd = document.createElement('dd');
      dd.textContent = v;
      el.append(dt, dd);
    }
  }
  function bytes(n) {
    if (n === null || n === undefined) return '—';
    return n < 1024 ? n + ' B' : (n / 1024).toFixed(1) + ' kB';
  }

  // --- The map tools -----------------------------------------------------------------------
  function setMode(m) {
    mode = m;
    for (const b of document.querySelectorAll('button.mode')) {
      b.classList.toggle('active', b.dataset.mode === m);
    }
    if (m === 'request_detail') map.dragging.disable(); else map.dragging.enable();
    map.getContainer().style.cursor = m === 'pan' ? '' : 'crosshair';
  }
  for (const b of document.querySelectorAll('button.mode')) {
    b.addEventListener('click', () => setMode(b.dataset.mode));
  }
  function clearPending() {
    pending = null;
    if (pendingShape) commandLayer.removeLayer(pendingShape);
    pendingShape = null;
    $('pending').hidden = true;
  }
  function showPending(command, text, shape) {
    clearPending();
    pending = command;
    pendingShape = shape.addTo(commandLayer);
    $('pending-text').textContent = text;
    $('pending').hidden = false;
  }
  map.on('click', (e) => {
    if (mode !== 'go_back') return;
    const radius = Number($('goback-radius').value);
    const x = e.latlng.lng, y = e.latlng.lat;
    const pattern = $('goback-pattern').value;
    showPending({ kind: 'go_back', x: x, y: y, radius_m: radius, pattern: pattern },
      'GO BACK to x ' + x.toFixed(1) + ' m, y ' + y.toFixed(1) + ' m, second look: ' + pattern + ' of ' + radius + ' m',
      L.circle([y, x], { radius: radius, color: '#ffca28', dashArray: '6 4', fill: false }));
  });
  map.on('mousedown', (e) => {
    if (mode !== 'request_detail') return;
    boxStart = e.latlng;
  });
  map.on('mousemove', (e) => {
    $('cursor').textContent = 'x ' + e.latlng.lng.toFixed(1) + ' m, y ' + e.latlng.lat.toFixed(1) + ' m';
    if (mode === 'request_detail' && boxStart) {
      if (pendingShape) commandLayer.removeLayer(pendingShape);
      pendingShape = L.rectangle(L.latLngBounds(boxStart, e.latlng),
        { color: '#ffca28', dashArray: '6 4', fill: false }).addTo(commandLayer);
    }
  });
  map.on('mouseup', (e) => {
    if (mode !== 'request_detail' || !boxStart) return;
    const a = boxStart, b = e.latlng;
    boxStart = null;
    if (Math.abs(a.lat - b.lat) < 0.5 || Math.abs(a.lng - b.lng) < 0.5) return;
    const cmd = { kind: 'request_detail', x0: Math.min(a.lng, b.lng), y0: Math.min(a.lat, b.lat),
      x1: Math.max(a.lng, b.lng), y1: Math.max(a.lat, b.lat) };
    showPending(cmd, 'DETAIL of ' + (cmd.x1 - cmd.x0).toFixed(1) + ' x ' + (cmd.y1 - cmd.y0).toFixed(1) + ' m',
      L.rectangle(L.latLngBounds(a, b), { color: '#ffca28', dashArray: '6 4', fill: false }));
  });
  $('pending-send').addEventListener('click', () => {
    if (pending) send(pending, $('pending-text').textContent);
    clearPending();
    setMode('pan');
  });
  $('pending-cancel').addEventListener('click', clearPending);
  $('send-range').addEventListener('click', () =>
    send({ kind: 'set_range', range_m: Number($('range-m').value) }, 'range ' + $('range-m').value + ' m'));
  $('send-tilt').addEventListener('click', () =>
    send({ kind: 'set_tilt', tilt_deg: Number($('tilt-deg').value) }, 'tilt ' + $('tilt-deg').value + ' deg'));

  function send(command, what) {
    $('command-error').textContent = '';
    if (!socket || socket.readyState !== WebSocket.OPEN) {
      $('command-error').textContent = 'not connected to fls-topside: ' + what + ' not sent';
      return;
    }
    const id = nextRequest++;
    const to = state && state.vehicle_name ? state.vehicle_name : '';
    waiting.set(id, to ? to + ': ' + what : what);
    const message = { op: 'command', request_id: id, command: command };
    if (to) message.vehicle = to;  // Never another vehicle's, even right after a switch.
    socket.send(JSON.stringify(message));
  }

  // --- Rendering the state -----------------------------------------------------------------
  const STEPS = ['queued', 'sent', 'acked', 'executed'];
  function renderCommands(commands) {
    const ol = $('commands');
    ol.innerHTML = '';
    for (const c of commands.slice().reverse()) {
      const li = document.createElement('li');
      li.dataset.commandId = c.id;
      li.dataset.kind = c.kind;
      li.dataset.state = c.state;
      const what = document.createElement('span');
      what.className = 'what';
      what.textContent = '#' + c.id + ' ' + c.kind + ' ' + c.summary;
      li.append(what);
      const steps = document.createElement('span');
      steps.className = 'steps';
      const reached = c.state === 'accepted' ? 2 : c.state === 'rejected' ? 2 : STEPS.indexOf(c.state);
      STEPS.forEach((s, i) => {
        const el = document.createElement('span');
        el.className = 'step';
        if (c.state === 'rejected' && i === 2) {
          el.textContent = 'rejected';
          el.classList.add('rejected');
        } else {
          el.textContent = s;
          if (i < reached) el.classList.add('done');
          if (i === reached) el.classList.add('now');
        }
        if (!(c.state === 'rejected' && i === 3)) steps.append(el);
      });
      li.append(steps);
      if (c.reason) {
        const r = document.createElement('span');
        r.className = 'reason';
        r.textContent = c.reason;
        li.append(r);
      }
      ol.append(li);
    }
  }

  function scoreColour(score) {
    const s = Math.max(0, Math.min(1, score || 0));
    return 'rgb(255,' + Math.round(220 - 170 * s) + ',' + Math.round(60 - 60 * s) + ')';
  }
  function renderDetections(ds) {
    detectionLayer.clearLayers();
    const ol = $('detections');
    ol.innerHTML = '';
    $('detection-count').textContent = ds.length;
    for (const d of ds.slice().sort((a, b) => b.score - a.score)) {
      if (!d.xy) continue;
      const [x, y] = d.xy;
      const m = L.circleMarker([y, x], { radius: 8, color: scoreColour(d.score), weight: 2, fillOpacity: 0.15 })
        .bindTooltip('#' + d.id + ' score ' + fmt(d.score, 2) + ', ' + fmt(d.length_m, 1) + ' x ' +
          fmt(d.width_m, 1) + ' m');
      m.on('click', () => {
        if (mode === 'go_back') return;  // The map's click places the point.
        const radius = Number($('goback-radius').value);
        const pattern = $('goback-pattern').value;
        showPending({ kind: 'go_back', lat: d.lat, lon: d.lon, radius_m: radius, pattern: pattern },
          'GO BACK to detection #' + d.id + ' (' + ll(d.lat, d.lon) + '), second look: ' + pattern + ' of ' + radius + ' m',
          L.circle([y, x], { radius: radius, color: '#ffca28', dashArray: '6 4', fill: false }));
      });
      m.addTo(detectionLayer);
      const li = document.createElement('li');
      li.dataset.detectionId = d.id;
      li.textContent = '#' + d.id + '  score ' + fmt(d.score, 2) + '  ' + ll(d.lat, d.lon);
      li.addEventListener('click', () => map.setView([y, x], Math.max(map.getZoom(), 2)));
      ol.append(li);
    }
  }

  // The fleet's selector: one option per vehicle, with its detections and whether it is heard.
  function renderFleet(s) {
    const sel = $('vehicle-select');
    const vs = s.vehicles || [];
    sel.hidden = vs.length === 0;
    if (!vs.length) return;
    if (sel.options.length !== vs.length) {
      sel.innerHTML = '';
      for (const v of vs) sel.append(new Option(v.name, v.name));
    }
    vs.forEach((v, i) => {
      const o = sel.options[i];
      o.value = v.name;
      o.textContent = v.name + ' · ' + v.detection_count + ' det' + (v.connected ? '' : ' · link down') +
        (v.mission_complete ? ' · done' : '');
    });
    sel.value = s.vehicle_name;
  }
  function switchVehicle(name) {
    if (!socket || socket.readyState !== WebSocket.OPEN || (state && state.vehicle_name === name)) return;
    selected = name;
    clearPending();
    if (vehicle) { map.removeLayer(vehicle); vehicle = null; }
    mosaicVersion = -1;
    lastTileRefresh = 0;
    follow = true;
    $('range-m').value = '';
    $('tilt-deg').value = '';
    tiles.options.vehicle = name;
    tiles.redraw();
    const u = new URL(location.href);
    u.searchParams.set('vehicle', name);
    history.replaceState(null, '', u);
    socket.send(JSON.stringify({ op: 'select', vehicle: name }));
  }
  $('vehicle-select').addEventListener('change', (e) => switchVehicle(e.target.value));

  function render(s) {
    if (s.vehicle_name !== undefined) {
      // A state of the vehicle followed before a switch, already on its way: skip it.
      if (selected && s.vehicle_name !== selected) return;
      if (!selected) {
        selected = s.vehicle_name;
        tiles.options.vehicle = selected;
      }
    }
    state = s;
    renderFleet(s);
    $('mission-time').textContent = 'T+' + fmt(s.mission_time_s, 0) + ' s';
    const v = s.vehicle;
    const vs = $('vehicle-state');
    vs.textContent = v ? v.state.replace('_', ' ') : 'no vehicle';
    vs.className = 'chip ' + (v ? (v.state === 'going_back' ? 'warn' : 'good') : 'bad');
    if (v && v.xy) {
      const at = [v.xy[1], v.xy[0]];
      if (!vehicle) vehicle = L.marker(at, { icon: vehicleIcon, interactive: false, zIndexOffset: 1000 }).addTo(map);
      vehicle.setLatLng(at);
      const svg = vehicle.getElement() && vehicle.getElement().querySelector('svg');
      if (svg) svg.style.transform = 'rotate(' + v.heading_deg + 'deg)';
    }
    dl($('vehicle'), v ? [
      ['position', ll(v.lat, v.lon)],
      ['heading', fmt(v.heading_deg, 0) + '°'],
      ['speed', fmt(v.speed_mps, 1) + ' m/s'],
      ['sonar range', fmt(v.range_m, 0) + ' m'],
      ['sonar tilt', fmt(v.tilt_deg, 0) + '°'],
      ['frames', v.frames_processed],
      ['partials sent', v.partial_mosaics_sent],
    ] : [['', 'not heard yet']]);
    if (v && document.activeElement !== $('range-m') && !$('range-m').value) $('range-m').value = v.range_m;
    if (v && document.activeElement !== $('tilt-deg') && !$('tilt-deg').value) $('tilt-deg').value = v.tilt_deg;

    const l = s.link;
    const heard = l.heard_ago_s;
    const ls = $('link-state');
    ls.textContent = !l.connected ? 'link down' : heard === null ? 'link up, vehicle silent' :
      'heard ' + fmt(heard, 0) + ' s ago';
    ls.className = 'chip ' + (!l.connected ? 'bad' : heard !== null && heard < 60 ? 'good' : 'warn');
    dl($('link'), [
      ['connected', l.connected ? 'yes' : 'no'],
      ['rate', l.bitrate_bps ? l.bitrate_bps.toLocaleString('en') + ' bps' : '—'],
      ['backlog out', bytes(l.backlog_bytes) + ' (' + l.pending_messages + ' msgs)'],
      ['vehicle backlog', bytes(l.vehicle_backlog_bytes)],
      ['last heard', heard === null ? 'never' : fmt(heard, 0) + ' s ago'],
      ['delay', l.delay_s === null ? '—' : fmt(l.delay_s, 1) + ' s (ARQ round trip / 2)'],
      ['last message age', l.message_age_s === null ? '—' : fmt(l.message_age_s, 1) + ' s'],
    ]);

    const m = s.mosaic;
    dl($('mosaic'), m ? [
      ['partials', m.partials + (m.detail_mosaics ? ' (' + m.detail_mosaics + ' detail)' : '')],
      ['cells', m.width_cells + ' × ' + m.height_cells + ' of ' + m.cell_m + ' m'],
      ['grid', 'UTM ' + s.map.utm_zone + (s.map.utm_north ? 'N' : 'S') + ' (EPSG:' + s.map.epsg + ')'],
    ] : [['', 'no partial mosaic yet']]);
    if (m && m.version !== mosaicVersion && Date.now() - lastTileRefresh > 1500) {
      mosaicVersion = m.version;
      lastTileRefresh = Date.now();
      tiles.options.v = m.version;
      tiles.redraw();
    }
    if (follow) {
      let b = m ? L.latLngBounds([m.bounds.y0, m.bounds.x0], [m.bounds.y1, m.bounds.x1]) : null;
      for (const p of (v && v.xy ? [v.xy] : []).concat(s.track)) {
        const q = L.latLng(p[1], p[0]);
        b = b ? b.extend(q) : L.latLngBounds(q, q);
      }
      if (b) {
        programmatic = true;
        map.fitBounds(b.pad(0.1), { maxZoom: 2, animate: false });
        programmatic = false;
      }
    }
    track.setLatLngs(s.track.map((p) => [p[1], p[0]]));
    renderDetections(s.detections);
    renderCommands(s.commands);
  }

  // --- The WebSocket -----------------------------------------------------------------------
  function connect() {
    const proto = location.protocol === 'https:' ? 'wss://' : 'ws://';
    socket = new WebSocket(proto + location.host + '/ws' +
      (selected ? '?vehicle=' + encodeURIComponent(selected) : ''));
    const ss = $('socket-state');
    let opened = false;
    socket.onopen = () => { opened = true; ss.textContent = 'console live'; ss.className = 'chip good'; };
    socket.onclose = () => {
      ss.className = 'chip bad';
      if (opened) {
        ss.textContent = 'console disconnected, retrying';
        setTimeout(connect, 2000);
        return;
      }
      // Refused at once: not logged in (no cookie, or the station's secret was renewed), or
      // a vehicle this station does not have (then take its first).
      fetch('/api/state', { cache: 'no-store' }).then((r) => {
        if (r.status === 401) {
          ss.textContent = 'not logged in: open the console_login_url fls-topside printed';
          setTimeout(connect, 5000);
          return;
        }
        selected = '';
        ss.textContent = 'console disconnected, retrying';
        setTimeout(connect, 2000);
      }, () => {
        ss.textContent = 'console disconnected, retrying';
        setTimeout(connect, 2000);
      });
    };
    socket.onmessage = (e) => {
      let msg;
      try { msg = JSON.parse(e.data); } catch (err) { return; }
      if (msg.type === 'state') {
        render(msg);
      } else if (msg.type === 'command_result') {
        const what = waiting.get(msg.request_id) || 'command';
        waiting.delete(msg.request_id);
        if (!msg.ok) $('command-error').textContent = what + ': ' + msg.error;
        socket.send(JSON.stringify({ op: 'state' }));
      } else if (msg.type === 'error') {
        $('command-error').textContent = msg.error;
      }
    };
  }
  connect();
  window.flsConsole = { map: map, state: () => state };
})();
