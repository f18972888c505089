// Debian's Chromium, headless, for the dashboard's browser tests and benchmark: the
// flags keep it off the network it would otherwise reach for at every start.
const puppeteer = require("puppeteer-core");

exports.launch = () => puppeteer.launch({
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  headless: true,
  args: ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--disable-dev-shm-usage"],
});
