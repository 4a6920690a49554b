// The operator console in a real browser: Debian's Chromium, headless, driven by playwright-core
// (never a downloaded browser). A whole mission runs (fls-demo --serve 0: fls-link-sim,
// fls-topside and fls-subsea as real processes on loopback); the test checks that the page
// loads, mosaic tiles with sonar data appear, a click on the map sends GO BACK and the page
// shows it acknowledged and then executed, and that a command the vehicle refuses shows
// rejected with its reason. Screenshots land in --out.
//
//   node console_test.cjs --bin BUILD/bin --modules topside/console/node_modules --out DIR
'use strict';

const { spawn } = require('child_process');
const fs = require('fs');
const path = require('path');
const { options, check, waitFor, paintedPixels, failures } = require('./support.cjs');
const { bin, out, chromiumPath, chromium } = options('/tmp/fls-browser-');

function startDemo(dir) {
  fs.rmSync(dir, { recursive: true, force: true });
  fs.mkdirSync(dir, { recursive: true });
  // The default MCM mission (a lawnmower survey of 2,210 pings) at 20x; the scripted operator
  // sends no GO BACK of its own (--no-go-back), the page does.
  const demo = spawn(path.join(bin, 'fls-demo'),
    ['--out', dir, '--warp', '20', '--no-go-back', '--serve', '0'],
    { stdio: ['ignore', 'pipe', 'pipe'], detached: true });
  // Whatever happens, the mission's processes (fls-demo's group) do not outlive the test.
  process.on('exit', () => { try { process.kill(-demo.pid, 'SIGKILL'); } catch (e) { /* gone */ } });
  let text = '';
  const url = new Promise((resolve, reject) => {
    demo.stdout.on('data', (d) => {
      text += d;
      // The login URL (it sets the console's cookie, then goes on to the page) and the page's.
      const login = /console_login_url=(\S+)/.exec(text);
      const m = /console_url=(\S+)/.exec(text);
      if (login && m) resolve({ login: login[1], page: m[1] });
    });
    demo.on('exit', (code) => reject(new Error('fls-demo exited with ' + code + ' before serving: ' + text)));
    setTimeout(() => reject(new Error('no console_url within 30 s: ' + text)), 30000);
  });
  demo.stderr.on('data', (d) => process.stderr.write(d));
  return { demo, url, output: () => text };
}

