// Drives goniod's dashboard in headless Chromium (puppeteer-core, the system's chromium) for
// dashboard_test.cpp, which serves goniod and checks what this reports:
//   node dashboard_test.cjs URL TOKEN SCAN VIEWS OUT_DIR [SPKI]
// SPKI: over https, the base64 SHA-256 of the server key's SubjectPublicKeyInfo, the one key
// Chromium is to trust.
// Pastes the token, clicks the scan's start button, and waits (on DOM conditions, each bounded)
// until the page shows one committed view: screenshots OUT_DIR/first.png (the surface picture)
// and prints "held {json}". The test then lets the scan go on; once the page shows all VIEWS
// views and the scan completed: OUT_DIR/last.png, OUT_DIR/page.png, and "done {json}".
// Any failure: a message on stderr and exit status 1.
'use strict';

const path = require('path');
const puppeteer = require('puppeteer-core');

const [url, token, scan, views, out, spki] = process.argv.slice(2);
const total = Number(views);
const WAIT_MS = 60000;

// What the page shows of its scan, as the test checks it.
async function shown(page) {
  return page.evaluate(() => {
    const count = document.getElementById('view-count');
    return {
      views: Number(count.dataset.views),
      view_count_text: count.textContent,
      surface_index: Number(document.getElementById('surface').dataset.index),
      full_rank: document.getElementById('surface').dataset.fullRank || '',
      state: document.getElementById('scan-state').textContent,
      eta: document.getElementById('eta').textContent,
      frame: document.getElementById('frame').getAttribute('src'),
      frame_loaded: document.getElementById('frame').naturalWidth,
      // the frame as drawn for display: the fraction of its pixels that are not near black
      frame_lit: (() => {
        const cv = document.getElementById('frame-view');
        const px = cv.getContext('2d').getImageData(0, 0, cv.width, cv.height).data;
        let lit = 0;
        for (let i = 0; i < px.length; i += 4) if (Math.max(px[i], px[i + 1], px[i + 2]) > 32) ++lit;
        return lit / (px.length / 4);
      })(),
      rig: document.getElementById('rig-axes').textContent,
      message: document.getElementById('message').textContent,
      scan_rows: document.querySelectorAll('#scans tbody tr').length,
      protocol: location.protocol,
      audit: [...document.querySelectorAll('#audit li')].map((li) => li.textContent),
      fit: (() => {
        const s = document.getElementById('fit-summary');
        return {
          summary: s.textContent,
          counts: { texels: Number(s.dataset.texels), own: Number(s.dataset.own || 0),
            through: Number(s.dataset.through || 0), none: Number(s.dataset.none || 0) },
          clusters: [...document.querySelectorAll('#fit-clusters tbody tr')].map((tr) =>
            [...tr.children].map((td) => td.textContent)),
          mask: document.getElementById('fit-mask').getAttribute('src'),
          mask_width: document.getElementById('fit-mask').naturalWidth,
          diffuse_width: document.getElementById('fit-diffuse').naturalWidth,
        };
      })(),
    };
  });
}

async function main() {
  const browser = await puppeteer.launch({
    executablePath: process.env.GONIO_CHROMIUM || '/usr/bin/chromium',
    headless: true,
    args: ['--no-sandbox', '--disable-gpu', '--window-size=1400,1800',
      ...(spki ? [`--ignore-certificate-errors-spki-list=${spki}`] : [])],
    defaultViewport: { width: 1400, height: 1800 },
  });
  try {
    const page = await browser.newPage();
    const errors = [];
    page.on('pageerror', (e) => errors.push(String(e)));
    page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
    await page.goto(url, { waitUntil: 'domcontentloaded', timeout: WAIT_MS });
    await page.waitForSelector('body[data-ready="true"]', { timeout: WAIT_MS });
    await page.type('#token', token);
    const start = `#scans tr[data-scan="${scan}"] button[data-action="start"]:not([disabled])`;
    await page.waitForSelector(start, { timeout: WAIT_MS });
    const before = await shown(page);
    await page.click(start);

    // The test holds the scan once view 2 is committed: the page shows view 1 and its picture.
    await page.waitForFunction(
      (scan) => document.getElementById('view-count').dataset.views === '1' &&
                document.getElementById('surface').dataset.index !== '-1' &&
                document.getElementById('frame-view').dataset.src === `/v1/scans/${scan}/views/0/frame.png`,
      { timeout: WAIT_MS }, scan);
    // The audit shows the click's start once its outcome is written (after the events it caused).
    await page.waitForFunction(
      () => [...document.querySelectorAll('#audit li')].some((li) => li.textContent.includes('/start') &&
                                                                     li.textContent.includes('→ ok')),
      { timeout: WAIT_MS });
    const surface = await page.$('#surface');
    await surface.screenshot({ path: path.join(out, 'first.png') });
    const first = await shown(page);
    process.stdout.write('held ' + JSON.stringify({ before, first }) + '\n');

    await page.waitForFunction(
      (n, scan) => document.getElementById('view-count').dataset.views === String(n) &&
             document.getElementById('surface').dataset.index === String(n - 1) &&
             document.getElementById('scan-state').textContent.startsWith('completed') &&
             document.getElementById('frame-view').dataset.src === `/v1/scans/${scan}/views/${n - 1}/frame.png` &&
             document.getElementById('fit-summary').textContent.includes(` ${n} views `) &&
             document.getElementById('fit-mask').complete && document.getElementById('fit-mask').naturalWidth > 0 &&
             document.getElementById('fit-diffuse').complete && document.getElementById('fit-diffuse').naturalWidth > 0,
      { timeout: WAIT_MS }, total, scan);
    await surface.screenshot({ path: path.join(out, 'last.png') });
    await page.screenshot({ path: path.join(out, 'page.png'), fullPage: true });
    const last = await shown(page);
    process.stdout.write('done ' + JSON.stringify({ last, errors }) + '\n');
  } finally {
    await browser.close();
  }
}

main().catch((e) => {
  process.stderr.write(`dashboard_test.cjs: ${e.stack || e}\n`);
  process.exit(1);
});
