// Drives Debian's chromium (headless, background networking off) at the web viewer that
// `cpe-viewer demo --web` / `cpe-viewer log --web` serves, and reports what it saw as JSON on
// stdout. tests/tests/browser.rs runs it and makes the assertions; this script only fails on its
// own when the page never comes up.
//
//   node check.mjs --url http://127.0.0.1:9090/ --screenshot out.png [--timeout-s 240]
//                  [--chromium /usr/bin/chromium] [--live-s 3] [--baseline-mbed-s S]
//                  [--until-mbed-s S] [--viewport 1600x1000] [--wait-viewport 960x600]
//
// What it records:
// - every request the page makes, at the network layer (page.route): those to loopback go on,
//   every other one is aborted and listed in `external` (they never reach a DNS server: chromium
//   also runs with a host resolver that resolves only loopback);
// - the Content-Security-Policy violations the page reports (`securitypolicyviolation` events
//   and chromium's "Refused to connect" console errors): requests the browser refused before
//   they reached the network layer, listed in `csp_blocked`;
// - the viewer's own state (the WebHandle that rerun's index.html creates and starts):
//   the active recording and the range of its `mbed_time` timeline, polled until it grows
//   (live data is arriving) and then until it reaches --baseline-mbed-s and --until-mbed-s;
// - pixel statistics of the contact plot's region (and of a torque plot's) in a screenshot at
//   --baseline-mbed-s (before the first contact: the baseline; `baseline_shot_mbed_s` is the
//   viewer's range just after it, which bounds what it shows) and in two at --until-mbed-s
//   (in contact), the last of which is saved.

import { inflateSync } from "node:zlib";
import { chromium } from "playwright-core";

function parseArgs(argv) {
  const out = {
    timeoutS: 240,
    chromium: "/usr/bin/chromium",
    liveS: 3,
    baselineMbedS: 0,
    untilMbedS: 0,
    viewport: "1600x1000",
    waitViewport: "960x600",
  };
  for (let i = 2; i < argv.length; i += 2) {
    const [k, v] = [argv[i], argv[i + 1]];
    if (v === undefined) throw new Error(`${k} needs a value`);
    if (k === "--url") out.url = v;
    else if (k === "--screenshot") out.screenshot = v;
    else if (k === "--timeout-s") out.timeoutS = Number(v);
    else if (k === "--chromium") out.chromium = v;
    else if (k === "--live-s") out.liveS = Number(v);
    else if (k === "--until-mbed-s") out.untilMbedS = Number(v);
    else if (k === "--baseline-mbed-s") out.baselineMbedS = Number(v);
    else if (k === "--viewport") out.viewport = v;
    else if (k === "--wait-viewport") out.waitViewport = v;
    else throw new Error(`unknown flag ${k}`);
  }
  if (!out.url || !out.screenshot) throw new Error("--url and --screenshot are required");
  return out;
}

const isLoopback = (host) =>
  host === "localhost" || host === "[::1]" || host === "::1" || /^127\.\d+\.\d+\.\d+$/.test(host);

// Minimal PNG decoder (8-bit RGB/RGBA, not interlaced: what chromium writes).
function decodePng(buf) {
  const sig = "89504e470d0a1a0a";
  if (buf.subarray(0, 8).toString("hex") !== sig) throw new Error("not a PNG");
  let pos = 8;
  let width, height, colorType;
  const idat = [];
  while (pos < buf.length) {
    const len = buf.readUInt32BE(pos);
    const type = buf.subarray(pos + 4, pos + 8).toString("ascii");
    const data = buf.subarray(pos + 8, pos + 8 + len);
    if (type === "IHDR") {
      width = data.readUInt32BE(0);
      height = data.readUInt32BE(4);
      const depth = data[8];
      colorType = data[9];
      if (depth !== 8 || (colorType !== 2 && colorType !== 6) || data[12] !== 0)
        throw new Error(`unsupported PNG (depth ${depth}, color type ${colorType})`);
    } else if (type === "IDAT") idat.push(data);
    else if (type === "IEND") break;
    pos += 12 + len;
  }
  const bpp = colorType === 6 ? 4 : 3;
  const raw = inflateSync(Buffer.concat(idat));
  const stride = width * bpp;
  const px = Buffer.alloc(height * stride);
  for (let y = 0; y < height; y++) {
    const filter = raw[y * (stride + 1)];
    const line = raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1));
    for (let x = 0; x < stride; x++) {
      const a = x >= bpp ? px[y * stride + x - bpp] : 0;
      const b = y > 0 ? px[(y - 1) * stride + x] : 0;
      const c = x >= bpp && y > 0 ? px[(y - 1) * stride + x - bpp] : 0;
      let v = line[x];
      if (filter === 1) v += a;
      else if (filter === 2) v += b;
      else if (filter === 3) v += (a + b) >> 1;
      else if (filter === 4) {
        const p = a + b - c;
        const pa = Math.abs(p - a), pb = Math.abs(p - b), pc = Math.abs(p - c);
        v += pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
      }
      px[y * stride + x] = v & 0xff;
    }
  }
  return { width, height, bpp, px };
}

