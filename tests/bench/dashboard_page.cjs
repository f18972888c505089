// How long the dashboard's page of sweep 1 (1,000 jobs) takes to draw completely in
// headless Chromium: from navigation until its tables, claims and charts are all there.
//   node dashboard_page.cjs URL (from dashboard_bench.sh)
const { launch } = require("../browser/chromium.cjs");
(async () => {
  const browser = await launch();
  const times = [];
  for (let i = 0; i < 3; ++i) {
    const page = await browser.newPage();
    await page.setViewport({ width: 1400, height: 900 });
    const t0 = Date.now();
    await page.goto(process.argv[2] + "#/sweeps/1", { waitUntil: "load" });
    await page.waitForFunction(() => document.querySelectorAll(".chart canvas").length >= 4 &&
      document.querySelector(".claims") && document.querySelectorAll("#alices tbody tr").length === 100, { timeout: 60000 });
    await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
    times.push(Date.now() - t0);
    await page.close();
  }
  times.sort((a, b) => a - b);
  console.log(`sweep page, 1,000 jobs (100 Alices, 900 Bobs' curves), fully drawn: median ${times[1]} ms, max ${times[2]} ms`);
  await browser.close();
})().catch((e) => { console.error(e.message); process.exit(1); });
