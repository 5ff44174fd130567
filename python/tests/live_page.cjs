// Drives the live page in headless Chromium (Debian's, no browser download) through
// playwright-core: waits for the stream, samples what the page shows, clicks Recentre,
// writes a screenshot. Prints one JSON object on stdout.
// Usage: node live_page.cjs URL SCREENSHOT  (PLAYWRIGHT_CORE = path of playwright-core)
const { chromium } = require(process.env.PLAYWRIGHT_CORE);

(async () => {
  const [url, screenshot] = process.argv.slice(2);
  const browser = await chromium.launch({
    executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync'],
  });
  const result = { snapshots: [], errors: [] };
  try {
    const page = await browser.newPage({ viewport: { width: 1100, height: 640 } });
    page.on('pageerror', (e) => result.errors.push(String(e)));
    page.on('console', (m) => { if (m.type() === 'error') result.errors.push(m.text()); });
    await page.goto(url, { timeout: 15000 });
    await page.waitForFunction(() => window.otolithView && window.otolithView.messages > 20, null, { timeout: 15000 });
    const snapshot = () => page.evaluate(() => ({
      t_s: window.otolithView.last.t_s, shown: window.otolithView.shown,
      connected: window.otolithView.connected, messages: window.otolithView.messages,
      rendered: window.otolithView.rendered,
    }));
    for (let i = 0; i < 4; i++) {
      result.snapshots.push(await snapshot());
      await page.waitForTimeout(700);
    }
    await page.click('#recentre');
    await page.waitForTimeout(150);
    result.after_recentre = await snapshot();
    await page.waitForTimeout(400);
    await page.screenshot({ path: screenshot });
    result.final = await snapshot();
  } finally {
    await browser.close();
  }
  process.stdout.write(JSON.stringify(result));
})().catch((e) => { process.stderr.write(String(e && e.stack || e)); process.exit(1); });
