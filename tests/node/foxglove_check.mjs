// Reads one rtmaster MCAP file the way Foxglove does: @mcap/core's indexed reader (summary, chunk
// and message indexes; it rejects files without them), Foxglove's wasm zstd, the ros2msg schema
// parser and the CDR message reader. Prints one JSON object for the Rust test to judge:
//   node tests/node/foxglove_check.mjs FILE.mcap
import { open } from "node:fs/promises";
import { McapIndexedReader } from "@mcap/core";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import zstd from "@foxglove/wasm-zstd";

const path = process.argv[2];
if (!path) {
  console.error("usage: foxglove_check.mjs FILE.mcap");
  process.exit(2);
}

await zstd.isLoaded;
const fh = await open(path, "r");
const size = BigInt((await fh.stat()).size);
const readable = {
  size: async () => size,
  read: async (offset, length) => {
    const buf = new Uint8Array(Number(length));
    await fh.read(buf, 0, buf.length, Number(offset));
    return buf;
  },
};
const reader = await McapIndexedReader.Initialize({
  readable,
  decompressHandlers: { zstd: (data, decompressedSize) => zstd.decompress(data, Number(decompressedSize)) },
});

const readers = new Map();
for (const [id, channel] of reader.channelsById) {
  const schema = reader.schemasById.get(channel.schemaId);
  const text = new TextDecoder().decode(schema.data);
  readers.set(id, { topic: channel.topic, reader: new MessageReader(parse(text, { ros2: true })) });
}

const counts = {};
const lastStamp = {};
let stampsIncrease = true;
const controller = { cycle: [], error_rad_0: [], gain_kgm2_0: [], torque_cmd_nm_0: [] };
const jointStates = { position_0: [] };
let decodeErrors = 0;
for await (const m of reader.readMessages()) {
  const ch = readers.get(m.channelId);
  counts[ch.topic] = (counts[ch.topic] ?? 0) + 1;
  // One message per cycle on the per-cycle topics: strictly increasing. Events (/rosout) may
  // share a cycle's stamp: never decreasing.
  const perCycle = !["/rosout", "/diagnostics"].includes(ch.topic);
  const last = lastStamp[ch.topic];
  if (last !== undefined && (perCycle ? m.logTime <= last : m.logTime < last)) {
    stampsIncrease = false;
  }
  lastStamp[ch.topic] = m.logTime;
  let msg;
  try {
    msg = ch.reader.readMessage(m.data);
  } catch (e) {
    decodeErrors += 1;
    continue;
  }
  if (ch.topic === "/rtmaster/controller_state") {
    controller.cycle.push(Number(msg.cycle));
    controller.error_rad_0.push(msg.error_rad[0]);
    controller.gain_kgm2_0.push(msg.gain_kgm2[0]);
    controller.torque_cmd_nm_0.push(msg.torque_cmd_nm[0]);
  } else if (ch.topic === "/joint_states") {
    jointStates.position_0.push(msg.position[0]);
  }
}
await fh.close();

console.log(
  JSON.stringify({
    chunks: reader.chunkIndexes.length,
    metadata: [...reader.metadataIndexes].map((m) => m.name),
    attachments: [...reader.attachmentIndexes].map((a) => a.name),
    counts,
    stamps_increase: stampsIncrease,
    decode_errors: decodeErrors,
    controller,
    joint_states: jointStates,
  }),
);
