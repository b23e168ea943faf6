// A Foxglove client for the live view's tests: @foxglove/ws-protocol's
// FoxgloveClient (the protocol library of Foxglove's own tools, which
// offers only the subprotocol `foxglove.websocket.v1`) over the `ws`
// package. It subscribes to every channel it is told of, reads until each
// wanted topic has a message, until no message came for --quiet seconds
// after the first, or until the time is up, and prints one JSON line:
// what the server said and sent, for the Rust test to check.
//
//   node foxglove-client.mjs URL SECONDS [--ca FILE] [--origin ORIGIN] [--want TOPIC]... [--quiet S]
//        [--servername NAME]  (the name the TLS certificate must carry)
//        [--exit-on-info 1]   (done at the server's serverInfo)
//
// Exit 0 with {"ok":true,...} on a session; exit 1 with {"ok":false,
// "status":N,"body":...} when the server refuses the upgrade, or
// {"ok":false,"error":...} on any other failure.

import { readFileSync } from "node:fs";
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;
const [url, seconds, ...rest] = process.argv.slice(2);
const options = {};
const want = [];
for (let i = 0; i < rest.length; i += 2) {
  const [flag, value] = [rest[i], rest[i + 1]];
  if (flag === "--ca") options.ca = readFileSync(value);
  else if (flag === "--origin") options.origin = value;
  else if (flag === "--want") want.push(value);
  else if (flag === "--quiet") options.quiet = Number(value);
  else if (flag === "--servername") options.servername = value;
  else if (flag === "--exit-on-info") options.exitOnInfo = value === "1";
  else throw new Error(`unknown flag ${flag}`);
}

const out = { ok: false, protocol: null, serverInfo: null, channels: [], messages: {}, json: {}, statuses: [] };
let done = false;
const finish = (code, extra) => {
  if (done) return;
  done = true;
  Object.assign(out, extra);
  process.stdout.write(JSON.stringify(out) + "\n");
  process.exit(code);
};
setTimeout(() => finish(out.serverInfo ? 0 : 1, { ok: out.serverInfo !== null, timedOut: true }),
  Number(seconds) * 1000);

let lastMessage = null;
if (options.quiet) {
  setInterval(() => {
    if (lastMessage !== null && Date.now() - lastMessage > options.quiet * 1000) finish(0, { ok: true });
  }, 100);
}

const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL], {
  ca: options.ca,
  origin: options.origin,
  servername: options.servername,
});
ws.on("unexpected-response", (_req, res) => {
  let body = "";
  res.on("data", (d) => (body += d));
  res.on("end", () => finish(1, { status: res.statusCode, body }));
});
const client = new FoxgloveClient({ ws });
const topics = new Map();
const decoder = new TextDecoder();
client.on("open", () => (out.protocol = ws.protocol));
client.on("error", (e) => {
  if (!out.serverInfo) finish(1, { error: String(e && e.message ? e.message : e) });
});
client.on("close", () => finish(out.serverInfo ? 0 : 1, { ok: out.serverInfo !== null, closed: true }));
client.on("serverInfo", (info) => {
  out.serverInfo = info;
  out.firstOp = out.firstOp ?? "serverInfo";
  if (options.exitOnInfo) finish(0, { ok: true });
});
// Every status the server sent (a refused subscription among them).
client.on("status", (s) => out.statuses.push({ level: s.level, message: s.message }));
client.on("advertise", (channels) => {
  out.firstOp = out.firstOp ?? "advertise";
  for (const c of channels) {
    out.channels.push({ id: c.id, topic: c.topic, encoding: c.encoding, schemaName: c.schemaName });
    const sub = client.subscribe(c.id);
    topics.set(sub, c);
  }
});
client.on("message", ({ subscriptionId, data }) => {
  const c = topics.get(subscriptionId);
  if (!c) return;
  lastMessage = Date.now();
  out.messages[c.topic] = (out.messages[c.topic] ?? 0) + 1;
  if (c.encoding === "json") {
    // The last message of each JSON channel, parsed by the client.
    out.json[c.topic] = JSON.parse(decoder.decode(data));
  }
  if (want.length > 0 && want.every((t) => (out.messages[t] ?? 0) > 0)) finish(0, { ok: true });
});