// Statistics of a region given as fractions of the image: how many pixels are "colored" (a
// plotted series: saturated, not the viewer's grays) and how many distinct hues they have.
function regionStats(img, [fx0, fy0, fx1, fy1]) {
  const x0 = Math.floor(fx0 * img.width), x1 = Math.floor(fx1 * img.width);
  const y0 = Math.floor(fy0 * img.height), y1 = Math.floor(fy1 * img.height);
  let n = 0, colored = 0;
  const hues = new Set();
  for (let y = y0; y < y1; y++) {
    for (let x = x0; x < x1; x++) {
      const i = (y * img.width + x) * img.bpp;
      const [r, g, b] = [img.px[i], img.px[i + 1], img.px[i + 2]];
      const max = Math.max(r, g, b), min = Math.min(r, g, b);
      n++;
      if (max > 80 && max - min > 60) {
        colored++;
        let h;
        if (max === r) h = ((g - b) / (max - min) + 6) % 6;
        else if (max === g) h = (b - r) / (max - min) + 2;
        else h = (r - g) / (max - min) + 4;
        hues.add(Math.floor(h * 2)); // 12 hue bins
      }
    }
  }
  return { box_px: [x0, y0, x1, y1], pixels: n, colored, colored_fraction: colored / n, hue_bins: hues.size };
}

function regionDiff(a, b, [fx0, fy0, fx1, fy1]) {
  const x0 = Math.floor(fx0 * a.width), x1 = Math.floor(fx1 * a.width);
  const y0 = Math.floor(fy0 * a.height), y1 = Math.floor(fy1 * a.height);
  let changed = 0;
  for (let y = y0; y < y1; y++)
    for (let x = x0; x < x1; x++) {
      const i = (y * a.width + x) * a.bpp;
      const d = Math.abs(a.px[i] - b.px[i]) + Math.abs(a.px[i + 1] - b.px[i + 1]) + Math.abs(a.px[i + 2] - b.px[i + 2]);
      if (d > 30) changed++;
    }
  return changed / ((x1 - x0) * (y1 - y0));
}

// The regions, as fractions of the full viewport (1600×1000), in the cpe layout of one robot
// (viewer-config/src/layout.rs) with rerun's side panels hidden and its time panel collapsed
// (see below): the left column (1.2/2.2 of the width) holds four equal time series views
// (torque L, torque R, contact position, force) between the top bar (≈ 3 %) and the time bar
// (≈ 3.5 %). Each region is the right part of a view's drawing area: the legend (whose colored
// dots would count) and the axis labels sit at the view's left and bottom.
const CONTACT_REGION = [0.12, 0.53, 0.53, 0.7];
// The left wheel's torque view: its series are drawn from the first sample on.
const TORQUE_REGION = [0.12, 0.06, 0.53, 0.23];

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

