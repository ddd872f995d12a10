// The live view read by @foxglove/ws-protocol's FoxgloveClient (subprotocol
// foxglove.websocket.v1, over the `ws` package), each message decoded with protobufjs from
// the schema the server advertised (a base64 FileDescriptorSet). Nothing of semiactive is used.
// Prints "SUBSCRIBED <n channels>" once subscribed to every advertised channel, then, when the
// server closes the connection (the daemon stopped) or after TIMEOUT_S, one JSON line:
//   {subprotocol, channels: [topic], messages: {topic: n}, errors: n, first_error,
//    sample: {topic: decoded object}, cycles: [cycle numbers of /control/cycle]}
// Usage: node live_client.mjs ws://127.0.0.1:PORT [TIMEOUT_S] [CHANNELS]
import { createRequire } from "node:module";
import path from "node:path";

const require = createRequire(path.join(process.env.INTEROP_NODE_DIR ?? process.cwd(), "x.js"));
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const WebSocket = require("ws");
const { protobufFromBinaryDescriptor } = require("@mcap/support");

const url = process.argv[2];
const timeoutS = Number(process.argv[3] ?? 120);
const expectChannels = Number(process.argv[4] ?? 5); // SUBSCRIBED once this many are
const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
const client = new FoxgloveClient({ ws });

const channels = new Map(); // channel id -> {topic, type}
const bySub = new Map(); // subscription id -> channel id
const messages = {};
const sample = {};
const cycles = [];
let errors = 0;
let firstError = null;
let subscribedAnnounced = false;

function fail(what) {
  errors += 1;
  firstError ??= String(what);
}

client.on("error", fail);
client.on("advertise", (advertised) => {
  for (const ch of advertised) {
    try {
      if (ch.encoding !== "protobuf" || ch.schemaEncoding !== "protobuf") {
        throw new Error(`${ch.topic}: encoding ${ch.encoding}/${ch.schemaEncoding}`);
      }
      const root = protobufFromBinaryDescriptor(Buffer.from(ch.schema, "base64"));
      channels.set(ch.id, { topic: ch.topic, type: root.lookupType(ch.schemaName) });
      bySub.set(client.subscribe(ch.id), ch.id);
    } catch (err) {
      fail(err);
    }
  }
  if (!subscribedAnnounced && channels.size >= expectChannels) {
    subscribedAnnounced = true;
    console.log(`SUBSCRIBED ${channels.size}`);
  }
});
client.on("message", ({ subscriptionId, data }) => {
  const ch = channels.get(bySub.get(subscriptionId));
  if (!ch) return fail(`message for unknown subscription ${subscriptionId}`);
  try {
    const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
    const obj = ch.type.toObject(ch.type.decode(bytes), { longs: String, bytes: String });
    messages[ch.topic] = (messages[ch.topic] ?? 0) + 1;
    if (!(ch.topic in sample)) sample[ch.topic] = obj;
    if (ch.topic === "/control/cycle") cycles.push(Number(obj.cycle ?? 0));
  } catch (err) {
    fail(`${ch.topic}: ${err}`);
  }
});

function report() {
  console.log(JSON.stringify({ subprotocol: ws.protocol, channels: [...channels.values()].map((c) => c.topic),
    messages, errors, first_error: firstError, sample, cycles }));
  process.exit(0);
}
client.on("close", report);
setTimeout(() => { fail("timeout"); report(); }, timeoutS * 1000);
