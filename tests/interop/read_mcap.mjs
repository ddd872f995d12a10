// Read every message of an MCAP file the way the Foxglove app does for a file with chunk
// indexes: @mcap/core's McapIndexedReader (through @mcap/nodejs's FileHandleReadable, with
// @mcap/support's decompression handlers), each message decoded with its channel's Protobuf
// schema (a FileDescriptorSet) by protobufjs (@mcap/support's protobufFromBinaryDescriptor).
// Nothing of semiactive is used. Prints one JSON object:
//   {messages: {topic: n}, errors: n, first_error: str|null, statistics: {topic: n}|null,
//    fields_json_bad: n, sample: {topic: decoded object (first message)}}
// Usage: node read_mcap.mjs FILE.mcap   (run with NODE_PATH / cwd where the packages are)
import { open } from "node:fs/promises";
import { createRequire } from "node:module";
import path from "node:path";

const require = createRequire(path.join(process.env.INTEROP_NODE_DIR ?? process.cwd(), "x.js"));
const { McapIndexedReader } = require("@mcap/core");
const { FileHandleReadable } = require("@mcap/nodejs");
const { loadDecompressHandlers, protobufFromBinaryDescriptor } = require("@mcap/support");

const file = process.argv[2];
const handle = await open(file, "r");
const reader = await McapIndexedReader.Initialize({
  readable: new FileHandleReadable(handle),
  decompressHandlers: await loadDecompressHandlers(),
});
if (reader.chunkIndexes.length === 0) throw new Error("no chunk indexes: not an indexed file");

const types = new Map(); // channel id -> protobufjs Type
for (const [id, ch] of reader.channelsById) {
  const schema = reader.schemasById.get(ch.schemaId);
  if (ch.messageEncoding !== "protobuf" || schema?.encoding !== "protobuf") {
    throw new Error(`${ch.topic}: not a protobuf channel (${ch.messageEncoding})`);
  }
  const root = protobufFromBinaryDescriptor(schema.data);
  types.set(id, root.lookupType(schema.name));
}

const messages = {};
const sample = {};
let errors = 0;
let firstError = null;
let fieldsJsonBad = 0;
for await (const msg of reader.readMessages()) {
  const ch = reader.channelsById.get(msg.channelId);
  try {
    const type = types.get(msg.channelId);
    const decoded = type.toObject(type.decode(msg.data), { longs: String, bytes: String });
    if (ch.topic === "/events") {
      try {
        const f = JSON.parse(decoded.fields_json ?? decoded.fieldsJson ?? "");
        if (typeof f !== "object" || f === null || Array.isArray(f)) fieldsJsonBad += 1;
      } catch {
        fieldsJsonBad += 1;
      }
    }
    if (!(ch.topic in sample)) sample[ch.topic] = decoded;
    messages[ch.topic] = (messages[ch.topic] ?? 0) + 1;
  } catch (err) {
    errors += 1;
    firstError ??= `${ch.topic}: ${err}`;
  }
}
let statistics = null;
if (reader.statistics) {
  statistics = {};
  for (const [id, n] of reader.statistics.channelMessageCounts) {
    statistics[reader.channelsById.get(id).topic] = Number(n);
  }
}
await handle.close();
console.log(JSON.stringify({ messages, errors, first_error: firstError, statistics,
  fields_json_bad: fieldsJsonBad, sample }));