async function main() {
  const args = parseArgs(process.argv);
  const started = Date.now();
  const elapsed = () => (Date.now() - started) / 1000;
  const report = {
    url: args.url,
    final_url: null,
    app_started_s: null,
    live: null,
    external: [],
    csp_blocked: [],
    request_failed: [],
    websockets: [],
    console_errors: [],
    page_errors: [],
    panicked: null,
    contact: null,
    contact_change: null,
    torque: null,
    screenshot: args.screenshot,
    loopback_requests: 0,
    error: null,
  };

  const [waitW, waitH] = args.waitViewport.split("x").map(Number);
  const browser = await chromium.launch({
    executablePath: args.chromium,
    headless: true,
    args: [
      // No traffic of chromium's own.
      "--disable-background-networking",
      "--disable-component-update",
      "--disable-sync",
      "--disable-default-apps",
      "--disable-domain-reliability",
      "--disable-client-side-phishing-detection",
      "--disable-breakpad",
      "--disable-crash-reporter",
      "--metrics-recording-only",
      "--no-first-run",
      "--no-default-browser-check",
      "--no-pings",
      "--safebrowsing-disable-auto-update",
      "--disable-features=OptimizationHints,Translate,MediaRouter,DialMediaRouteProvider,AutofillServerCommunication,CertificateTransparencyComponentUpdater,NetworkTimeServiceQuerying,InterestFeedContentSuggestions",
      // Names other than loopback resolve to nothing, whoever asks.
      "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE localhost, EXCLUDE 127.0.0.1",
      // WebGL in software (there is no GPU in CI).
      "--use-angle=swiftshader",
      "--enable-unsafe-swiftshader",
      "--ignore-gpu-blocklist",
    ],
  });
  let exitCode = 0;
  let page = null;
  try {
    const context = await browser.newContext({
      viewport: { width: waitW, height: waitH },
      colorScheme: "dark",
      serviceWorkers: "block",
    });
    await context.route("**/*", (route) => {
      const u = new URL(route.request().url());
      if (u.protocol === "data:" || u.protocol === "blob:" || isLoopback(u.hostname)) {
        report.loopback_requests++;
        return route.continue();
      }
      report.external.push({ url: u.href, host: u.hostname, at_s: elapsed() });
      return route.abort("blockedbyclient");
    });
    await context.addInitScript(() => {
      window.__csp = [];
      window.addEventListener(
        "securitypolicyviolation",
        (e) => window.__csp.push({ blocked: e.blockedURI, directive: e.violatedDirective }),
        true,
      );
    });
    page = await context.newPage();
    page.on("requestfailed", (r) => {
      const u = new URL(r.url());
      if (!isLoopback(u.hostname)) return; // already in `external`
      report.request_failed.push({ url: r.url(), error: r.failure()?.errorText ?? null });
    });
    page.on("websocket", (ws) => report.websockets.push(ws.url()));
    page.on("pageerror", (e) => report.page_errors.push(String(e)));
    page.on("console", (m) => {
      if (m.type() !== "error") return;
      const text = m.text();
      report.console_errors.push(text.slice(0, 400));
      // chromium: "Connecting to 'URL' violates the following Content Security Policy …".
      const refused = text.match(/^(?:Connecting to|Loading the \w+) '([^']+)' violates/);
      if (refused) report.csp_blocked.push({ blocked: refused[1], via: "console" });
    });

    await page.goto(args.url, { waitUntil: "domcontentloaded", timeout: args.timeoutS * 1000 });
    report.final_url = page.url();

    // rerun's index creates a `wasm_bindgen.WebHandle` once the Wasm is compiled (long after
    // this point: it is 40 MB) and calls its `start`; keep a reference to it to read the
    // viewer's state.
    const patched = await page.evaluate(() => {
      if (typeof wasm_bindgen === "undefined" || !wasm_bindgen.WebHandle) return false;
      const start = wasm_bindgen.WebHandle.prototype.start;
      wasm_bindgen.WebHandle.prototype.start = function (canvas) {
        window.__cpe_handle = this;
        return start.call(this, canvas);
      };
      return true;
    });
    if (!patched) throw new Error("re_viewer.js did not define wasm_bindgen.WebHandle");

    const deadline = started + args.timeoutS * 1000;
    for (;;) {
      const state = await page.evaluate(() => ({
        started: typeof window.__cpe_handle !== "undefined",
        text: document.getElementById("center_text")?.innerText ?? "",
      }));
      if (state.started) break;
      if (/error occurred|crashed|too old/i.test(state.text))
        throw new Error(`the viewer did not start: ${state.text.trim().slice(0, 300)}`);
      if (Date.now() > deadline) throw new Error(`the viewer did not start in ${args.timeoutS} s`);
      await sleep(500);
    }
    report.app_started_s = elapsed();

    // rerun's own side panels hidden and its time panel collapsed: the plots then fill the page
    // in the blueprint's proportions alone, whatever the page's size (the regions below rely on
    // it), and the smaller UI draws faster in software. Set again before every screenshot: a
    // blueprint that arrives later (a slow machine) brings its own panel states, and once the
    // screenshot showed all of rerun's panels, so that the contact region fell on another plot.
    const hidePanels = async () => {
      for (;;) {
        const err = await page.evaluate(() => {
          try {
            const h = window.__cpe_handle;
            h.override_panel_state("blueprint", "hidden");
            h.override_panel_state("selection", "hidden");
            h.override_panel_state("time", "collapsed");
            return null;
          } catch (e) {
            return String(e);
          }
        });
        if (err === null) return;
        if (Date.now() > deadline) throw new Error(`cannot set the viewer's panels: ${err}`);
        await sleep(500);
      }
    };
    await hidePanels();

    // The viewer's `mbed_time` range, polled until it reaches `untilS` (MBED seconds). The
    // first call also checks that the data is live: the range grows between two looks at least
    // `liveS` apart.
    let first = null;
    let lastProgress = 0;
    // The viewer's state: a panic, or the active recording and its `mbed_time` range (ns).
    const viewerState = () =>
      page.evaluate(() => {
        const h = window.__cpe_handle;
        if (h.has_panicked()) return { panicked: h.panic_message() };
        const rec = h.get_active_recording_id();
        if (!rec) return { rec: null };
        const range = h.get_timeline_time_range(rec, "mbed_time");
        return { rec, range: range ? { min: Number(range.min), max: Number(range.max) } : null };
      });
    const waitMbed = async (untilS) => {
      for (;;) {
        const st = await viewerState();
        if (st.panicked) {
          report.panicked = st.panicked;
          throw new Error(`the viewer panicked: ${st.panicked}`);
        }
        if (st.range && Number.isFinite(st.range.max)) {
          if (Date.now() - lastProgress > 10000) {
            lastProgress = Date.now();
            const have = (st.range.max / 1e9).toFixed(2);
            process.stderr.write(`check.mjs: ${elapsed().toFixed(0)} s: the viewer has mbed_time up to ${have} s\n`);
          }
          if (!first) first = { ...st, at_s: elapsed() };
          else if (!report.live && st.range.max > first.range.max && elapsed() - first.at_s >= args.liveS)
            report.live = { recording: st.rec, first: first.range, later: st.range, seconds_apart: elapsed() - first.at_s };
          if (report.live && st.range.max >= untilS * 1e9) return st.range.max / 1e9;
        }
        if (Date.now() > deadline) {
          report.live ??= { recording: st.rec ?? null, first: first?.range ?? null, later: st.range ?? null, growing: false };
          throw new Error(`the viewer's mbed_time did not grow to ${untilS} s within ${args.timeoutS} s`);
        }
        await sleep(500);
      }
    };
    // The software-rendered viewer takes in data faster in a small window: it waits in one and
    // is enlarged for the screenshots (the regions above are fractions of the full one).
    const [fullW, fullH] = args.viewport.split("x").map(Number);
    const shoot = async (path) => {
      await hidePanels();
      await page.setViewportSize({ width: fullW, height: fullH });
      await sleep(2500); // a few frames at the new size
      const a = decodePng(await page.screenshot());
      await sleep(2000);
      const b = decodePng(await page.screenshot(path ? { path } : {}));
      await page.setViewportSize({ width: waitW, height: waitH });
      return { a, b };
    };

    // Before the first contact: the contact plot's region is the baseline (no series yet), the
    // torque plots already have theirs.
    if (args.baselineMbedS > 0) {
      report.baseline_mbed_s = await waitMbed(args.baselineMbedS);
      // Kept beside the final screenshot, for a look when the pixel checks fail.
      const { b } = await shoot(args.screenshot.replace(/(\.png)?$/, "-baseline.png"));
      report.contact_baseline = regionStats(b, CONTACT_REGION);
      report.torque_baseline = regionStats(b, TORQUE_REGION);
      // Live data kept coming while the shots were taken: the viewer's range just after them
      // bounds what the baseline shows (the test checks that it is still before the contact).
      const after = await viewerState();
      report.baseline_shot_mbed_s = after.range ? after.range.max / 1e9 : null;
    }
    // In contact: the contact plot has series in it, and it moves between two shots.
    report.shot_mbed_s = await waitMbed(args.untilMbedS);
    const { a: shotA, b: shotB } = await shoot(args.screenshot);
    report.contact = regionStats(shotB, CONTACT_REGION);
    report.torque = regionStats(shotB, TORQUE_REGION);
    report.contact_change = regionDiff(shotA, shotB, CONTACT_REGION);
    report.screenshot_size = [shotB.width, shotB.height];
  } catch (e) {
    report.error = String(e?.stack ?? e);
    exitCode = 1;
    if (page) {
      await page.screenshot({ path: args.screenshot }).catch(() => {});
      report.center_text = await page
        .evaluate(() => document.getElementById("center_text")?.innerText ?? null)
        .catch(() => null);
    }
  } finally {
    if (page) {
      const csp = await page.evaluate(() => window.__csp ?? []).catch(() => []);
      for (const v of csp) report.csp_blocked.push({ ...v, via: "event" });
    }
    await browser.close();
  }
  report.csp_blocked_hosts = [
    ...new Set(
      report.csp_blocked.map((v) => {
        try {
          return new URL(v.blocked).hostname;
        } catch {
          return v.blocked;
        }
      }),
    ),
  ].sort();
  report.external_hosts = [...new Set(report.external.map((r) => r.host))].sort();
  report.seconds = elapsed();
  process.stdout.write(JSON.stringify(report, null, 2) + "\n");
  process.exit(exitCode);
}

main().catch((e) => {
  process.stderr.write(String(e?.stack ?? e) + "\n");
  process.exit(2);
});
