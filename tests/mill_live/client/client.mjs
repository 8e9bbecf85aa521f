// A Foxglove WebSocket client for the mill_live tests: Foxglove's own protocol client
// (@foxglove/ws-protocol), its ros2msg parser (@foxglove/rosmsg) and CDR reader
// (@foxglove/rosmsg2-serialization), as the Foxglove app uses them.
//
//   node client.mjs URL [TOPIC ...]
//
// Subscribes to every advertised channel (or only to the TOPICs given) and writes one JSON
// line per event to stdout: serverInfo, advertise (with the schema), message (log time,
// the bytes in base64 and the message decoded from the channel's schema), time, status,
// error. Ends when stdin closes (the test's signal) or the connection does.
import wsProtocol from "@foxglove/ws-protocol";
import rosmsg from "@foxglove/rosmsg";
import rosmsg2 from "@foxglove/rosmsg2-serialization";
import WebSocket from "ws";

// CommonJS packages: their exports through the default import
const { FoxgloveClient } = wsProtocol;
const { parse } = rosmsg;
const { MessageReader } = rosmsg2;

// The SDK's server speaks the protocol under the subprotocol name "foxglove.sdk.v1"
// (ws-protocol's own constant is "foxglove.websocket.v1"; the Foxglove app offers both).
const SUBPROTOCOLS = ["foxglove.sdk.v1", FoxgloveClient.SUPPORTED_SUBPROTOCOL];

const [url, ...only] = process.argv.slice(2);
const wanted = new Set(only);
const channels = new Map(); // channel id -> {topic, reader}
const subscriptions = new Map(); // subscription id -> channel id

function emit(event) {
  process.stdout.write(JSON.stringify(event, (_key, value) => {
    if (typeof value === "bigint") {
      return Number.isSafeInteger(Number(value)) ? Number(value) : value.toString();
    }
    if (ArrayBuffer.isView(value) && !(value instanceof DataView)) {
      return Array.from(value, (v) => (typeof v === "bigint" ? Number(v) : v));
    }
    return value;
  }) + "\n");
}

const client = new FoxgloveClient({ ws: new WebSocket(url, SUBPROTOCOLS) });
client.on("serverInfo", (info) => emit({ event: "serverInfo", ...info }));
// The SDK's server can answer a subscription made right after a channel's advertisement
// with "Unknown channel ID" (seen under load): subscribe to that channel again, a few times.
const retries = new Map(); // channel id -> resubscriptions so far
client.on("status", (status) => {
  const unknown = /Unknown channel ID: (\d+)/.exec(status.message ?? "");
  const id = unknown ? Number(unknown[1]) : NaN;
  if (channels.has(id) && (retries.get(id) ?? 0) < 5) {
    retries.set(id, (retries.get(id) ?? 0) + 1);
    setTimeout(() => {
      subscriptions.set(client.subscribe(id), id);
      emit({ event: "resubscribe", topic: channels.get(id).topic });
    }, 100);
    return;
  }
  emit({ event: "status", ...status });
});
client.on("error", (error) => emit({ event: "error", message: String(error?.message ?? error) }));
client.on("time", ({ timestamp }) => emit({ event: "time", timestamp }));
// ends once both are closed and stdout is written (process.exit could cut a long line)
client.on("close", () => process.stdin.destroy());
client.on("advertise", (advertised) => {
  for (const ch of advertised) {
    emit({ event: "advertise", id: ch.id, topic: ch.topic, encoding: ch.encoding,
           schemaName: ch.schemaName, schemaEncoding: ch.schemaEncoding, schema: ch.schema });
    if (wanted.size > 0 && !wanted.has(ch.topic)) {
      continue;
    }
    let reader;
    try {
      reader = new MessageReader(parse(ch.schema, { ros2: true }));
    } catch (error) {
      emit({ event: "error", topic: ch.topic, message: `schema: ${error.message}` });
      continue;
    }
    channels.set(ch.id, { topic: ch.topic, reader });
    subscriptions.set(client.subscribe(ch.id), ch.id);
    emit({ event: "subscribe", topic: ch.topic });
  }
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const ch = channels.get(subscriptions.get(subscriptionId));
  const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  let decoded = null;
  let error = null;
  try {
    decoded = ch.reader.readMessage(bytes);
  } catch (e) {
    error = e.message;
  }
  emit({ event: "message", topic: ch.topic, logTime: timestamp,
         data: Buffer.from(bytes).toString("base64"), decoded, error });
});

process.stdin.resume();
process.stdin.on("end", () => client.close());
