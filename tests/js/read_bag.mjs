// Read a project MCAP file with the JavaScript libraries Foxglove uses, print JSON on stdout:
// {"profile":..., "channels": {topic: {schema, encoding, metadata_keys}}, "messages": {topic: [decoded...]}}
// Usage: node read_bag.mjs FILE.mcap
import { readFile } from "node:fs/promises";
import { McapIndexedReader } from "@mcap/core";
import { loadDecompressHandlers } from "@mcap/support";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";

const [file] = process.argv.slice(2);
const data = await readFile(file);
const readable = {
  size: async () => BigInt(data.byteLength),
  read: async (offset, length) => data.subarray(Number(offset), Number(offset + length)),
};
const reader = await McapIndexedReader.Initialize({
  readable,
  decompressHandlers: await loadDecompressHandlers(),
});
const decoders = new Map();
const channels = {};
for (const [id, channel] of reader.channelsById) {
  const schema = reader.schemasById.get(channel.schemaId);
  const text = new TextDecoder().decode(schema.data);
  decoders.set(id, new MessageReader(parse(text, { ros2: true })));
  channels[channel.topic] = {
    schema: schema.name,
    schema_encoding: schema.encoding,
    message_encoding: channel.messageEncoding,
    metadata_keys: [...channel.metadata.keys()].sort(),
  };
}
const messages = {};
const toPlain = (value) => {
  if (ArrayBuffer.isView(value)) return Array.from(value);
  if (Array.isArray(value)) return value.map(toPlain);
  if (value && typeof value === "object") {
    return Object.fromEntries(Object.entries(value).map(([k, v]) => [k, toPlain(v)]));
  }
  return typeof value === "bigint" ? Number(value) : value;
};
for await (const message of reader.readMessages()) {
  const channel = reader.channelsById.get(message.channelId);
  const decoded = decoders.get(message.channelId).readMessage(message.data);
  (messages[channel.topic] ??= []).push(toPlain(decoded));
}
process.stdout.write(JSON.stringify({ profile: reader.header.profile, channels, messages }));
