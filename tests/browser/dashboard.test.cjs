// The dashboard in headless Chromium (run by run.sh): node dashboard.test.cjs URL DIR [SHOTS]
// DIR holds what the CLI printed (groups-1.json, policy-1.json) for the pages to match.
const assert = require("node:assert/strict");
const fs = require("node:fs");
const { launch } = require("./chromium.cjs");

const [url, dir, shots] = process.argv.slice(2);
const cli = (name) => JSON.parse(fs.readFileSync(`${dir}/${name}`, "utf8"));
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

async function shoot(page, name) {
  if (shots) await page.screenshot({ path: `${shots}/dashboard-${name}.png`, fullPage: true });
}

// The sweeps page updates a running sweep's progress without reloading; its Cancel
// button cancels it.
async function sweepsPage(page) {
  await page.goto(url + "#/", { waitUntil: "load" });
  await page.waitForSelector('tr[data-sweep="3"] [role=progressbar]');
  await page.evaluate(() => { window.notReloaded = true; });
  const progress = () => page.$eval('tr[data-sweep="3"] [role=progressbar]', (e) => Number(e.getAttribute("aria-valuenow")));
  const first = await progress();
  let later = first;
  for (let i = 0; i < 60 && later <= first; ++i) {
    await sleep(500);
    later = await progress();
  }
  assert.ok(later > first, `the running sweep's progress moved on the page (${first}% -> ${later}%)`);
  assert.equal(await page.evaluate(() => window.notReloaded), true, "the page was not reloaded");
  await shoot(page, "sweeps");
  page.once("dialog", (d) => d.accept());
  await page.click('tr[data-sweep="3"] button');
  await page.waitForFunction(() => /cancel/.test(document.querySelector('tr[data-sweep="3"] td:nth-child(3)').textContent),
    { timeout: 20000 });
  console.log(`ok: sweeps page: progress ${first}% -> ${later}% live, cancelled from the page`);
}

// The sweep page's table holds the CLI's numbers; its charts draw.
async function sweepPage(page) {
  await page.goto(url + "#/sweeps/1", { waitUntil: "load" });
  await page.waitForSelector("#groups tbody tr");
  await page.waitForSelector(".chart canvas", { timeout: 30000 });
  const groups = cli("groups-1.json").filter((g) => g.role === "alice");
  const shown = await page.$$eval("#groups tbody tr", (rows) => rows.map((r) => Object.fromEntries(
    [...r.querySelectorAll("td")].map((td) => [td.dataset.key, td.dataset.value ?? td.textContent]))));
  assert.equal(shown.length, groups.length, "a table row per Alice group");
  let compared = 0;
  for (const g of groups) {
    const row = shown.find((r) => r.regularizer === g.regularizer && Number(r.beta) === g.beta);
    assert.ok(row, `a row for ${g.regularizer} beta=${g.beta}`);
    assert.equal(Number(row.n), g.n);
    for (const [m, s] of Object.entries(g)) {
      if (s === null || typeof s !== "object" || !(m in row)) continue;
      assert.equal(Number(row[m]), s.mean, `${g.regularizer} ${g.beta} ${m}`);
      ++compared;
    }
  }
  assert.ok(compared >= 30, `compared ${compared} numbers`);
  const drawn = await page.$$eval(".chart canvas", (canvases) => canvases.map((c) => {
    const data = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
    let inked = 0;
    for (let i = 3; i < data.length; i += 4) inked += data[i] > 0 ? 1 : 0;
    return inked;
  }));
  assert.ok(drawn.length >= 4, `figure 2's charts are there (${drawn.length}: two per regulariser)`);
  for (const inked of drawn) assert.ok(inked > 1000, `a chart drew (${inked} pixels)`);
  await page.waitForSelector(".claims li");
  await shoot(page, "sweep");
  console.log(`ok: sweep page: ${compared} numbers equal the CLI's, ${drawn.length} charts drawn`);
}

