// Takes a screenshot of each dashboard page: node shoot.mjs URL OUT_DIR SWEEP ALICE
import puppeteer from "puppeteer-core";
import { launch } from "./browser.mjs";

const [url, out, sweep, alice] = process.argv.slice(2);
const browser = await launch();
const page = await browser.newPage();
await page.setViewport({ width: 1400, height: 900 });
const errors = [];
page.on("pageerror", (e) => errors.push(e.message));
page.on("console", (m) => { if (m.type() === "error") errors.push(m.text()); });
for (const [name, hash, wait] of [["sweeps", "#/", "#sweeps tbody tr"], ["sweep", `#/sweeps/${sweep}`, ".claims, .chart canvas"],
  ["alice", `#/sweeps/${sweep}/alices/${alice}`, "svg.policy-map"], ["workers", "#/workers", "#workers"]]) {
  await page.goto(url + hash, { waitUntil: "load" });
  await page.waitForSelector(wait, { timeout: 20000 });
  await new Promise((r) => setTimeout(r, 500));
  await page.screenshot({ path: `${out}/dashboard-${name}.png`, fullPage: name !== "sweep" });
}
console.log(errors.length ? "page errors: " + errors.join("; ") : "no page errors");
await browser.close();
