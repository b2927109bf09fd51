// Open the Rerun web viewer in headless Debian chromium and take a screenshot.
// usage: node screenshot.mjs URL OUT.png [WAIT_S]
import { chromium } from 'playwright-core';

const [url, out, waitArg] = process.argv.slice(2);
const waitMs = 1000 * Number(waitArg ?? 30);
const browser = await chromium.launch({
  executablePath: '/usr/bin/chromium',
  headless: true,
  args: [
    '--no-sandbox', '--disable-quic', '--no-first-run', '--disable-background-networking',
    '--disable-component-update', '--disable-sync', '--enable-unsafe-swiftshader',
    '--use-angle=swiftshader',
  ],
});
try {
  const page = await browser.newPage({ viewport: { width: 1600, height: 1000 } });
  // The web viewer tries to reach the internet (fonts, telemetry): only loopback is allowed.
  await page.route('**/*', (route) => {
    const host = new URL(route.request().url()).hostname;
    return host === '127.0.0.1' ? route.continue() : route.abort();
  });
  page.on('console', (m) => { if (m.type() === 'error') console.error('[page]', m.text()); });
  await page.goto(url, { waitUntil: 'load', timeout: 60000 });
  await page.waitForTimeout(waitMs);
  await page.screenshot({ path: out });
} finally {
  await browser.close();
}
