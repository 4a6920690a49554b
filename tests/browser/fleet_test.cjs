// The console of a fleet station in a real browser (Debian's Chromium, headless, driven by
// playwright-core). One fls-topside serves two vehicles, each a real fls-subsea behind its own
// fls-link-sim and key. The test checks that the page lists both vehicles, shows the first
// one's mosaic, switches to the second (its own mosaic and tiles), sends that vehicle a command
// that it executes while the other gets none; then, with the mission over, that 20 pages at
// once (ten per vehicle) all go live, each showing its own vehicle with tiles. Screenshots land
// in --out.
//
//   node fleet_test.cjs --bin BUILD/bin --modules topside/console/node_modules --out DIR
'use strict';

const { spawn, execFileSync } = require('child_process');
const fs = require('fs');
const net = require('net');
const path = require('path');

const { options, check, waitFor, paintedPixels, failures } = require('./support.cjs');
const { bin, out, chromiumPath, chromium } = options('/tmp/fls-fleet-browser-');
const WARP = 10;

function freePort() {
  return new Promise((resolve, reject) => {
    const s = net.createServer();
    s.once('error', reject);
    s.listen(0, '127.0.0.1', () => {
      const p = s.address().port;
      s.close(() => resolve(p));
    });
  });
}

const children = [];
process.on('exit', () => {
  for (const c of children) { try { c.kill('SIGKILL'); } catch (e) { /* gone */ } }
});
function start(name, args, logs) {
  const err = fs.openSync(path.join(logs, name + '.log'), 'w');
  const o = fs.openSync(path.join(logs, name + '.out'), 'w');
  const c = spawn(path.join(bin, args[0]), args.slice(1), { stdio: ['ignore', o, err] });
  c.logName = name;
  children.push(c);
  return c;
}
const readLog = (logs, name, ext) => {
  try { return fs.readFileSync(path.join(logs, name + ext), 'utf8'); } catch (e) { return ''; }
};

