// What the browser tests share: their flags, checks that count failures, waiting, and the
// count of painted pixels in the map's loaded tiles.
'use strict';

const fs = require('fs');
const path = require('path');

function arg(name, fallback) {
  const i = process.argv.indexOf('--' + name);
  return i > 0 ? process.argv[i + 1] : fallback;
}

// --bin, --modules (playwright-core's node_modules), --out (a temp folder by default),
// --chromium; and playwright's chromium.
function options(tmpPrefix) {
  const modules = arg('modules');
  return {
    bin: arg('bin'),
    out: arg('out', fs.mkdtempSync(tmpPrefix)),
    chromiumPath: arg('chromium', '/usr/bin/chromium'),
    chromium: require(path.join(modules, 'playwright-core')).chromium,
  };
}

let failures = 0;
function check(ok, what) {
  console.log((ok ? 'ok   ' : 'FAIL ') + what);
  if (!ok) failures++;
}

async function waitFor(fn, what, timeoutMs) {
  const end = Date.now() + timeoutMs;
  for (;;) {
    const v = await fn();
    if (v) return v;
    if (Date.now() > end) throw new Error('timed out waiting for ' + what);
    await new Promise((r) => setTimeout(r, 250));
  }
}

// Non-transparent pixels of the loaded map tiles (whose URL contains `urlPart`, if given).
function paintedPixels(page, urlPart) {
  return page.evaluate((urlPart) => {
    let count = 0;
    for (const img of document.querySelectorAll('img.leaflet-tile-loaded')) {
      if (urlPart && !img.src.includes(urlPart)) continue;
      const c = document.createElement('canvas');
      c.width = img.naturalWidth;
      c.height = img.naturalHeight;
      const g = c.getContext('2d');
      g.drawImage(img, 0, 0);
      const px = g.getImageData(0, 0, c.width, c.height).data;
      for (let i = 3; i < px.length; i += 4) if (px[i] > 0) count++;
    }
    return count;
  }, urlPart || '');
}

module.exports = { arg, options, check, waitFor, paintedPixels, failures: () => failures };