// A quoted error holding a script shows as text and runs nothing.
async function quotedScript(page) {
  let dialogs = 0;
  const count = () => { dialogs += 1; };
  page.on("dialog", count);
  await page.goto(url + "#/sweeps/%3Cscript%3Ealert(1)%3C%2Fscript%3E", { waitUntil: "load" });
  await page.waitForSelector("main .error");
  const text = await page.$eval("main .error", (e) => e.textContent);
  assert.ok(text.includes("<script>alert(1)</script>"), `the error quotes the text as text: ${text}`);
  assert.equal(await page.$$eval("main script, main img", (s) => s.length), 0);
  await sleep(300);
  assert.equal(dialogs, 0, "no script ran");
  page.off("dialog", count);
  console.log("ok: a quoted <script> shows as text");
}

// The policy view of Alice 1 draws the arrows her policy has: one per move above 2%.
async function policyView(page) {
  const p = cli("policy-1.json");
  const terminal = new Set(p.goals);
  const want = new Set();
  p.pi.forEach((states, g) => {
    for (let s = 0; s < p.width * p.height; ++s) {
      if (terminal.has(s)) continue;
      for (let a = 0; a < 4; ++a) if (states[s][a] > 0.02) want.add(`${g}:${s}:${p.actions[a]}`);
    }
  });
  await page.goto(url + "#/sweeps/1/alices/1", { waitUntil: "load" });
  await page.waitForSelector("svg.policy-map line.arrow");
  const got = await page.$$eval("svg.policy-map", (maps) => maps.flatMap((m) => [...m.querySelectorAll("line.arrow")]
    .map((l) => `${m.dataset.goal}:${l.dataset.cell}:${l.dataset.action}`)));
  assert.deepEqual(new Set(got), want);
  assert.equal(got.length, want.size);
  await page.waitForSelector(".chart canvas");  // her learning curves
  await shoot(page, "alice");
  console.log(`ok: policy view: the ${want.size} arrows of Alice 1's policy`);
}

// A coordinator that checks tokens: the page says why it shows nothing, the browser
// signs in, and the token is in no address it visits.
async function signIn(browser) {
  const page = await browser.newPage();
  const visited = [];
  page.on("request", (r) => visited.push(r.url()));
  await page.goto(process.env.AUTH_URL + "#/", { waitUntil: "load" });
  await page.waitForFunction(() => !document.getElementById("banner").hidden);
  const banner = await page.$eval("#banner", (b) => b.textContent);
  assert.match(banner, /token/, `the banner says a token is needed: ${banner}`);
  await page.click("#sign-in");
  await page.type("#token", process.env.AUTH_TOKEN);
  await page.click('#token-form button[value="ok"]');
  await page.waitForSelector("#sweeps thead");
  await page.waitForFunction(() => document.getElementById("banner").hidden);
  assert.equal(await page.$eval("#who", (w) => w.textContent), "signed in with a token");
  assert.ok(visited.every((u) => !u.includes(process.env.AUTH_TOKEN)), "the token is in no URL");
  // The coordinator goes away: the open page says so.
  process.kill(Number(process.env.AUTH_COORDINATOR_PID), "SIGKILL");
  await page.waitForFunction(() => /coordinator unreachable/.test(document.getElementById("banner").textContent),
    { timeout: 15000 });
  await page.close();
  console.log("ok: sign-in with a token, which no URL carries; a banner once the coordinator is gone");
}

async function workersPage(page) {
  await page.goto(url + "#/workers", { waitUntil: "load" });
  await page.waitForSelector("#workers tbody tr");
  const names = await page.$$eval('#workers td[data-key="name"]', (tds) => tds.map((t) => t.textContent));
  assert.deepEqual(names, ["w"]);
  await shoot(page, "workers");
  console.log("ok: workers page");
}

(async () => {
  const browser = await launch();
  const page = await browser.newPage();
  await page.setViewport({ width: 1400, height: 900 });
  const errors = [];
  page.on("pageerror", (e) => errors.push(e.message));
  try {
    await sweepsPage(page);
    await sweepPage(page);
    await quotedScript(page);
    await policyView(page);
    await workersPage(page);
    await signIn(browser);
    assert.deepEqual(errors, [], "no script error on any page");
  } finally {
    await browser.close();
  }
})().catch((e) => {
  console.error("FAILED:", e.message);
  process.exit(1);
});