async function main() {
  const dir = path.join(out, 'fleet');
  const logs = path.join(dir, 'logs');
  fs.rmSync(dir, { recursive: true, force: true });
  fs.mkdirSync(logs, { recursive: true });
  // Two vehicles: a transect and a circle, so their mosaics lie in different places.
  const vehicles = [
    { name: 'auv-1', scenario: 'transect', seed: 1 },
    { name: 'auv-2', scenario: 'circle', seed: 2 },
  ];
  const topsideArgs = ['fls-topside', '--out', path.join(dir, 'out'), '--serve', '0',
    '--exit-when-complete', '--serve-after-complete', '--warp', String(WARP),
    '--stats-json', path.join(dir, 'topside.json')];
  for (const v of vehicles) {
    v.key = path.join(dir, v.name + '.key');
    execFileSync(path.join(bin, 'fls-key'), ['generate', v.key]);
    v.subseaPort = await freePort();
    v.topsidePort = await freePort();
    topsideArgs.push('--vehicle', v.name + '=127.0.0.1:' + v.topsidePort + ',key=' + v.key);
  }
  const topside = start('topside', topsideArgs, logs);
  // The login URL: it sets the console's cookie and goes on to the page (of the vehicle named
  // by &vehicle=). Each page below has a browser context, so a cookie, of its own.
  const login = await waitFor(() => {
    const m = /console_login_url=(\S+)/.exec(readLog(logs, 'topside', '.out'));
    if (topside.exitCode !== null) throw new Error('fls-topside exited: ' + readLog(logs, 'topside', '.log'));
    return m && m[1];
  }, 'the console url', 30000);
  const base = /console_url=(\S+)/.exec(readLog(logs, 'topside', '.out'))[1];
  console.log('console at ' + base);
  vehicles.forEach((v, i) => {
    v.subsea = start(v.name + '.subsea', ['fls-subsea', '--link', '127.0.0.1:' + v.subseaPort,
      '--vehicle-id', String(i + 1), '--scenario', v.scenario, '--seed', String(v.seed),
      '--frames', '160', '--ping-rate-hz', '2', '--partial-every', '20', '--send-threshold', '0',
      '--cell-m', '0.5', '--warp', String(WARP), '--key-file', v.key,
      '--state-dir', path.join(dir, v.name + '.state')], logs);
  });
  for (const v of vehicles) {
    await waitFor(() => readLog(logs, v.name + '.subsea', '.log').includes('link: authenticated'),
      v.name + ' ready', 120000);
    v.link = start(v.name + '.link', ['fls-link-sim', '--subsea-port', String(v.subseaPort),
      '--topside-port', String(v.topsidePort), '--modem', 'clean-5400', '--warp', String(WARP)], logs);
  }

  const browser = await chromium.launch({
    executablePath: chromiumPath,
    args: ['--no-sandbox', '--disable-gpu', '--disable-dev-shm-usage'],
  });
  try {
    const errors = [];
    const open = async (url) => {
      const page = await browser.newPage({ viewport: { width: 1200, height: 760 } });
      page.on('pageerror', (e) => errors.push(String(e)));
      page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
      page.on('response', (r) => { if (r.status() >= 400) errors.push('HTTP ' + r.status() + ' ' + r.url()); });
      await page.goto(url);
      return page;
    };
    const page = await open(login);
    await page.waitForSelector('#socket-state.good', { timeout: 15000 });
    await page.waitForSelector('#vehicle-select:not([hidden])', { timeout: 15000 });
    const options = await page.$$eval('#vehicle-select option', (os) => os.map((o) => o.value));
    check(options.join(',') === 'auv-1,auv-2', 'the selector lists both vehicles (' + options + ')');
    const state = () => page.evaluate(() => window.flsConsole.state());
    await waitFor(async () => { const s = await state(); return s && s.mosaic && s.mosaic.partials >= 2; },
      "auv-1's mosaic", 120000);
    check((await state()).vehicle_name === 'auv-1', 'the page opens on the first vehicle');
    const painted1 = await waitFor(() => paintedPixels(page, 'vehicle=auv-1&'), "auv-1's tiles", 30000);
    check(painted1 > 1000, "auv-1's tiles show sonar data (" + painted1 + ' pixels)');
    const bounds1 = (await state()).mosaic.bounds;
    await page.screenshot({ path: path.join(out, 'fleet-auv-1.png') });

    // Switch to auv-2: its own mosaic, elsewhere, and its tiles.
    await page.selectOption('#vehicle-select', 'auv-2');
    await waitFor(async () => { const s = await state(); return s.vehicle_name === 'auv-2' && s.mosaic && s.mosaic.partials >= 2; },
      "auv-2's mosaic", 120000);
    const bounds2 = (await state()).mosaic.bounds;
    check(JSON.stringify(bounds1) !== JSON.stringify(bounds2),
      "auv-2's mosaic is its own (bounds " + JSON.stringify(bounds2) + ' against ' + JSON.stringify(bounds1) + ')');
    const painted2 = await waitFor(() => paintedPixels(page, 'vehicle=auv-2&'), "auv-2's tiles", 30000);
    check(painted2 > 1000, "after the switch, auv-2's tiles show sonar data (" + painted2 + ' pixels)');
    check(new URL(page.url()).searchParams.get('vehicle') === 'auv-2', "the page's address names auv-2");

    // A command to auv-2 from the page.
    await page.fill('#range-m', '35');
    await page.click('#send-range');
    const row = page.locator('#commands li[data-kind="set_range"]').first();
    await waitFor(async () => (await row.count()) > 0 && (await row.getAttribute('data-state')) === 'executed',
      "auv-2's set_range executed", 120000);
    check(true, 'set_range sent to auv-2 from the page shows executed');
    await page.screenshot({ path: path.join(out, 'fleet-auv-2.png') });

    // The mission ends (both vehicles complete); then 20 pages at once.
    await waitFor(() => /mission complete; the console stays up/.test(readLog(logs, 'topside', '.log')),
      'the fleet mission to end', 300000);
    const pages = [page];
    await page.selectOption('#vehicle-select', 'auv-1');
    for (let i = 1; i < 20; i++) pages.push(await open(login + '&vehicle=' + vehicles[i % 2].name));
    for (const p of pages) await p.waitForSelector('#socket-state.good', { timeout: 30000 });
    let right = 0, tiled = 0;
    for (let i = 0; i < pages.length; i++) {
      const want = vehicles[i % 2 === 0 ? 0 : 1].name;
      const s = await waitFor(() => pages[i].evaluate((w) => {
        const s = window.flsConsole.state();
        return s && s.vehicle_name === w && s.mosaic ? s : null;
      }, want), 'page ' + (i + 1) + "'s state", 30000);
      if (s.vehicle_name === want) right++;
      if (await waitFor(() => paintedPixels(pages[i], 'vehicle=' + want + '&'), 'page ' + (i + 1) + "'s tiles", 30000)) tiled++;
    }
    check(right === 20, '20 pages live at once, each on its own vehicle (' + right + ')');
    check(tiled === 20, 'each of the 20 pages shows its vehicle\'s tiles (' + tiled + ')');
    await pages[19].screenshot({ path: path.join(out, 'fleet-page-20.png') });
    check(errors.length === 0, 'no errors in the pages' + (errors.length ? ': ' + errors.slice(0, 5).join('; ') : ''));
  } finally {
    await browser.close();
  }
  topside.kill('SIGINT');
  const code = await new Promise((r) => (topside.exitCode !== null ? r(topside.exitCode) : topside.on('exit', r)));
  check(code === 0, 'fls-topside exits 0 after SIGINT (' + code + ')');
  const stats = JSON.parse(fs.readFileSync(path.join(dir, 'topside.json'), 'utf8'));
  const ranges = (name) => stats.vehicles[name].commands.filter((c) => c.kind === 'set_range').map((c) => c.state);
  check(ranges('auv-2').join() === 'executed', "the station's stats: auv-2's set_range executed (" + ranges('auv-2') + ')');
  check(ranges('auv-1').length === 0, 'auv-1 got no command (' + ranges('auv-1') + ')');
  check(stats.mission_complete === true, 'both missions complete');
  for (const v of vehicles) {
    check(fs.existsSync(path.join(dir, 'out', v.name, 'global_mosaic.png')), v.name + "'s exports in out/" + v.name);
  }
  // The vehicles and links stay up after the station: stop them (their handles would keep
  // node running).
  for (const c of children) { if (c.exitCode === null) c.kill('SIGTERM'); }
  if (failures()) {
    console.log(failures() + ' check(s) failed');
    process.exit(1);
  }
  console.log('all checks passed; screenshots in ' + out);
  process.exit(0);
}

main().catch((e) => {
  console.error('FAIL ' + (e && e.stack ? e.stack : e));
  process.exit(1);
});
