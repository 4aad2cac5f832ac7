// A live-view client built from Foxglove's own protocol library: @foxglove/ws-protocol's
// FoxgloveClient over the `ws` WebSocket, decoding with the advertised ros2msg schemas
// (@foxglove/rosmsg + @foxglove/rosmsg2-serialization, what the Foxglove app uses). Subscribes to
// every advertised channel, reads until the server closes, then prints one JSON object:
//   node tests/node/live_client.mjs ws://127.0.0.1:PORT [--stall-after N --stall-ms T]
// --stall-after: after N messages stop reading the socket for T ms (a stalled client), then
// resume. The Rust test (tests/tests/live_foxglove.rs) judges the output.
import wsProtocol from "@foxglove/ws-protocol"; // CommonJS: no named exports
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;

const url = process.argv[2];
const arg = (name, dflt) => {
  const i = process.argv.indexOf(name);
  return i > 0 ? Number(process.argv[i + 1]) : dflt;
};
const stallAfter = arg("--stall-after", -1);
const stallMs = arg("--stall-ms", 0);
if (!url) {
  console.error("usage: live_client.mjs URL [--stall-after N --stall-ms T]");
  process.exit(2);
}

const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
const client = new FoxgloveClient({ ws });
const channels = new Map(); // subscription id -> { topic, reader, schemaName }
const out = {
  server_name: null,
  session_id: null,
  advertised: [],
  counts: {},
  decode_errors: 0,
  statuses: [],
  controller: [], // [cycle, error_rad[0], gain_kgm2[0], torque_cmd_nm[0]]
  joint_states: [], // [stamp_ns (string), position[0]]
  timestamps_match_header: true,
  diagnostics_last: null,
  stalled: false,
};
let received = 0;

client.on("serverInfo", (info) => {
  out.server_name = info.name;
  out.session_id = info.sessionId ?? null;
});
client.on("status", (s) => out.statuses.push({ level: s.level, message: s.message }));
client.on("advertise", (list) => {
  for (const ch of list) {
    out.advertised.push({
      topic: ch.topic,
      encoding: ch.encoding,
      schemaName: ch.schemaName,
      schemaEncoding: ch.schemaEncoding,
    });
    const reader = new MessageReader(parse(ch.schema, { ros2: true }));
    const id = client.subscribe(ch.id);
    channels.set(id, { topic: ch.topic, reader });
  }
});

const stampNs = (t) => BigInt(t.sec) * 1000000000n + BigInt(t.nanosec);

client.on("message", ({ subscriptionId, timestamp, data }) => {
  const ch = channels.get(subscriptionId);
  if (!ch) return;
  out.counts[ch.topic] = (out.counts[ch.topic] ?? 0) + 1;
  let msg;
  try {
    msg = ch.reader.readMessage(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
  } catch (e) {
    out.decode_errors += 1;
    return;
  }
  const header = msg.header?.stamp ?? msg.stamp;
  if (header && stampNs(header) !== BigInt(timestamp)) out.timestamps_match_header = false;
  if (ch.topic === "/rtmaster/controller_state") {
    out.controller.push([Number(msg.cycle), msg.error_rad[0], msg.gain_kgm2[0], msg.torque_cmd_nm[0]]);
  } else if (ch.topic === "/joint_states") {
    out.joint_states.push([stampNs(msg.header.stamp).toString(), msg.position[0]]);
  } else if (ch.topic === "/diagnostics") {
    out.diagnostics_last = msg.status.map((s) => ({
      level: s.level,
      name: s.name,
      message: s.message,
      values: Object.fromEntries(s.values.map((kv) => [kv.key, kv.value])),
    }));
  }
  received += 1;
  if (received === stallAfter && stallMs > 0) {
    out.stalled = true;
    ws.pause(); // stop reading the socket: the server's queue for this client fills
    setTimeout(() => ws.resume(), stallMs);
  }
});

let done = false;
const finish = () => {
  if (done) return;
  done = true;
  // Exit only once the (large) output is written: a pipe's writes are asynchronous.
  process.stdout.write(JSON.stringify(out) + "\n", () => process.exit(0));
};
client.on("close", finish);
client.on("error", (e) => {
  out.error = String(e?.message ?? e);
});
// Never hang a test: the server closes at the end of the run.
setTimeout(finish, arg("--timeout-ms", 120000)).unref();
