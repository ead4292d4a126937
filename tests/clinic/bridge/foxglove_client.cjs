// foxglove_client.cjs NODE_MODULES URL PLAN_JSON: a Foxglove WebSocket client
// (@foxglove/ws-protocol's FoxgloveClient over the ws package) for the
// bridge tests. PLAN: {"topics": ["/state", "/log"], "run_ms": 3000,
// "after_ms": 1500, "origin": optional}. It connects (subprotocol
// foxglove.websocket.v1), waits for serverInfo and the advertised topics,
// subscribes to them, decodes every message with @foxglove/omgidl-serialization
// from the advertised OMG IDL schema, unsubscribes after run_ms and counts
// what still arrives for after_ms (late: more than 500 ms after the
// unsubscribe). Prints one JSON document; exit 1 with a message on failure.
const { createRequire } = require("module");
const path = require("path");
const [nodeModules, url, planText] = process.argv.slice(2);
const req = createRequire(path.join(nodeModules, "noop.js"));
const { FoxgloveClient } = req("@foxglove/ws-protocol");
const WebSocket = req("ws");
const { parseIDL } = req("@foxglove/omgidl-parser");
const { MessageReader } = req("@foxglove/omgidl-serialization");

const plan = JSON.parse(planText);
const out = { protocol: null, serverInfo: null, channels: {}, statuses: [], messages: {}, counts: {},
              after_unsubscribe: 0, late: 0, first_payload_hex: {} };
const fail = (m) => {
  process.stderr.write("foxglove_client: " + m + "\n");
  process.exit(1);
};
setTimeout(() => fail("timed out: " + JSON.stringify({ serverInfo: !!out.serverInfo, channels: Object.keys(out.channels) })),
           (plan.run_ms || 0) + (plan.after_ms || 0) + 20000);

const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL], plan.origin ? { origin: plan.origin } : {});
ws.on("unexpected-response", (_req, res) => fail("handshake refused: HTTP " + res.statusCode));
ws.on("open", () => { out.protocol = ws.protocol; });
const client = new FoxgloveClient({ ws });
const readers = {};   // channel id -> { topic, reader }
const subs = {};      // subscription id -> channel id
let subscribed = false, unsubscribedAt = null;

client.on("error", (e) => fail("client error: " + (e && e.message ? e.message : e)));
client.on("serverInfo", (info) => { out.serverInfo = info; });
client.on("status", (s) => out.statuses.push(s));
client.on("advertise", (channels) => {
  for (const c of channels) {
    out.channels[c.topic] = { id: c.id, encoding: c.encoding, schemaName: c.schemaName,
                              schemaEncoding: c.schemaEncoding, schema: c.schema };
    readers[c.id] = { topic: c.topic, reader: new MessageReader(c.schemaName, parseIDL(c.schema)) };
  }
  if (subscribed || !plan.topics.every((t) => out.channels[t])) return;
  subscribed = true;
  for (const t of plan.topics) {
    subs[client.subscribe(out.channels[t].id)] = out.channels[t].id;
    out.messages[t] = [];
    out.counts[t] = 0;
  }
  setTimeout(() => {
    for (const s of Object.keys(subs)) client.unsubscribe(Number(s));
    unsubscribedAt = Date.now();
    setTimeout(() => {
      ws.close();
      // Exit once the pipe took it all (an exit right away truncates a large document).
      process.stdout.write(JSON.stringify(out, (k, v) => (typeof v === "bigint" ? v.toString() : v)) + "\n",
                           () => process.exit(0));
    }, plan.after_ms || 1500);
  }, plan.run_ms || 3000);
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  if (unsubscribedAt !== null) {
    out.after_unsubscribe++;
    if (Date.now() - unsubscribedAt > 500) out.late++;
    return;
  }
  const ch = subs[subscriptionId];
  if (ch === undefined) fail("message for unknown subscription " + subscriptionId);
  const { topic, reader } = readers[ch];
  const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  if (!out.first_payload_hex[topic]) out.first_payload_hex[topic] = Buffer.from(bytes).toString("hex");
  const m = reader.readMessage(bytes);
  out.counts[topic]++;
  if (topic.endsWith("/state")) {
    out.messages[topic].push({ t: timestamp, seq: m.sequence_number, device: m.device_id,
                               joints: Array.from(m.joint_position_si) });
  } else if (topic.endsWith("/log")) {
    out.messages[topic].push({ t: timestamp, level: m.level, message: m.message, name: m.name });
  } else if (topic.endsWith("/tf")) {
    if (out.messages[topic].length < 20)
      out.messages[topic].push({ parent: m.parent_frame_id, child: m.child_frame_id, translation: m.translation,
                                 rotation: m.rotation });
  } else if (out.messages[topic].length < 20) {
    out.messages[topic].push(m);
  }
});