async function main() {
  const dir = path.join(out, 'mission');
  const { demo, url, output } = startDemo(dir);
  const { login, page: base } = await url;
  console.log('console at ' + base);
  const browser = await chromium.launch({
    executablePath: chromiumPath,
    args: ['--no-sandbox', '--disable-gpu', '--disable-dev-shm-usage'],
  });
  try {
    const page = await browser.newPage({ viewport: { width: 1400, height: 860 } });
    const errors = [];
    page.on('pageerror', (e) => errors.push(String(e)));
    page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
    page.on('response', (r) => { if (r.status() >= 400) errors.push('HTTP ' + r.status() + ' ' + r.url()); });
    // Without the secret the console answers nothing but how to log in.
    const refused = await page.request.get(base + 'api/state');
    check(refused.status() === 401, 'without logging in /api/state is refused (' + refused.status() + ')');
    await page.goto(login);
    check(page.url() === base, 'the login URL goes on to the page (' + page.url() + ')');
    await page.waitForSelector('#socket-state.good', { timeout: 15000 });
    check(true, 'the page loads and its WebSocket is live');

    // Mosaic tiles appear, and they hold sonar data (non-transparent pixels).
    await page.waitForFunction(() => {
      const s = window.flsConsole.state();
      return s && s.mosaic && s.mosaic.partials >= 2;
    }, null, { timeout: 60000 });
    const painted = await waitFor(() => paintedPixels(page), 'tiles with sonar data', 30000);
    check(painted > 1000, 'mosaic tiles appear with sonar data (' + painted + ' pixels)');
    const det = await page.textContent('#detection-count');
    check(Number(det) >= 0, 'the detection count shows (' + det + ')');
    await page.screenshot({ path: path.join(out, 'console-mosaic.png') });

    // GO BACK: the tool, a click on the mosaic, Send.
    const target = await page.evaluate(() => {
      const s = window.flsConsole.state();
      const b = s.mosaic.bounds;
      const v = s.vehicle.xy;
      // A point on the surveyed area, 20 m behind the vehicle.
      const x = Math.max(b.x0 + 5, Math.min(b.x1 - 5, v[0]));
      const y = Math.max(b.y0 + 5, Math.min(b.y1 - 5, v[1] - 20));
      // The operator brings the point into view, then clicks it.
      window.flsConsole.map.setView([y, x], 1, { animate: false });
      const p = window.flsConsole.map.latLngToContainerPoint([y, x]);
      return { x: p.x, y: p.y, map_x: x, map_y: y };
    });
    await page.click('#mode-goback');
    const box = await page.locator('#map').boundingBox();
    await page.mouse.click(box.x + target.x, box.y + target.y);
    await page.waitForSelector('#pending:not([hidden])', { timeout: 5000 });
    console.log('clicked map x ' + target.map_x.toFixed(1) + ' m, y ' + target.map_y.toFixed(1) + ' m');
    await page.click('#pending-send');
    const row = page.locator('#commands li[data-kind="go_back"]');
    await row.first().waitFor({ timeout: 10000 });
    await waitFor(async () => ['accepted', 'executed'].includes(await row.first().getAttribute('data-state')),
      'GO BACK acknowledged', 60000);
    check(true, 'GO BACK from a click shows acknowledged (' + (await row.first().innerText()).replace(/\n/g, ' | ') + ')');
    await page.screenshot({ path: path.join(out, 'console-goback-acked.png') });

    // A command the vehicle must refuse: a tilt beyond the sonar's limits.
    await page.fill('#tilt-deg', '75');
    await page.click('#send-tilt');
    const tilt = page.locator('#commands li[data-kind="set_tilt"]').first();
    await waitFor(async () => (await tilt.count()) > 0 && (await tilt.getAttribute('data-state')) === 'rejected',
      'the tilt rejected', 60000);
    const reason = await tilt.locator('.reason').innerText();
    check(/tilt/.test(reason), 'an out-of-limits tilt shows rejected with its reason ("' + reason + '")');

    await waitFor(async () => (await row.first().getAttribute('data-state')) === 'executed',
      'GO BACK executed', 180000);
    check(true, 'GO BACK shows executed');
    await page.screenshot({ path: path.join(out, 'console-goback-executed.png') });
    // The mission ends once the link has carried its last partials (at 5,400 bps, a minute or
    // more after the vehicle's last ping, longer when the second look made the survey longer);
    // fls-demo keeps the console up until it is told to stop.
    await waitFor(() => /mission (complete|finished)/.test(output()), 'the mission to end', 420000);
    await page.evaluate(() => {
      const b = window.flsConsole.state().mosaic.bounds;
      window.flsConsole.map.fitBounds([[b.y0, b.x0], [b.y1, b.x1]], { animate: false });
    });
    await page.waitForTimeout(2500);  // The last state and its tiles.
    await page.screenshot({ path: path.join(out, 'console-mission-end.png') });
    check(errors.length === 0, 'no errors in the page' + (errors.length ? ': ' + errors.join('; ') : ''));
  } finally {
    await browser.close();
  }
  demo.kill('SIGINT');
  const code = await new Promise((r) => demo.on('exit', r));
  const report = JSON.parse(fs.readFileSync(path.join(dir, 'report.json'), 'utf8'));
  check(code === 0, 'fls-demo exits 0 after SIGINT (' + code + ')');
  check(report.go_back_executed === true, 'report.json: go_back_executed (the page\'s GO BACK)');
  if (failures()) {
    console.log(failures() + ' check(s) failed');
    process.exit(1);
  }
  console.log('all checks passed; screenshots in ' + out);
}

// The end of each daemon's log, so that a failure says where the mission stood.
function logTails() {
  const logs = path.join(out, 'mission', 'logs');
  let text = '';
  for (const name of ['fls-subsea.log', 'fls-topside.log', 'fls-link-sim.log']) {
    try {
      const lines = fs.readFileSync(path.join(logs, name), 'utf8').trimEnd().split('\n');
      text += '--- ' + name + ' (last 15 of ' + lines.length + ' lines)\n' +
              lines.slice(-15).join('\n') + '\n';
    } catch (e) { /* not written yet */ }
  }
  return text;
}

main().catch((e) => {
  console.error('FAIL ' + (e && e.stack ? e.stack : e));
  console.error(logTails());
  process.exit(1);
});
