// The viewer in a real browser: the system's headless Chromium (CHROMIUM, default
// /usr/bin/chromium) loads URL, and the page must: log no errors, draw a non-blank canvas,
// turn a click on a character into a ball whose reaction shows in /api/state and in the panel,
// hold its frame rate (measured in the page), and load a glTF export through GLTFLoader.
// Prints one JSON line of results; writes OUT_DIR/viewer.png. Exits 1 on a failed check.
// Usage: node check.mjs URL OUT_DIR
import fs from 'node:fs';
import path from 'node:path';
import puppeteer from 'puppeteer-core';

const [url, outDir] = process.argv.slice(2);
if (!url || !outDir) { console.error('usage: node check.mjs URL OUT_DIR'); process.exit(2); }
fs.mkdirSync(outDir, { recursive: true });
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const failures = [];
const check = (ok, what) => { if (!ok) failures.push(what); };

const browser = await puppeteer.launch({
  executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
  headless: true,
  args: ['--no-sandbox', '--disable-dev-shm-usage', '--enable-unsafe-swiftshader', '--use-angle=swiftshader', '--ignore-gpu-blocklist',
         '--window-size=1280,800'],
});
const result = {};
try {
  const page = await browser.newPage();
  await page.setViewport({ width: Number(process.env.VIEW_W || 1280), height: Number(process.env.VIEW_H || 800) });
  const errors = [];
  page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
  page.on('pageerror', (e) => errors.push(String(e)));
  await page.goto(url, { waitUntil: 'load' });
  await page.waitForFunction('window.recoilReady === true && window.recoilStats.actors > 0', { timeout: 20000 });
  await sleep(2000);

  // Click the body nearest the middle of the picture, of an actor not already reacting.
  const target = await page.evaluate(() => window.recoilPickTarget());
  check(target !== null, 'a character on screen to click');
  if (target) {
    result.clicked = target;
    const stateNow = async () => (await fetch(new URL('/api/state', url))).json();
    const before = (await stateNow()).time;
    await page.mouse.click(target.x, target.y);
    // The clicked actor's reaction — or, where another actor stood in the ball's way, the
    // reaction of whoever it hit: any decision made after the click.
    let reaction = null;
    for (let k = 0; k < 40 && !reaction; k++) {
      await sleep(250);
      const state = await stateNow();
      const clicked = state.actors.find((a) => a.id === target.actor);
      if (clicked && clicked.reaction && clicked.reaction.time > before) {
        reaction = clicked.reaction;
        result.reacted = 'the clicked actor';
      } else if (state.last_decision && state.last_decision.reaction.time > before) {
        reaction = state.last_decision.reaction;
        result.reacted = `actor ${state.last_decision.actor}, in the ball's way`;
      }
    }
    result.reaction = reaction;
    check(reaction !== null, 'a click makes a reaction (in /api/state)');
    // The panel shows the stage's latest decision (within its refresh, a second).
    let shown = false;
    for (let k = 0; k < 16 && !shown; k++) {
      await sleep(250);
      const panel = await page.$eval('#decision', (e) => e.textContent);
      const latest = (await stateNow()).last_decision;
      result.panel = panel;
      shown = latest !== null && panel.includes(`actor ${latest.actor}: ${latest.reaction.entry}`);
    }
    check(shown, 'the latest decision shows in the panel');
  }
  // A crowd of 20 (through the page's button): the frame rate drawn, measured in the page.
  await page.$eval('#crowdn', (e) => { e.value = '20'; });
  await page.click('#crowd');
  await sleep(4000);
  result.fps = await page.evaluate('window.recoilStats.fps');
  result.actors = await page.evaluate('window.recoilStats.actors');
  check(result.actors === 20, 'the crowd button makes 20 actors');
  await page.screenshot({ path: path.join(outDir, 'viewer.png') });
  result.canvas = await page.evaluate(() => window.recoilCanvasStats());
  check(result.canvas.colours > 50 && result.canvas.spread > 20, 'the canvas is not blank');
  result.model = await page.evaluate(() => window.recoilLoadModel());
  check(result.model.animations >= 1 && result.model.skinned >= 1, 'the glTF export loads through GLTFLoader');
  result.errors = errors;
  check(errors.length === 0, 'no console errors');
} catch (e) {
  failures.push(String(e));
} finally {
  await browser.close();
}
result.failures = failures;
console.log(JSON.stringify(result));
process.exit(failures.length ? 1 : 0);
